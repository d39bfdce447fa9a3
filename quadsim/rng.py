"""The kernel's random numbers: a PCG32 stream per run (O'Neill 2014, RXS-M-XS 32/32 output), in
integer arithmetic that stays below 2⁶³, so the compiled and the plain-Python path draw the same
numbers; Gaussian pairs by Marsaglia's polar method. A stream is (state, increment), both 32-bit,
the increment odd (`disturbance.rng_stream`)."""

from __future__ import annotations

import math

import numpy as np

from quadsim._jit import jit

MASK32 = 0xFFFFFFFF
_INV_2_32 = 1.0 / 4294967296.0


@jit(inline=True)
def pcg32(state, inc):
    """(next state, a uniform 32-bit integer) of the stream."""
    word = (((state >> ((state >> 28) + 4)) ^ state) * 277803737) & MASK32
    return (state * 747796405 + inc) & MASK32, (word >> 22) ^ word


@jit(inline=True)
def normal_pair(state, inc):
    """(next state, z1, z2): two independent standard normal numbers."""
    while True:
        state, a = pcg32(state, inc)
        state, b = pcg32(state, inc)
        u = (a + 0.5) * (2.0 * _INV_2_32) - 1.0
        v = (b + 0.5) * (2.0 * _INV_2_32) - 1.0
        s = u * u + v * v
        if 0.0 < s < 1.0:
            f = math.sqrt(-2.0 * math.log(s) / s)
            return state, u * f, v * f


@jit
def _fill_normals(state, inc, out) -> int:
    for i in range(0, out.shape[0] - 1, 2):
        state, out[i], out[i + 1] = normal_pair(state, inc)
    if out.shape[0] % 2:
        state, out[out.shape[0] - 1], _ = normal_pair(state, inc)
    return state


def normals(stream: tuple[int, int], n: int) -> np.ndarray:
    """n standard normal numbers of a stream (state, increment), as the kernel draws them."""
    out = np.empty(int(n))
    _fill_normals(int(stream[0]), int(stream[1]), out)
    return out
