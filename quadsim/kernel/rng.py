"""The kernel's random numbers: a PCG32 stream per run (O'Neill 2014, RXS-M-XS 32/32 output), in
integer arithmetic that stays below 2⁶³, so the compiled and the plain-Python path draw the same
numbers; standard normal numbers by Marsaglia and Tsang's ziggurat (2000; 128 layers): one 32-bit
draw and a multiply in ~98.8 % of the cases, the exact wedge and tail tests otherwise. A stream is
(state, increment), both 32-bit, the increment odd (`disturbance.rng_stream`)."""

from __future__ import annotations

import math

import numpy as np

from quadsim.kernel.jit import jit

MASK32 = 0xFFFFFFFF
_INV_2_32 = 1.0 / 4294967296.0


def _ziggurat_tables():
    """(kn (128,) int64, wn (128,), fn (128,)) of the 128-layer normal ziggurat (Marsaglia & Tsang)."""
    m1 = 2147483648.0
    dn = tn = 3.442619855899
    vn = 9.91256303526217e-3
    kn, wn, fn = np.zeros(128, dtype=np.int64), np.zeros(128), np.zeros(128)
    q = vn / math.exp(-0.5 * dn * dn)
    kn[0], kn[1] = int(dn / q * m1), 0
    wn[0], wn[127] = q / m1, dn / m1
    fn[0], fn[127] = 1.0, math.exp(-0.5 * dn * dn)
    for i in range(126, 0, -1):
        dn = math.sqrt(-2.0 * math.log(vn / dn + math.exp(-0.5 * dn * dn)))
        kn[i + 1] = int(dn / tn * m1)
        tn = dn
        fn[i] = math.exp(-0.5 * dn * dn)
        wn[i] = dn / m1
    return kn, wn, fn


ZIG_K, ZIG_W, ZIG_F = _ziggurat_tables()
ZIG_R = 3.442619855899  # where the tail begins


@jit(inline=True)
def pcg32(state, inc):
    """(next state, a uniform 32-bit integer) of the stream."""
    word = (((state >> ((state >> 28) + 4)) ^ state) * 277803737) & MASK32
    return (state * 747796405 + inc) & MASK32, (word >> 22) ^ word


@jit(inline=True)
def _uniform(state, inc):
    """(next state, u in (0, 1))."""
    state, a = pcg32(state, inc)
    return state, (a + 0.5) * _INV_2_32


@jit(inline=True)
def normal(state, inc):
    """(next state, z): one standard normal number (ziggurat). The fast path (~98.8 % of the
    draws: one 32-bit number, a compare and a multiply) is inlined; the rest is a call."""
    state, a = pcg32(state, inc)
    hz = a - 4294967296 if a >= 2147483648 else a  # signed 32-bit
    iz = a & 127
    mag = -hz if hz < 0 else hz
    if mag < ZIG_K[iz]:
        return state, hz * ZIG_W[iz]
    return _normal_rest(state, inc, hz, iz)


@jit
def _normal_rest(state, inc, hz, iz):
    """`normal` after a first draw (hz its signed 32-bit value, iz its layer) that missed the
    fast path: the tail or the wedge test, and on a rejection the next draws, as in Marsaglia and
    Tsang's loop."""
    while True:
        x = hz * ZIG_W[iz]
        if iz == 0:  # the tail beyond r: Marsaglia's exponential method
            while True:
                state, u1 = _uniform(state, inc)
                state, u2 = _uniform(state, inc)
                t = -math.log(u1) / ZIG_R
                if -2.0 * math.log(u2) >= t * t:
                    return state, (ZIG_R + t) if hz > 0 else -(ZIG_R + t)
        state, u = _uniform(state, inc)
        if ZIG_F[iz] + u * (ZIG_F[iz - 1] - ZIG_F[iz]) < math.exp(-0.5 * x * x):
            return state, x
        state, a = pcg32(state, inc)
        hz = a - 4294967296 if a >= 2147483648 else a
        iz = a & 127
        mag = -hz if hz < 0 else hz
        if mag < ZIG_K[iz]:
            return state, hz * ZIG_W[iz]


@jit
def _fill_normals(state, inc, out) -> int:
    for i in range(out.shape[0]):
        state, out[i] = normal(state, inc)
    return state


def normals(stream: tuple[int, int], n: int) -> np.ndarray:
    """n standard normal numbers of a stream (state, increment), as the kernel draws them."""
    out = np.empty(int(n))
    _fill_normals(int(stream[0]), int(stream[1]), out)
    return out
