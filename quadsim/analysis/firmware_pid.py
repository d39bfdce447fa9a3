"""The firmware PID cascade's linear analysis at hover (`quadsim.kernel.pid_law`, the firmware's
`controller_pid.c`): every loop a discrete-time loop at its own rate, with the firmware's gating,
filters, signs and units, on the scenario's sampled plant.

**The model.** At hover the cascade and the plant split into four independent axes (the controller
works in the body-yaw frame, where the drag is diagonal, so the split holds at any initial yaw):
x through pitch, y through roll, z through the thrust, and yaw. Each axis is the plant's hover
linearisation restricted to its states (`quadsim.analysis.linear`: the actuator gains of model
vs plant, the motor lag, the drag), its input the commanded wrench that the legacy mixer and
`motor_wrench` make of the PID's outputs (the model vehicle's f_max/65535 per PWM unit; the
int16 and PWM truncations, the limits and `powerDistributionCap` are inactive or below the
linear model's resolution at hover), and its PIDs as `pid.c` updates them: e = sp − y,
kp·e + kd·lpf2p(−Δy/T) + ki·Σe·T + kff·sp, the integral including the current error, each
filter's coefficients for its stage's period. The measurements carry the firmware's signs (the
legacy pitch: pitch and pitch rate negated) and units (degrees, deg/s). The rate and attitude PIDs
update every inner period, the velocity and position PIDs every outer period at the same instant,
first; the IMU's latency and the position source's latency and hold (`Disturbance`) are chains of
unit delays of the base step, as `quadsim.analysis.linear.sampled_closed_loop` models them. The
plant between updates is exact (zero-order hold, `zoh`).

**Loops** (`LOOPS`), each broken at its PID's output with the loops outside it open (their
setpoints fixed) and the loops inside it closed:

- rate_roll, rate_pitch, rate_yaw: at the rate PID's command (the mixer's input), 500 Hz;
- att_roll, att_pitch, att_yaw: at the attitude PID's rate setpoint, the rate loop closed, 500 Hz;
- vel_x, vel_y: at the velocity PID's pitch (roll) setpoint, attitude and rate loops closed;
  vel_z: at its thrust command; 100 Hz;
- pos_x, pos_y, pos_z: at the position PID's velocity setpoint, the velocity loop closed, 100 Hz.

A loop updated every T is linear and time-invariant at T (the inner loops run 1, 5 or 10 times
within it, the same way every period): lifted exactly over T it is L(z) = −C·(zI − M)⁻¹·N, the
return ratio of the broken signal, and its margins are those of L(e^{jωT}) for 0 < ω ≤ π/T
(the Nyquist frequency bounds every grid; the margins' conventions are `quadsim.analysis`'s:
gain, phase, delay and disk margins). "no delay" drops the latencies and the position source's
hold; a discrete loop's own hold is its sampling and stays.

**Stability** is that of the whole sampled closed loop (each axis with every loop closed, lifted
over the period of all its updates); its poles z per inner period, and as s = ln(z)/T_P the
`Analysis.poles`. The simultaneous (MIMO) disk margin at the plant input is not computed for
this law (its dynamic controller has no static gain K).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from quadsim.analysis.frequency import W_MIN_RPS, W_POINTS, margins
from quadsim.analysis.linear import _Ctx, _ctx_of, _Pair, _pair, _Parts, _plant_ss, zoh
from quadsim.kernel.layout import P_FMAX, P_KAPPA, P_L, P_MIX
from quadsim.model.vehicle import Vehicle

LOOPS = ("rate_roll", "rate_pitch", "rate_yaw", "att_roll", "att_pitch", "att_yaw",
         "vel_x", "vel_y", "vel_z", "pos_x", "pos_y", "pos_z")
"""The cascade's loops, as `Analysis.loops` names them: the gains' loop prefix and the axis."""

_DEG = 180.0 / math.pi
_PWM = 65535.0
_THRUST_SCALE = 1000.0  # position_controller_pid.c's thrustScale

# The legacy mixer (power_distribution_quadrotor.c): motor i = thrust + roll·(−½, −½, ½, ½)_i
# + pitch·(½, −½, −½, ½)_i + yaw·(1, −1, 1, −1)_i, yaw as control_t holds it
_MIXER = np.array([[1.0, -0.5, 0.5, 1.0], [1.0, -0.5, -0.5, -1.0], [1.0, 0.5, -0.5, 1.0], [1.0, 0.5, 0.5, -1.0]])


@dataclass(frozen=True)
class _Axis:
    """One axis of the split: its plant states in the 12-state hover model, its input channel
    (F, M1, M2, M3), its PIDs' kernel indices, the signs of its measurements and command."""

    name: str
    channel: int
    rate_state: int  # ω (or the velocity for z)
    angle_state: int  # the Euler angle (or the position for z)
    horizontal: tuple[int, int] | None  # (velocity, position) states driven by the angle, or None
    sign: float  # the firmware's measurement sign (legacy pitch: −1)
    out_sign: float  # control_t's sign of the rate PID's output (yaw: −1)
    to_angle: float  # attitude setpoint per velocity PID output (pitch_sp = −PID_vx, roll_sp = −PID_vy)
    loops: tuple[str, ...]  # (rate, att, vel, pos) loop names it carries, None where absent
    pids: tuple[tuple[str, int], ...]  # the gains' (loop, axis) of each of those loops


_AXES = (
    _Axis("x", 2, 10, 7, (3, 0), -1.0, 1.0, -1.0, ("rate_pitch", "att_pitch", "vel_x", "pos_x"),
          (("rate", 1), ("att", 1), ("vel", 0), ("pos", 0))),
    _Axis("y", 1, 9, 6, (4, 1), 1.0, 1.0, -1.0, ("rate_roll", "att_roll", "vel_y", "pos_y"),
          (("rate", 0), ("att", 0), ("vel", 1), ("pos", 1))),
    _Axis("yaw", 3, 11, 8, None, 1.0, -1.0, 0.0, ("rate_yaw", "att_yaw"), (("rate", 2), ("att", 2))),
    _Axis("z", 0, 5, 2, None, 1.0, 1.0, 0.0, ("vel_z", "pos_z"), (("vel", 2), ("pos", 2))),
)


def command_wrench(model: Vehicle, gains=None, thrust_N: float | None = None) -> np.ndarray:
    """W (4, 4): the commanded wrench (F [N], τx, τy, τz [N·m]) per unit of the mixer's inputs
    (thrust [PWM], roll, pitch, yaw as control_t holds them): the legacy mixer, each motor's thrust
    per PWM unit and `motor_wrench` of the model vehicle, without the truncations. A motor's thrust
    per PWM unit is f_max/65535 (battery-compensated), or with `gains.battery_v` set the slope
    c'(v)·V/65535 of the motors' cubic at the voltage v where a motor makes `thrust_N` [N] (the
    hover's; default a quarter of the model's weight)."""
    veh = model.packed()
    S = np.asarray(veh[P_MIX:P_MIX + 12], dtype=float).reshape(3, 4)
    J = np.vstack([np.ones(4), veh[P_L] * S[0], veh[P_L] * S[1], veh[P_KAPPA] * S[2]])
    per_pwm = veh[P_FMAX] / _PWM
    if gains is not None and gains.battery_v > 0.0:
        c = gains.motor_cubic(model)
        v = motor_voltage(c, model.hover_thrust_N / 4.0 if thrust_N is None else thrust_N)
        per_pwm = (c[1] + v * (2.0 * c[2] + 3.0 * v * c[3])) * gains.battery_v / _PWM
    return J @ _MIXER * per_pwm


def motor_voltage(cubic, thrust_N: float) -> float:
    """The motor voltage [V] at which the voltage-to-thrust cubic makes thrust_N [N]: the root of
    its increasing branch (Newton from 3 V; the firmware inverts the same cubic in closed form)."""
    c0, c1, c2, c3 = cubic
    v = 3.0
    for _ in range(50):
        f = c0 + v * (c1 + v * (c2 + v * c3)) - thrust_N
        v -= f / (c1 + v * (2.0 * c2 + 3.0 * v * c3))
    return v


def hover_command(gains, model: Vehicle, thrust_N: float) -> float:
    """The motor command [PWM] at which a motor makes thrust_N [N]: thrust_N/f_max·65535 when
    battery-compensated, else the cubic's voltage over the supply's."""
    if gains.battery_v > 0.0:
        return motor_voltage(gains.motor_cubic(model), thrust_N) / gains.battery_v * _PWM
    return thrust_N / model.packed()[P_FMAX] * _PWM


def _filter(cutoff_hz: float, T: float) -> tuple[float, ...] | None:
    """lpf2p's (b0, b1, b2, a1, a2) for the cutoff at the sample rate 1/T, as the kernel's law sets
    them (`pid_law.lpf2p_coefficients`); None: no filter."""
    from quadsim.kernel.pid_law import lpf2p_coefficients  # compiled: loaded by the PID's analysis only

    c = tuple(float(x) for x in lpf2p_coefficients(float(cutoff_hz), float(T)))
    return None if c[0] == 0.0 else c


class _Rows:
    """Linear signals as rows over the extended state at the start of a period (and the inputs):
    the model's coordinates are allocated first, then one period is stepped on the rows."""

    def __init__(self):
        self.names: list[str] = []
        self.inputs: list[str] = []

    def add(self, name: str) -> int:
        self.names.append(name)
        return len(self.names) - 1

    def size(self) -> int:
        return len(self.names) + len(self.inputs)

    def unit(self, i: int) -> np.ndarray:
        e = np.zeros(self.size())
        e[i] = 1.0
        return e

    def input(self, name: str) -> np.ndarray:
        return self.unit(len(self.names) + self.inputs.index(name))


class _PID:
    """pid.c's pidUpdate on rows: its memory (integral, last measurement, the filter's two delay
    elements) as model coordinates; those that reach no output are left out (the integral of a
    PID with ki 0: a mode at z = 1 that nothing sees; the filter's without a filter)."""

    def __init__(self, rows: _Rows, label: str, terms: tuple[float, ...], T: float):
        self.kp, self.ki, self.kd, self.kff = terms[:4]
        self.T, self.filt = T, _filter(terms[5], T)
        mem = [m for m in ("integral", "last", "d1", "d2")
               if not (m == "integral" and self.ki == 0.0) and not (m in ("d1", "d2") and self.filt is None)]
        self.idx = {m: rows.add(f"{label}.{m}") for m in mem}

    def start(self, rows: _Rows) -> None:
        z = np.zeros(rows.size())
        self.mem = [rows.unit(self.idx[m]) if m in self.idx else z for m in ("integral", "last", "d1", "d2")]

    def update(self, desired: np.ndarray, measured: np.ndarray) -> np.ndarray:
        integ, last, d1, d2 = self.mem
        e = desired - measured
        deriv = -(measured - last) / self.T
        if self.filt is not None:
            b0, b1, b2, a1, a2 = self.filt
            d0 = deriv - d1 * a1 - d2 * a2
            deriv = d0 * b0 + d1 * b1 + d2 * b2
            d2, d1 = d1, d0
        integ = integ + e * self.T
        self.mem = [integ, measured, d1, d2]
        return self.kp * e + self.kd * deriv + self.ki * integ + self.kff * desired

    def end(self) -> list[tuple[int, np.ndarray]]:
        now = dict(zip(("integral", "last", "d1", "d2"), self.mem, strict=True))
        return [(i, now[m]) for m, i in self.idx.items()]


@dataclass(frozen=True)
class Lifted:
    """One axis lifted over its period: z_{k+1} = M·z_k + N·u_k (u: the inputs, held over the
    period), y_k = C·z_k (the outputs computed at the period's start); `names` its coordinates."""

    M: np.ndarray
    N: np.ndarray
    C: np.ndarray
    names: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    period_s: float
    step_s: float


def _timing(ctx: _Ctx, delay: bool) -> tuple[int, float, int, int, int, int, int]:
    """(g, h, steps of h per inner update, inner updates per outer one, IMU latency, position
    latency [steps of h], inner updates per position sample)."""
    la, lp = (ctx.latency_steps, ctx.latency_pos_steps) if delay else (0, 0)
    g = math.gcd(math.gcd(ctx.steps_per_inner, la), lp)
    return (g, ctx.dt_s * g, ctx.steps_per_inner // g, max(1, ctx.inner_per_outer), la // g, lp // g,
            max(1, ctx.pos_every) if delay else 1)


def lifted_axis(gains, axis: _Axis, p: _Pair, W: np.ndarray, ctx: _Ctx, *, stages: tuple[str, ...],
                break_at: str | None = None, delay: bool = True) -> Lifted:
    """The linear model of one axis over one period of its outermost stage: `stages` the PIDs that
    run ('rate', 'att', 'vel', 'pos', the outer ones open when absent: their output fixed at 0),
    `break_at` the loop whose PID output is replaced by the input 'v' (its computed value the
    output 'y'); the input 'ref' is the outermost PID's setpoint (the step of a step response),
    'bias' a commanded thrust added to the velocity PID's (z only: thrust base − hover [N]).
    Outputs also 'pos', 'vel', 'angle', 'rate' (the plant's, at the period's start)."""
    Ap, Bp = _plant_ss(p)
    ch = axis.channel
    lag = [12 + j for j, c in enumerate(np.nonzero(p.tau > 0.0)[0]) if c == ch]
    states = [axis.rate_state, axis.angle_state] + (list(axis.horizontal) if axis.horizontal and
                                                   ("vel" in stages or "pos" in stages) else []) + lag
    others = [i for i in range(Ap.shape[0]) if i not in states]
    As, bs = Ap[np.ix_(states, states)], Bp[states, ch]
    if np.any(Ap[np.ix_(states, others)]) or np.any(np.delete(Bp[states], ch, axis=1)):
        raise ValueError(f"analysis: the firmware PID's {axis.name} axis does not split from the others at hover "
                         "(an asymmetric vehicle or drag): no loop-at-a-time analysis")
    _, h, n_in, n_out, la, lp, pos_every = _timing(ctx, delay)
    outer = "vel" in stages or "pos" in stages
    inner = "rate" in stages
    per_period = math.lcm(n_out, pos_every) if outer else 1
    if break_at is not None and outer and per_period != n_out:
        raise ValueError("analysis: the firmware PID's velocity and position loops are analysed when the "
                         "position source updates with them (disturbance.position_rate_hz a multiple of "
                         f"the outer rate {1.0 / (n_out * n_in * h):g} Hz)")
    Phi, Gam = zoh(As, bs.reshape(-1, 1), h)
    Gam = Gam[:, 0]
    T_in, T_out = n_in * h, n_in * n_out * h
    rows = _Rows()
    xs = [rows.add(f"plant.{i}") for i in states]
    r_i, a_i = 0, 1  # the rate and angle (velocity and position for z) among the axis' states
    pids = {}
    for loop, (kind, ax) in zip(axis.loops, axis.pids, strict=True):
        if kind in stages:
            pids[kind] = _PID(rows, loop, gains.pid(kind, ax), T_in if kind in ("rate", "att") else T_out)
    imu = [[rows.add(f"imu.{j}.{q}") for q in ("rate", "angle")] for j in range(la if inner else 0)]
    pos_q = (2, 3) if axis.horizontal else (r_i, a_i)  # the position source's (velocity, position)
    src = [[rows.add(f"source.{j}.{q}") for q in ("vel", "pos")] for j in range(lp if outer else 0)]
    held_src = [rows.add(f"source.held.{q}") for q in ("vel", "pos")] if outer else []
    held_sp = rows.add("held.outer") if outer else None
    held_u = rows.add("held.u")
    rows.inputs = ["v", "ref", "bias"]
    X = [rows.unit(i) for i in xs]
    for pid in pids.values():
        pid.start(rows)
    ha = [[rows.unit(i) for i in q] for q in imu]
    hp = [[rows.unit(i) for i in q] for q in src]
    PS = [rows.unit(i) for i in held_src]
    SP = rows.unit(held_sp) if held_sp is not None else np.zeros(rows.size())
    U = rows.unit(held_u)
    v, ref, bias = rows.input("v"), rows.input("ref"), rows.input("bias")
    y = np.zeros(rows.size())
    out0 = {"pos": X[pos_q[1]] if outer else X[a_i], "vel": X[pos_q[0]] if outer else X[r_i],
            "angle": X[a_i], "rate": X[r_i]}
    rho = axis.out_sign * W[ch, ch]  # commanded wrench per rate PID output
    if ch == 0:
        rho = _THRUST_SCALE * W[0, 0]  # thrust = 1000·PID_vz + base
    for j in range(n_in * per_period):
        if j % n_in == 0:
            i = j // n_in
            if outer and i % pos_every == 0:
                PS = [q.copy() for q in (hp[lp - 1] if lp else [X[pos_q[0]], X[pos_q[1]]])]
            if outer and i % n_out == 0:
                vsp = pids["pos"].update(ref, PS[1]) if "pos" in pids else ref
                if break_at == "pos":
                    y, vsp = vsp, v
                out = pids["vel"].update(vsp, PS[0])
                if break_at == "vel":
                    y, out = out, v
                SP = out if ch == 0 else axis.to_angle * out
                if ch == 0:
                    U = rho * SP + bias
            if inner:
                rate_m, ang_m = ha[la - 1] if la else (X[r_i], X[a_i])
                asp = SP if outer else ref
                rsp = pids["att"].update(asp, axis.sign * _DEG * ang_m) if "att" in pids else asp
                if break_at == "att":
                    y, rsp = rsp, v
                out = pids["rate"].update(rsp, axis.sign * _DEG * rate_m)
                if break_at == "rate":
                    y, out = out, v
                U = rho * out
        if inner and la:
            ha = [[X[r_i].copy(), X[a_i].copy()], *ha[:-1]]
        if outer and lp:
            hp = [[X[pos_q[0]].copy(), X[pos_q[1]].copy()], *hp[:-1]]
        X = [sum(Phi[r, c] * X[c] for c in range(len(X))) + Gam[r] * U for r in range(len(X))]
    new = dict(zip(xs, X, strict=True))
    for pid in pids.values():
        new.update(pid.end())
    for q, vals in zip(imu, ha, strict=True):
        new.update(zip(q, vals, strict=True))
    for q, vals in zip(src, hp, strict=True):
        new.update(zip(q, vals, strict=True))
    new.update(zip(held_src, PS, strict=True))
    if held_sp is not None:
        new[held_sp] = SP
    new[held_u] = U
    n = len(rows.names)
    Z = np.array([new[i] for i in range(n)])
    outs = {"y": y, **out0}
    C = np.array([outs[k][:n] for k in outs])
    return Lifted(M=Z[:, :n], N=Z[:, n:], C=C, names=tuple(rows.names), inputs=tuple(rows.inputs),
                  outputs=tuple(outs), period_s=(T_out * per_period / n_out) if outer else T_in, step_s=h)


def _loop_response(lm: Lifted) -> Callable:
    """s (array) -> L(e^{sT}) = −C_y·(zI − M)⁻¹·N_v of a lifted loop."""
    M, b, c = lm.M, lm.N[:, 0], lm.C[0]
    n = M.shape[0]
    eye = np.eye(n)
    T = lm.period_s

    def L(s):
        s = np.asarray(s, dtype=complex)
        z = np.exp(s.reshape(-1) * T)
        x = np.linalg.solve(z[:, None, None] * eye - M, np.broadcast_to(b, (z.size, n))[..., None])[..., 0]
        return (-(x @ c)).reshape(s.shape)

    return L


def _loop_fn(with_delay: Callable, no_delay: Callable) -> Callable:
    """L(s, delay=True) of a loop from its two lifted responses."""
    return lambda s, delay=True: (with_delay if delay else no_delay)(s)


def nyquist_rps(period_s: float) -> float:
    """π/T: the top of a discrete loop's frequency axis [rad/s]."""
    return math.pi / period_s


def _grid(period_s: float) -> np.ndarray:
    top = nyquist_rps(period_s)
    n = max(200, int(round(W_POINTS * math.log10(top / W_MIN_RPS) / 6.0)))
    return np.logspace(math.log10(W_MIN_RPS), math.log10(top), n)


def _discrete_margins(L, period_s: float) -> dict:
    """`margins` of a discrete loop on (0, π/T]: the grid ends at the Nyquist frequency, where L
    is real, so a negative L there is a phase crossover the grid's sign changes cannot see."""
    w = _grid(period_s)
    Lw = L(1j * w)
    top = nyquist_rps(period_s)

    def at(x):
        return complex(L(np.array([1j * min(x, top)]))[0])

    m = margins(L, w, Lw=Lw, at=at)
    ln = complex(Lw[-1])
    if ln.real < 0.0 and abs(ln.imag) <= 1e-9 * abs(ln):
        gm = -20.0 * math.log10(abs(ln))
        known = [c for c in m["phase_crossovers"] if abs(c[0] - top) > 1e-9 * top]
        m["phase_crossovers"] = tuple(sorted([*known, (top, gm)]))
        gms = [c[1] for c in m["phase_crossovers"]]
        pos = [g for g in gms if g > 0.0]
        m["gm_db"] = min(pos) if pos else max(gms)
        m["wpc_rps"] = next(c[0] for c in m["phase_crossovers"] if c[1] == m["gm_db"])
        neg = [g for g in gms if g < 0.0]
        m["gm_low_db"] = max(neg) if neg else -math.inf
    return m


def _check_vehicle(model: Vehicle, gains, p: _Pair, plant: Vehicle) -> np.ndarray:
    W = command_wrench(model, gains, _motor_thrust_at_hover(p, plant))
    off = W - np.diag(np.diag(W))
    if np.max(np.abs(off)) > 1e-12 * np.max(np.abs(W)):
        raise ValueError("analysis: the firmware PID's mixer couples the axes on this vehicle (not an X "
                         "quadrotor with a symmetric mixer): no loop-at-a-time analysis")
    return W


def _motor_thrust_at_hover(p: _Pair, plant: Vehicle) -> float:
    """The thrust [N] each motor is commanded at hover: the plant's weight over 4 and its kF ratio."""
    return plant.mass_kg * plant.gravity_mps2 / (4.0 * p.act[0])


def pid_parts(gains, model: Vehicle, plant: Vehicle, ctx: _Ctx) -> _Parts:
    """The analysis parts of the firmware PID cascade (module docstring)."""
    p = _pair(model, plant, 0.0, ctx.drag)
    W = _check_vehicle(model, gains, p, plant)
    _, h, n_in, n_out, _, _, _ = _timing(ctx, True)
    T_in, T_out = n_in * h, n_in * n_out * h
    loops, periods, desc, delays = {}, {}, {}, {}
    kinds = ("rate", "att", "vel", "pos")
    what = {"rate": "the rate PID's command (attitude loop open)",
            "att": "the attitude PID's rate setpoint (rate loop closed, position loop open)",
            "vel": "the velocity PID's output (attitude and rate loops closed, position loop open)",
            "pos": "the position PID's velocity setpoint (velocity loop closed)"}
    for axis in _AXES:
        have = [k for k, _ in axis.pids]
        for name, kind in zip(axis.loops, have, strict=True):
            stages = tuple(k for k in kinds[:kinds.index(kind) + 1] if k in have)
            loops[name] = _loop_fn(*(_loop_response(lifted_axis(gains, axis, p, W, ctx, stages=stages, break_at=kind,
                                                                delay=d)) for d in (True, False)))
            inner = kind in ("rate", "att")
            periods[name] = T_in if inner else T_out
            desc[name] = f"{name.replace('_', ' ')}, broken at {what[kind]}"
            delays[name] = (0.5 * T_in + ctx.latency_s) if inner else (0.5 * T_out + ctx.position_extra_s)
    loops = {k: loops[k] for k in LOOPS}

    def margins_of(delay: bool) -> dict:
        return {k: _discrete_margins(lambda s, f=f: f(s, delay), periods[k]) for k, f in loops.items()}

    def sampled() -> dict:
        return sampled_pid(gains, p, W, ctx)

    return _Parts(loops=loops, descriptions=desc, K_law=None, A_cl=None, B_ref=None, K=None, delays=delays,
                  pair=p, ctx=ctx, margins_of=margins_of, sampled=sampled,
                  w_max={k: nyquist_rps(T) for k, T in periods.items()})


def sampled_pid(gains, p: _Pair, W: np.ndarray, ctx: _Ctx) -> dict:
    """The whole sampled closed loop (every axis, every loop closed, lifted over the period of all
    its updates): the keys of `quadsim.analysis.linear.sampled_closed_loop`, "poles_s" the poles
    as s = ln(z_P)/T_P."""
    _, h, n_in, n_out, la, lp, pos_every = _timing(ctx, True)
    lifted = [lifted_axis(gains, axis, p, W, ctx, stages=tuple(k for k, _ in axis.pids)) for axis in _AXES]
    period = max(lm.period_s for lm in lifted)  # the others' divide it (yaw: the inner period)
    # each axis' poles over the common period: z^(P/T_axis), a whole power
    ev = np.concatenate([np.linalg.eigvals(lm.M).astype(complex) ** int(round(period / lm.period_s))
                         for lm in lifted])
    n_states = sum(lm.M.shape[0] for lm in lifted)
    rho = float(np.max(np.abs(ev))) if ev.size else 0.0
    T_in = n_in * h
    per_inner = T_in / period
    z = ev[np.abs(ev) > 1e-12]
    z = z[np.argsort(-np.abs(z))]
    with np.errstate(divide="ignore"):
        zi = np.abs(z) ** per_inner * np.exp(1j * np.angle(z) * per_inner)
        re = math.log(rho) / period if rho > 0.0 else -math.inf
    s = np.log(z.astype(complex)) / period
    s = s[np.lexsort((s.imag, s.real))]
    return {"stable": bool(rho < 1.0), "max_abs_pole_z": rho ** per_inner, "re_per_s": re, "sample_s": T_in,
            "step_s": h, "period_s": period, "states": int(n_states), "latency_steps": int(la),
            "latency_pos_steps": int(lp), "lifted": bool(period > T_in), "poles_z": zi, "poles_s": s}


def step_response(scenario, offset_m=(0.0, 0.0, 0.0), duration_s: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """The linear model's flight of the firmware PID from hover at `offset_m` from its setpoint
    (the cascade as `controllerPidReinitialize` leaves it: the position PIDs' last measurement
    the offset, every other memory 0, so a thrust base that is not the hover thrust shows as in
    flight): (t (n,) [s], position (n, 3) [m] relative to the
    setpoint), one sample per outer period. The check of the model against the kernel
    (tests/test_analysis_pid.py)."""
    ctx = _ctx_of(scenario, True)
    model, plant, gains = scenario.design_vehicle, scenario.vehicle, scenario.gains
    p = _pair(model, plant, 0.0, True)
    W = _check_vehicle(model, gains, p, plant)
    hover_pwm = hover_command(gains, model, _motor_thrust_at_hover(p, plant))
    out = {}
    for axis in _AXES:
        if axis.name == "yaw":
            continue
        lm = lifted_axis(gains, axis, p, W, ctx, stages=tuple(k for k, _ in axis.pids))
        idx = {n: i for i, n in enumerate(lm.names)}
        z = np.zeros(lm.M.shape[0])
        off = offset_m["xyz".index(axis.name)]
        pos_state = axis.horizontal[1] if axis.horizontal else axis.angle_state
        z[idx[f"plant.{pos_state}"]] = off
        z[idx[f"{axis.loops[-1]}.last"]] = off  # the position PID's last measurement: the position
        for c in (c for c in lm.names if c.startswith("source.") and c.endswith(".pos")):
            z[idx[c]] = off  # the position source's history: the start
        u = np.zeros(len(lm.inputs))
        if axis.name == "z":  # thrust = thrust_base + 1000·PID_vz: the base's distance from hover
            u[lm.inputs.index("bias")] = (gains.thrust_base - hover_pwm) * W[0, 0]
        n = int(round(duration_s / lm.period_s)) + 1
        ys = np.empty(n)
        ci = lm.outputs.index("pos")
        for k in range(n):
            ys[k] = lm.C[ci] @ z
            z = lm.M @ z + lm.N @ u
        out[axis.name] = ys
    t = np.arange(len(out["x"])) * lm.period_s
    return t, np.column_stack([out["x"], out["y"], out["z"]])
