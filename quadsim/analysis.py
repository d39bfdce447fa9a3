"""Control-engineering views of a scenario (headless, pure): step-response metrics, the loop transfer
functions of the PD cascade and of the LQR at hover, their stability margins, the closed-loop poles,
and the margins under random plant-parameter errors.

    a = quadsim.analysis.analyze(scenario)
    a.loops["z"].pm_deg, a.bode("roll"), a.poles, a.format_table(), a.to_dict()
    quadsim.analysis.loop_margins(scenario)   # what a tuner reads of it: disk, delay, phase and gain
                                              # margins per loop and the sampled stability, faster

**Linear model.** The hover linearisation of `controllers.lqr.hover_linearization` (12 states
q = (r, ṙ, (φ, θ, ψ), (p, q, r)), inputs u = (F − m·g, M1, M2, M3)) of the *plant*
(`scenario.vehicle`), plus

- its linear drag −D·v/m (body axes, rotated by the yaw; `drag=False` drops it: the textbook and
  LQR-design model, whose closed forms the docstrings quote);
- the actuator chain from the commanded to the applied wrench: the mixer is the controller's model
  (`scenario.design_vehicle`), the plant's kF, arm and kM/kF make the wrench, so the gains are
  r = kF_plant/kF_model on F, r·L_plant/L_model on M1, M2, r·γ_plant/γ_model on M3 (γ = kM/kF; 1 with
  the course simulator's pass-through yaw, `yaw_through_rotors=False`);
- the motor lag 1/(τs + 1), τ = 1/`motor_lag_per_s` of the plant, on F, M1, M2 and on M3 when the
  yaw goes through the rotors (None: no lag). For identified rotors τ = 2/(λ_up + λ_down), the
  rotor dynamics linearised at hover (`quadsim.model.vehicles.rotor_rates_at_hover`: the mean of
  the spin-up and spin-down rates, as a small oscillation sees both), and the yaw moment per
  commanded yaw moment is the torque curve's slope per thrust slope at hover over the mixer's κ.
  The propellers' gyroscopic torque has no linear term at hover (Σ s_i·Ω_i = 0 there).

The controller's laws use the model's mass, inertia and g, so parameter errors scale the loop gains
by model/plant ratios (m_model/m_plant on z, I_model/I_plant on the attitude loops, g_plant/g_model
on x, y).

**Delays** (exact e^{−sτ} in every frequency response, never Padé). A loop updated every T holds its
output: the zero-order hold is modelled as its mean delay T/2 (its sinc magnitude, −0.14 dB at a
tenth of the sampling rate, is neglected). The kernel updates the outer and the inner loop at the
same instants (the outer rate divides the inner one), so each signal path is held once, at the rate
of the loop that samples it:

- attitude paths (the PD's φ, θ, ψ and rate feedback) and every LQR channel: T = 1/inner_rate_hz;
- position paths (the PD's r, ṙ feedback, through θ_des / φ_des, and its thrust u1, which the outer
  loop computes): T = 1/outer_rate_hz (equal to the inner delay at the default rates).

The measurement latencies are added: the IMU's (`latency_s`) to the attitude paths and every LQR
channel, the position source's (`position_latency_s`, default `latency_s`) plus half its period
(`position_rate_hz`: the source's hold) to the position paths. "no_delay" margins drop the holds
and the latencies (the motor lag stays).

**PD loops** (at hover, ψ = 0; with equal roll/pitch gains and equal x/y drag the numbers hold at
any yaw). Without errors, lag, drag or delay:

- "z": broken at the thrust input: L = (kd_z·s + kp_z)/s²;
- "roll", "pitch", "yaw": broken at the moment input, position loop open (φ_des, θ_des, ψ_T fixed):
  L = (kd·s + kp)/s² (the derivative acts on the measured rate; M = I·(kp·e − kd·ω));
- "x" (through pitch), "y" (through roll): broken at the position loop's output θ_des (φ_des), the
  attitude loop closed inside: L = (kd·s + kp)·T_att(s)/s², T_att = kp_att/(s² + kd_att·s + kp_att)
  (the derivative on the measurement only puts no zero in T_att).

**LQR loops** ("thrust", "M1", "M2", "M3"): loop at a time at the plant input, the other three
channels closed (with their delays and lags): L_i = G_ii − G_i,o·(I + G_o,o)⁻¹·G_o,i for
G(s) = K·(sI − A)⁻¹·B·E(s), E the channels' actuator gain, lag and delay; u = −K·q, so a stable
design has positive margins. The design is `LQRGains.design(model, ψ0)`, ψ0 the trajectory's
initial yaw.

**Margins** (`margins`): L(jω) on a log grid (1e-2 … 1e4 rad/s, 2000 points, extended by decades
while |L| > 1 at the top, up to 1e9 rad/s), crossings refined with `scipy.optimize.brentq` on the
exact expression.
- pm_deg: the phase margin in (−180°, 180°], the smallest over the gain crossovers (python-control
  takes the smallest |PM|: the same for one crossover), wc_rps its frequency; inf without a
  crossover, NaN when |L| > 1 still at the top of the grid.
- gm_db: the upper gain margin, the smallest positive one over the phase crossovers (L real
  negative), wpc_rps its frequency; when every crossover has |L| > 1, the one closest to 0 dB
  (negative: the gain must fall); inf when the phase never crosses −180°. gm_low_db: the lower
  gain margin (the gain reduction a conditionally stable loop tolerates: the negative margin
  closest to 0 dB; −inf if none).
- dm_s: the delay margin, the extra delay the loop tolerates: min over the crossovers of
  PM [rad]/ωc (0 when a PM ≤ 0, inf without crossover).
Far above the default grid (report-LQR gains) the grid may miss phase crossovers of the delayed
loop; the gain crossover and its PM stay exact, and the delay-free delay margin tells.

  Every gain crossover is kept (`crossovers`: (ω, PM) …, and `phase_crossovers`: (ω, GM) of the
  refined ones); dm_w_rps: the crossover that limits the delay margin.
- disk_margin: the balanced (skew 0) disk margin α = min 2|1 + L|/|1 − L| over the grid (exact
  delays), disk_gm_db = 20·log10((2 + α)/(2 − α)), disk_pm_deg = 2·atan(α/2) (`disk_margin_of`;
  python-control's `disk_margins` formula, which takes only rational systems).

**Poles**: eigenvalues of the delay-free linear closed loop (plant, errors, drag, actuator gains;
the motor lag adds one state per lagged channel) under u = K·(q_des − q); for the PD the cascade
linearised into K (4, 12).

**Stability** (`stable`, `max_abs_pole_z`, `pole_re_per_s`, `sampled`) is decided by the sampled
closed loop (`sampled_closed_loop`), never by a crossover: the continuous plant above discretised
exactly (zero-order hold, expm) over the base step h (the inner period, or the greatest common
divisor of it and the two latencies in physics steps), the IMU's and the position source's
latencies as chains of unit delays, the PD's outer loop (every inner_per_outer inner updates) and
the position source's hold (every pos_every) as held values, the linear law K_law; the periodic
model lifted exactly over its period (a multiple of the inner period: lcm of the two), stable iff
the monodromy's spectral radius ρ_P < 1. max_abs_pole_z is ρ per inner period (ρ_P^(T_in/T_P)),
pole_re_per_s = ln ρ_P/T_P. The warnings follow it: "unstable" only when it is unstable; a
stable closed loop with a loop whose PM ≤ 0 (several gain crossovers) names its disk margin.
Disk margins and the delay-approximated loops presume a stable closed loop (when it is not, the
simultaneous margin is 0).

**MIMO disk margin** (`simultaneous`): the loop broken at the four plant inputs at once,
L = K·D(s)·(sI − A)⁻¹·B·E(s) (D: the position-path and attitude-path delays, exact) gives the
loop-at-a-time disk margin of each input (`per_input`, from [(I + L)⁻¹]_ii) and the simultaneous
one, 1/max μ(S − I/2) over diagonal complex Δ, μ bounded above by D-scaling (`_mu_upper`; a
guaranteed lower bound of α; python-control needs slycot for it). `worst_loop`: the loop of
`loops` with the smallest disk margin.
"""

from __future__ import annotations

import cmath
import collections
import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np
from scipy.optimize import brentq

from quadsim.model.controllers import REGISTRY, Cascade, StateFeedback
from quadsim.model.controllers.lqr import hover_linearization
from quadsim.model.controllers.registry import label_of
from quadsim.model.vehicle import Vehicle
from quadsim.model.vehicles import rotor_rates_at_hover
from quadsim.simulation.simulate import Scenario

PM_WARN_DEG = 30.0
GM_WARN_DB = 6.0
DISK_WARN = 0.35  # a loop's disk margin α below this is fragile: it tolerates less than ±3 dB, ±20° at once
W_MIN_RPS, W_MAX_RPS, W_POINTS = 1e-2, 1e4, 2000
W_TOP_LIMIT_RPS = 1e9  # the grid is extended upwards at most to here
_PER_DECADE = W_POINTS / math.log10(W_MAX_RPS / W_MIN_RPS)
_REFINE = 2  # phase crossovers refined per sign of their margin (the best by the grid estimate)
PD_LOOPS = ("x", "y", "z", "roll", "pitch", "yaw")
LQR_LOOPS = ("thrust", "M1", "M2", "M3")
INPUTS = ("F", "M1", "M2", "M3")  # the plant inputs where the MIMO loop is broken


# ---------------------------------------------------------------------------------------------
# step-response metrics
# ---------------------------------------------------------------------------------------------

LoopFn = Callable[[np.ndarray], np.ndarray]  # L(s) on a complex array s (any shape)


def frequency_grid(L: LoopFn | None = None, w_min: float = W_MIN_RPS, w_max: float = W_MAX_RPS,
                   points: int = W_POINTS, *, at: Callable[[float], complex] | None = None,
                   top: float | None = None) -> np.ndarray:
    """The log grid [rad/s] of the margins; with L (or at: ω -> L(jω)), extended by decades (same
    density) while |L(jω)| > 1 at the top, up to W_TOP_LIMIT_RPS (a crossover above the default
    range); top: the grid's top, given (a whole number of decades above w_max)."""
    if top is None:
        top = _grid_top(L, at, w_max)
    n = points if top == w_max else int(round(points + _PER_DECADE * math.log10(top / w_max)))
    return np.logspace(math.log10(w_min), math.log10(top), n)


def _grid_top(L: LoopFn | None, at: Callable[[float], complex] | None = None, w_max: float = W_MAX_RPS) -> float:
    """The top of `frequency_grid(L, at=at)`: w_max times the decades while |L| > 1 there."""
    top = w_max
    if L is not None or at is not None:
        if at is not None:
            f = at
        else:
            assert L is not None
            f = _scalar(L)
        while top < W_TOP_LIMIT_RPS and abs(f(top)) > 1.0:
            top *= 10.0
    return top


def _scalar(L: LoopFn) -> Callable[[float], complex]:
    return lambda w: complex(np.asarray(L(np.array([1j * w])))[0])


def _memo(f: Callable[[float], complex]) -> Callable[[float], complex]:
    """f remembered per frequency: the sign checks, the root finder's end points and the margin at
    the root it returns evaluate the same few frequencies."""
    seen: dict[float, complex] = {}

    def g(x: float) -> complex:
        x = float(x)
        v = seen.get(x)
        if v is None:
            v = seen[x] = f(x)
        return v

    return g


def margins(L: LoopFn, w: np.ndarray | None = None, *, Lw: np.ndarray | None = None,
            at: Callable[[float], complex] | None = None) -> dict:
    """Stability margins of the loop L (a function of complex s, vectorised; negative feedback 1 + L).

    Conventions: module docstring.

    Parameters
    ----------
    L : callable
        s (complex array) -> L(s), vectorised.
    w : (N,) array_like or None, default None
        The frequency grid [rad/s] (None: `frequency_grid(L)`).
    Lw : (N,) complex array or None, default None
        L(jw) on the grid, if known.
    at : callable or None, default None
        ω -> L(jω) for one frequency (None: through L), for the root finder.

    Returns
    -------
    dict
        {"gm_db", "gm_low_db", "pm_deg", "wc_rps", "wpc_rps", "dm_s"}: gain margin [dB] (and the
        lower one), phase margin [deg], gain and phase crossover frequencies [rad/s], delay
        margin [s]; inf / nan where a crossover does not exist.

    Examples
    --------
    >>> from quadsim.analysis import margins
    >>> m = margins(lambda s: 10.0 / (s * (s + 1.0)))
    >>> round(m["pm_deg"], 2), round(m["wc_rps"], 3), round(m["dm_s"], 3), m["gm_db"]
    (17.96, 3.084, 0.102, inf)
    """
    if w is None:
        w = frequency_grid(L)
    w = np.asarray(w, dtype=float)
    Lw = L(1j * w) if Lw is None else np.asarray(Lw)
    f = _memo(_scalar(L) if at is None else at)
    with np.errstate(divide="ignore", invalid="ignore"):
        lm = np.log(np.abs(Lw))
        im = Lw.imag / np.abs(Lw)
    # gain crossovers: |L| = 1
    wcs, pms = [], []
    for i in np.nonzero(np.diff(np.sign(lm)) != 0)[0]:
        if np.isfinite(lm[i]) and np.isfinite(lm[i + 1]) and (abs(f(w[i])) - 1.0) * (abs(f(w[i + 1])) - 1.0) < 0:
            wc = brentq(lambda x: math.log(abs(f(x))), w[i], w[i + 1], xtol=1e-12, rtol=1e-12)
            wcs.append(wc)
            pms.append(math.degrees(np.angle(-f(wc))))
    # phase crossovers: L real and negative; refined: the few best candidates of each sign by
    # their grid estimate (a delayed loop far above its bandwidth crosses in every grid interval)
    idx = np.nonzero((np.diff(np.sign(im)) != 0) & np.isfinite(im[:-1]) & np.isfinite(im[1:])
                     & (Lw.real[:-1] + Lw.real[1:] < 0.0))[0]
    with np.errstate(divide="ignore"):
        est = -10.0 * np.log10(np.abs(Lw[idx]) * np.abs(Lw[idx + 1]))
    pos, neg = idx[est > 0.0], idx[est <= 0.0]
    pick = np.r_[pos[np.argsort(est[est > 0.0])[:_REFINE]], neg[np.argsort(-est[est <= 0.0])[:_REFINE]]]
    wps, gms = [], []

    def unit_imag(x):
        v = f(x)
        return v.imag / abs(v)

    for i in np.sort(pick):
        if unit_imag(w[i]) * unit_imag(w[i + 1]) >= 0.0:  # the grid's sign change was round-off
            continue
        wp = brentq(unit_imag, w[i], w[i + 1], xtol=1e-12, rtol=1e-12)
        v = f(wp)
        if v.real < 0.0:
            wps.append(wp)
            gms.append(-20.0 * math.log10(abs(v)) if v != 0 else math.inf)
    disk = disk_margin_of(Lw, w)
    out_lists = {"crossovers": tuple((float(x), float(y)) for x, y in zip(wcs, pms, strict=True)),
                 "phase_crossovers": tuple(sorted((float(x), float(y)) for x, y in zip(wps, gms, strict=True)))}
    if pms:
        k = int(np.argmin(pms))
        pm, wc = pms[k], wcs[k]
        dm = 0.0 if min(pms) <= 0.0 else min(math.radians(p) / x for p, x in zip(pms, wcs, strict=True))
    elif np.abs(Lw[-1]) > 1.0:  # the crossover lies above the grid: unknown
        pm, wc, dm = math.nan, math.nan, math.nan
    else:
        pm, wc, dm = math.inf, math.nan, math.inf
    gm, wp, gm_low = math.inf, math.nan, -math.inf
    if gms:
        g = np.asarray(gms)
        k = int(np.argmin(np.where(g > 0.0, g, np.inf))) if np.any(g > 0.0) else int(np.argmax(g))
        gm, wp = gms[k], wps[k]
        if np.any(g < 0.0):
            gm_low = float(np.max(g[g < 0.0]))
    dm_w = math.nan
    if pms and min(pms) > 0.0:
        dm_w = min(zip(pms, wcs, strict=True), key=lambda t: math.radians(t[0]) / t[1])[1]
    elif pms:
        dm_w = wcs[int(np.argmin(pms))]
    return {"gm_db": float(gm), "gm_low_db": gm_low, "pm_deg": float(pm), "wc_rps": float(wc),
            "wpc_rps": float(wp), "dm_s": float(dm), "dm_w_rps": float(dm_w), **out_lists, **disk}


def disk_margin_of(Lw: np.ndarray, w: np.ndarray | None = None) -> dict:
    """The balanced (skew σ = 0) disk margin of a SISO loop from its frequency response L(jω).

    α = min over ω of 1/|S − 1/2| = min 2·|1 + L|/|1 − L| (S = 1/(1 + L)): the loop stays stable
    for every gain change f in the disk (1 − α/2)/(1 + α/2) ≤ |f|, |f| ≤ (1 + α/2)/(1 − α/2),
    which gives disk_gm_db = 20·log10((2 + α)/(2 − α)) (inf for α ≥ 2) and
    disk_pm_deg = 2·atan(α/2) [deg] (90° for α ≥ 2). The formula of python-control's
    `disk_margins` (SISO, σ = 0), which takes only rational systems: here on a frequency response
    with the exact delays. Blight, Dailey, Gangsaas (1994); Seiler, Packard, Gahinet (2020), eq. 12.
    The margin presumes a stable closed loop (the caller's `stable`).

    Returns {"disk_margin", "disk_gm_db", "disk_pm_deg", "disk_w_rps"} (the last: the worst ω).

    Examples
    --------
    >>> import numpy as np
    >>> from quadsim.analysis import disk_margin_of
    >>> w = np.logspace(-3, 3, 20001)
    >>> d = disk_margin_of(2.0 / (1j * w), w)   # L = k/s: α = 2·min |jω + k|/|jω − k| = 2
    >>> round(d["disk_margin"], 6), d["disk_gm_db"], d["disk_pm_deg"]
    (2.0, inf, 90.0)
    """
    Lw = np.asarray(Lw, dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = 2.0 * np.abs(1.0 + Lw) / np.abs(1.0 - Lw)
    a = np.where(np.isnan(a), np.inf, a)
    if not a.size:
        return {"disk_margin": math.inf, "disk_gm_db": math.inf, "disk_pm_deg": math.inf, "disk_w_rps": math.nan}
    k = int(np.argmin(a))
    return {**_disk_numbers(float(a[k])), "disk_w_rps": float(w[k]) if w is not None else math.nan}


def _disk_numbers(alpha: float) -> dict:
    """(α, disk GM [dB], disk PM [deg]) of a balanced disk margin α."""
    gm = 20.0 * math.log10((2.0 + alpha) / (2.0 - alpha)) if alpha < 2.0 else math.inf
    pm = math.degrees(2.0 * math.atan(alpha / 2.0)) if alpha < 2.0 else 90.0
    return {"disk_margin": alpha, "disk_gm_db": gm, "disk_pm_deg": pm}


def bode_of(L: LoopFn, w: np.ndarray | None = None, *, w_ref: float | None = None):
    """(w [rad/s], |L| [dB], phase [deg]) of L on w (default: the margins' grid). The phase is
    unwrapped and shifted by whole turns so that at w_ref (a gain crossover: PM = phase + 180°
    there) it lies in (−360°, 0]; without w_ref the first point lies in (−270°, 90°]."""
    w = frequency_grid(L) if w is None else np.asarray(w, dtype=float)
    Lw = L(1j * w)
    with np.errstate(divide="ignore"):
        mag = 20.0 * np.log10(np.abs(Lw))
    ph = np.degrees(np.unwrap(np.angle(Lw)))
    if len(ph):
        if w_ref is not None and math.isfinite(w_ref) and w[0] <= w_ref <= w[-1]:
            p_ref = float(np.interp(math.log(w_ref), np.log(w), ph))
            ph -= 360.0 * math.ceil(p_ref / 360.0)
        elif not -270.0 < ph[0] <= 90.0:
            ph -= 360.0 * math.floor((ph[0] + 270.0) / 360.0)
    return w, mag, ph


# ---------------------------------------------------------------------------------------------
# the linear plant and actuators
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Pair:
    """Small-signal numbers of a (model, plant) pair, ψ the linearisation yaw."""

    m_ratio: float  # m_model / m_plant
    i_ratio: np.ndarray  # (3,) I_model / I_plant
    g_ratio: float  # g_plant / g_model
    act: np.ndarray  # (4,) applied / commanded wrench (F, M1, M2, M3)
    tau: np.ndarray  # (4,) motor lag time constants [s], 0 = none
    A: np.ndarray  # (12, 12) plant (drag included if asked)
    B: np.ndarray  # (12, 4) plant input matrix (physical inputs, before the actuator gains)
    drag: np.ndarray  # (3,) D/m_plant [1/s] per body axis (0 without drag)


def _pair(model: Vehicle, plant: Vehicle, yaw_rad: float, drag: bool) -> _Pair:
    r = plant.k_f / model.k_f
    arm = plant.arm_length_m / model.arm_length_m
    if plant.yaw_through_rotors:
        yaw = r * (plant.k_m / plant.k_f) / (model.k_m / model.k_f) if model.yaw_through_rotors else 0.0
    else:
        yaw = 1.0
    tau = motor_tau_s(plant)
    if plant.identified:  # the yaw moment of the torque curve's slope
        yaw = r * _torque_per_thrust(plant) / model.thrust_to_torque_m
    taus = np.array([tau, tau, tau, tau if plant.yaw_through_rotors else 0.0])
    A, B = hover_linearization(plant, yaw_rad)
    A = A.copy()
    d = np.asarray(plant.drag_Nspm, dtype=float) / plant.mass_kg if drag else np.zeros(3)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    A[3:6, 3:6] = -Rz @ np.diag(d) @ Rz.T
    return _Pair(m_ratio=model.mass_kg / plant.mass_kg,
                 i_ratio=np.asarray(model.inertia_kgm2, dtype=float) / np.asarray(plant.inertia_kgm2, dtype=float),
                 g_ratio=plant.gravity_mps2 / model.gravity_mps2 if model.gravity_mps2 > 0 else math.nan,
                 act=np.array([r, r * arm, r * arm, yaw]), tau=taus, A=A, B=B, drag=d)


def motor_tau_s(plant: Vehicle) -> float:
    """The motors' time constant in the linear analysis [s]: 1/`motor_lag_per_s` (0: ideal), or for
    identified rotors 2/(λ_up + λ_down) of their dynamics linearised at hover."""
    rates = rotor_rates_at_hover(plant) if plant.identified else None
    if rates is not None:
        return 2.0 / sum(rates)
    return 0.0 if plant.motor_lag_per_s is None else 1.0 / plant.motor_lag_per_s


def _torque_per_thrust(v: Vehicle) -> float:
    """dτ/df of an identified rotor at hover speed [m]: the yaw moment a thrust change brings."""
    w = float(v.rotor_speed_rpm(v.hover_thrust_N / 4.0))
    (_, a1, a2), (_, b1, b2) = v.thrust_poly, v.torque_poly
    return (b1 + 2.0 * b2 * w) / (a1 + 2.0 * a2 * w)


def _closed_loop(p: _Pair, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A_cl, B_ref) of the delay-free closed loop under u = K·(q_des − q): states (q (12), the
    applied wrench of each lagged channel), input q_des (12)."""
    lagged = np.nonzero(p.tau > 0.0)[0]
    free = np.nonzero(p.tau <= 0.0)[0]
    n = 12 + len(lagged)
    Acl = np.zeros((n, n))
    Bref = np.zeros((n, 12))
    GK = p.act[:, None] * K  # applied wrench per error
    Acl[:12, :12] = p.A - p.B[:, free] @ GK[free]
    Bref[:12] = p.B[:, free] @ GK[free]
    for j, c in enumerate(lagged):
        Acl[:12, 12 + j] = p.B[:, c]
        Acl[12 + j, :12] = -GK[c] / p.tau[c]
        Acl[12 + j, 12 + j] = -1.0 / p.tau[c]
        Bref[12 + j] = GK[c] / p.tau[c]
    return Acl, Bref


def _plant_ss(p: _Pair) -> tuple[np.ndarray, np.ndarray]:
    """(A_p, B_p) of the continuous plant from the commanded wrench u (4): states (q (12), the applied
    wrench of each lagged channel), the actuator gains and motor lags of `_closed_loop` (whose
    A_cl = A_p − B_p·K·[I 0])."""
    lagged = np.nonzero(p.tau > 0.0)[0]
    free = np.nonzero(p.tau <= 0.0)[0]
    n = 12 + len(lagged)
    A = np.zeros((n, n))
    B = np.zeros((n, 4))
    A[:12, :12] = p.A
    B[:12, free] = p.B[:, free] * p.act[free]
    for j, c in enumerate(lagged):
        A[:12, 12 + j] = p.B[:, c]
        A[12 + j, 12 + j] = -1.0 / p.tau[c]
        B[12 + j, c] = p.act[c] / p.tau[c]
    return A, B


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(Φ, Γ) of ẋ = A·x + B·u with u held over h: exp([[A, B], [0, 0]]·h) = [[Φ, Γ], [0, I]]."""
    from scipy.linalg import expm

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * h)
    return E[:n, :n], E[:n, n:]


def sampled_closed_loop(p: _Pair, K: np.ndarray, ctx: _Ctx) -> dict:
    """The closed loop as the kernel flies it, sampled: its monodromy over one period and its poles.

    The continuous plant (`_plant_ss`: the hover linearisation with drag, actuator gains and motor
    lags) is discretised exactly (zero-order hold) over the base step h = dt·g, g the greatest
    common divisor of the physics steps per inner update and of the two latencies in physics steps
    (h = the inner period when the latencies are whole inner periods, as at the defaults). The
    latencies are chains of unit delays of h on the measured attitude and rates (IMU: 6 states per
    step of delay) and on the measured position and velocity (the position source). At every inner
    update u = v_o − K_att·(φ, θ, ψ, p, q, r)_meas, where v_o = −K_pos·(r, ṙ)_held is refreshed at
    every outer update (PD: every inner_per_outer inner updates; single-loop laws: every inner
    update) from the position source's measurement, itself refreshed every pos_every inner updates
    (its hold). The model is periodic; it is lifted exactly over its period P = n_in·lcm(
    inner_per_outer, pos_every) steps of h (n_in = steps of h per inner update; P = n_in at the
    default rates): the monodromy Φ_P maps the extended state at the start of one period to the
    next, and the closed loop is stable iff its spectral radius ρ_P < 1.

    Returns {"stable", "max_abs_pole_z" (ρ per inner period: ρ_P^(n_in/P)), "re_per_s"
    (ln ρ_P/(P·h): the equivalent continuous real part), "sample_s" (the inner period),
    "step_s" (h), "period_s" (P·h), "states" (of the extended state), "latency_steps",
    "latency_pos_steps" (in steps of h), "lifted" (P > n_in), "poles_z" (the monodromy's
    eigenvalues per inner period, the nonzero ones, |z| descending)}.
    """
    Ap, Bp = _plant_ss(p)
    n = Ap.shape[0]
    g = math.gcd(math.gcd(ctx.steps_per_inner, ctx.latency_steps), ctx.latency_pos_steps)
    h = ctx.dt_s * g
    n_in, da, dp = ctx.steps_per_inner // g, ctx.latency_steps // g, ctx.latency_pos_steps // g
    n_out, pos_every = max(1, ctx.inner_per_outer), max(1, ctx.pos_every)
    inner_per_period = math.lcm(n_out, pos_every)
    P = n_in * inner_per_period
    Phi, Gam = zoh(Ap, Bp, h)
    Kp, Ka = K[:, :6], K[:, 6:]
    N = n + 6 * da + 6 * dp + 14
    eye = np.eye(N)
    o = n  # the rows of the extended state at the start of the period, as row blocks of X
    X = eye[:n].copy()
    ha = collections.deque(eye[o + 6 * j:o + 6 * j + 6] for j in range(da))  # attitude at k−1 … k−da
    o += 6 * da
    hp = collections.deque(eye[o + 6 * j:o + 6 * j + 6] for j in range(dp))  # position at k−1 … k−dp
    o += 6 * dp
    U, PS, VO = eye[o:o + 4], eye[o + 4:o + 10], eye[o + 10:o + 14]
    for j in range(P):
        if j % n_in == 0:
            i = j // n_in
            if i % pos_every == 0:
                PS = (X[0:6] if dp == 0 else hp[dp - 1]).copy()
            if i % n_out == 0:
                VO = -Kp @ PS
            U = VO - Ka @ (X[6:12] if da == 0 else ha[da - 1])
        if da:
            ha.appendleft(X[6:12].copy())
            ha.pop()
        if dp:
            hp.appendleft(X[0:6].copy())
            hp.pop()
        X = Phi @ X + Gam @ U
    M = np.vstack([X, *ha, *hp, U, PS, VO])
    ev = np.linalg.eigvals(M)
    rho = float(np.max(np.abs(ev))) if ev.size else 0.0
    per_inner = 1.0 / inner_per_period
    z = ev[np.abs(ev) > 1e-12]
    z = z[np.argsort(-np.abs(z))]
    with np.errstate(divide="ignore"):
        zi = np.abs(z) ** per_inner * np.exp(1j * np.angle(z) * per_inner)
        re = math.log(rho) / (P * h) if rho > 0.0 else -math.inf
    return {"stable": bool(rho < 1.0), "max_abs_pole_z": rho ** per_inner, "re_per_s": re,
            "sample_s": n_in * h, "step_s": h, "period_s": P * h, "states": int(N),
            "latency_steps": int(da), "latency_pos_steps": int(dp), "lifted": bool(P > n_in), "poles_z": zi}


def mimo_loop_at_input(p: _Pair, K: np.ndarray, ctx: _Ctx, w: np.ndarray, delay: bool = True) -> np.ndarray:
    """L(jω) (N, 4, 4) of the loop broken at the plant input (the commanded wrench u, all four
    channels at once): L = K·D(s)·(sI − A)⁻¹·B·E(s), E the channels' actuator gain and motor lag,
    D the delays on the measured states (position and velocity: `outer_delay_s`, the outer hold
    and the position source's latency and hold; attitude and rates: `inner_delay_s`), exact; by the
    hover model's closed form (`_hover_terms`), else by a batched solve."""
    s = 1j * np.asarray(w, dtype=float)
    E = p.act / (p.tau * s[:, None] + 1.0)  # (N, 4)
    terms = _hover_terms(p.A, p.B, K)
    if terms is not None:  # the closed form: the delays scale the position and the attitude terms
        coefficients, S, _ = terms
        c = coefficients(s)  # (14, N)
        if delay:
            c[:12] *= _delay(s, ctx.outer_delay_s, True)
            c[12:] *= _delay(s, ctx.inner_delay_s, True)
        G = (c.T @ S).reshape(-1, 4, 4)
        G *= E[:, None, :]
        return G
    G = np.linalg.solve(s[:, None, None] * np.eye(12) - p.A, np.broadcast_to(p.B, (len(s), 12, 4)))
    Kd = np.broadcast_to(K, (len(s), 4, 12)).astype(complex)
    if delay:
        Kd = Kd.copy()
        Kd[:, :, :6] *= np.asarray(_delay(s, ctx.outer_delay_s, True)).reshape(-1, 1, 1)
        Kd[:, :, 6:] *= np.asarray(_delay(s, ctx.inner_delay_s, True)).reshape(-1, 1, 1)
    return (Kd @ G) * E[:, None, :]


def _mu_upper(M: np.ndarray) -> np.ndarray:
    """An upper bound of the structured singular value μ(M) for diagonal complex scalar
    uncertainty, per frequency (M (N, n, n)): min over positive diagonal D of σ̄(D·M·D⁻¹), D from
    the Perron vector of |M| (Safonov's scaling), then refined by Nelder–Mead at the worst few
    frequencies; every value is a valid bound (μ ≤ σ̄(D·M·D⁻¹) for any D). Where M is diagonal the
    bound is μ itself, max |M_ii|, with no scaling to search.

    The Perron vectors are those of 30 power iterations from ones, x ∝ A³⁰·1 and
    y ∝ (Aᵀ)³⁰·1 = (A³⁰)ᵀ·1 for A = |M| + ε, the power formed by four squarings and three
    products of A scaled by its largest entry (so no power overflows): 7 batched products
    instead of 60 matrix-vector ones, in nonnegative arithmetic (no cancellation), so the same D
    to a few ulps (D is free of a scalar per frequency). σ̄ is √λ_max(Mₛᴴ·Mₛ) (`_lambda_max`:
    the batched SVD's value to a few ulps, 4-8× faster than np.linalg.eigvalsh on the nearly
    diagonal S of the hover loops)."""
    N, n = M.shape[0], M.shape[-1]
    ub = np.empty(N)
    diagonal = _diagonal(M)  # there (the PD's and SE(3)'s decoupled channels) μ = σ̄ = max |M_ii| for every D
    ub[diagonal] = np.abs(np.diagonal(M[diagonal], axis1=1, axis2=2)).max(axis=1, initial=0.0)
    rest = np.nonzero(~diagonal)[0]
    Mr = M if len(rest) == N else M[rest]
    # (few large temporaries, reused: a fresh page costs more than the arithmetic on it)
    A1 = np.abs(Mr)
    A1 += 1e-12
    A1 /= _max_entry(A1)[:, None, None]  # entries in (0, 1]: A³⁰ ≤ n²⁹
    A2 = A1 @ A1
    A4 = A2 @ A2
    A8 = A4 @ A4
    A6 = np.matmul(A4, A2, out=A1)
    A14 = np.matmul(A8, A6, out=A2)
    A16 = np.matmul(A8, A8, out=A4)
    P = np.matmul(A16, A14, out=A8)  # A³⁰ = A¹⁶·(A⁸·(A⁴·A²))
    x, y = P[:, :, 0], P[:, 0, :]  # its row and column sums (explicit: a reduction over a short axis is slow)
    for j in range(1, n):
        x, y = x + P[:, :, j], y + P[:, j, :]
    d = np.sqrt((y + 1e-300) / (x + 1e-300))
    del A2, A4, A8, A6, A14, A16, P, x, y  # their memory for what follows
    Ms = Mr * np.divide(d[:, :, None], d[:, None, :], out=A1)
    del A1
    ub[rest] = np.sqrt(np.maximum(_lambda_max(np.matmul(np.swapaxes(np.conj(Ms), 1, 2), Ms)), 0.0))
    del Ms
    for k in np.argsort(-ub)[:2]:
        if diagonal[k]:  # no scaling lowers it
            continue
        dk = d[np.searchsorted(rest, k)]

        def f(ld, k=k):  # σ̄: the largest singular value, as np.linalg.norm(·, 2) gives it, without its wrapper
            dd = np.exp(np.concatenate(([0.0], ld)))
            return float(np.linalg.svd(dd[:, None] * M[k] / dd[None, :], compute_uv=False)[0])
        ub[k] = min(ub[k], _nelder_mead(f, np.log(dk[1:] / dk[0]), xatol=1e-4, fatol=1e-8, maxiter=60 * n))
    return ub


def _nelder_mead(f: Callable[[np.ndarray], float], x0: np.ndarray, *, xatol: float, fatol: float,
                 maxiter: int) -> float:
    """min f of `scipy.optimize.minimize(f, x0, method="Nelder-Mead", options={"xatol": xatol,
    "fatol": fatol, "maxiter": maxiter}).fun`, step for step (scipy's `_minimize_neldermead`
    without bounds, adaptive steps or a callback: the same simplex, the same comparisons, the same
    value), without its per-call validation and wrappers (most of its time on a 3-dimensional f)."""
    x0 = np.asarray(x0, dtype=float).ravel()
    N = len(x0)
    rho, chi, psi, sigma = 1, 2, 0.5, 0.5
    sim = np.empty((N + 1, N))
    sim[0] = x0
    for k in range(N):
        y = np.array(x0, copy=True)
        y[k] = (1 + 0.05) * y[k] if y[k] != 0 else 0.00025
        sim[k + 1] = y
    fsim = np.full((N + 1,), np.inf)
    for k in range(N + 1):
        fsim[k] = f(sim[k].copy())
    for _ in range(2):  # scipy sorts twice
        ind = np.argsort(fsim)
        sim, fsim = np.take(sim, ind, 0), np.take(fsim, ind, 0)
    iterations = 1
    while iterations < maxiter:
        if np.max(np.abs(sim[1:] - sim[0])) <= xatol and np.max(np.abs(fsim[0] - fsim[1:])) <= fatol:
            break
        xbar = np.add.reduce(sim[:-1], 0) / N
        xr = (1 + rho) * xbar - rho * sim[-1]
        fxr = f(xr)
        if fxr < fsim[0]:
            xe = (1 + rho * chi) * xbar - rho * chi * sim[-1]
            fxe = f(xe)
            sim[-1], fsim[-1] = (xe, fxe) if fxe < fxr else (xr, fxr)
        elif fxr < fsim[-2]:
            sim[-1], fsim[-1] = xr, fxr
        else:
            shrink = False
            if fxr < fsim[-1]:  # outside contraction
                xc = (1 + psi * rho) * xbar - psi * rho * sim[-1]
                fxc = f(xc)
                if fxc <= fxr:
                    sim[-1], fsim[-1] = xc, fxc
                else:
                    shrink = True
            else:  # inside contraction
                xcc = (1 - psi) * xbar + psi * sim[-1]
                fxcc = f(xcc)
                if fxcc < fsim[-1]:
                    sim[-1], fsim[-1] = xcc, fxcc
                else:
                    shrink = True
            if shrink:
                for j in range(1, N + 1):
                    sim[j] = sim[0] + sigma * (sim[j] - sim[0])
                    fsim[j] = f(sim[j].copy())
        iterations += 1
        ind = np.argsort(fsim)
        sim, fsim = np.take(sim, ind, 0), np.take(fsim, ind, 0)
    return float(np.min(fsim))


_JACOBI_TOL = 2.0 ** -54  # off-diagonal Frobenius norm / largest diagonal entry below which λ_max is that entry


def _lambda_max(G: np.ndarray, max_sweeps: int = 10) -> np.ndarray:
    """The largest eigenvalue of each Hermitian matrix of G (N, n, n), by cyclic Jacobi rotations
    (complex: a phase, then a real rotation), vectorised over the matrices, the entries held as
    separate vectors (the diagonal and the upper triangle). A matrix is done when the Frobenius
    norm of its off-diagonal part is at most 2⁻⁵⁴ of its largest diagonal entry: λ_max is then that
    entry to within half an ulp (Weyl's inequality), and the rotations, each orthogonal, keep the
    eigenvalues to a few ulps: np.linalg.eigvalsh's λ_max to a few ulps. A (nearly) diagonal
    matrix, as the hover loops' sensitivity is (decoupled channels; the LQR's cross terms at
    round-off), takes no or one sweep; any matrix not done after max_sweeps goes to
    np.linalg.eigvalsh."""
    N, n = G.shape[0], G.shape[-1]
    pairs = [(p, q) for p in range(n - 1) for q in range(p + 1, n)]
    dg = [G[:, i, i].real.copy() for i in range(n)]
    off = {pq: G[:, pq[0], pq[1]].copy() for pq in pairs}
    out = np.empty(N)
    idx = np.arange(N)
    for sweep in range(max_sweeps + 1):
        dmax = dg[0]
        for v in dg[1:]:
            dmax = np.maximum(dmax, v)
        e2 = np.zeros(len(idx))
        for v in off.values():
            e2 = e2 + (v.real * v.real + v.imag * v.imag)
        done = 2.0 * e2 <= (_JACOBI_TOL * dmax) ** 2
        out[idx[done]] = dmax[done]
        if done.all():
            return out
        keep = ~done
        if sweep == max_sweeps:
            out[idx[keep]] = np.linalg.eigvalsh(G[idx[keep]])[:, -1]
            return out
        idx = idx[keep]
        dg = [v[keep] for v in dg]
        off = {k: v[keep] for k, v in off.items()}
        for p, q in pairs:  # zero G_pq: G ← Jᴴ·G·J, J = diag(1, e^{−iφ})·[[c, s], [−s, c]] on (p, q)
            g = off[(p, q)]
            r = np.abs(g)
            nz = r > 0.0
            rs = np.where(nz, r, 1.0)
            e = g / rs  # e^{iφ}
            a, b = dg[p], dg[q]
            zeta = (b - a) / (2.0 * rs)
            t = np.where(nz, np.copysign(1.0, zeta) / (np.abs(zeta) + np.sqrt(1.0 + zeta * zeta)), 0.0)
            c = 1.0 / np.sqrt(1.0 + t * t)
            s = t * c
            dg[p], dg[q] = a - t * r, b + t * r
            off[(p, q)] = np.zeros_like(g)
            se, ce = s * e, c * e
            for k in range(n):  # rows p and q: G_pk ← c·G_pk − s·e^{iφ}·G_qk, G_qk ← s·G_pk + c·e^{iφ}·G_qk
                if k in (p, q):
                    continue
                x = off[(p, k)] if p < k else np.conj(off[(k, p)])
                y = off[(q, k)] if q < k else np.conj(off[(k, q)])
                xn, yn = c * x - se * y, s * x + ce * y
                if p < k:
                    off[(p, k)] = xn
                else:
                    off[(k, p)] = np.conj(xn)
                if q < k:
                    off[(q, k)] = yn
                else:
                    off[(k, q)] = np.conj(yn)
    return out


def _diagonal(M: np.ndarray) -> np.ndarray:
    """(N,) bool: which matrices of M (N, n, n) are diagonal (every off-diagonal entry zero)."""
    n = M.shape[-1]
    out = np.ones(M.shape[0], dtype=bool)
    for i in range(n):
        for j in range(n):
            if i != j:
                out &= M[:, i, j] == 0.0
    return out


def _max_entry(X: np.ndarray) -> np.ndarray:
    """The largest entry of each matrix of X (N, n, n) (explicit maxima: faster than a reduction
    over the two short axes)."""
    rows = X[:, 0, :]
    for i in range(1, X.shape[1]):
        rows = np.maximum(rows, X[:, i, :])
    m = rows[:, 0]
    for j in range(1, X.shape[2]):
        m = np.maximum(m, rows[:, j])
    return m


def simultaneous_disk_margin(Lw: np.ndarray, w: np.ndarray) -> dict:
    """Balanced (σ = 0) disk margins of a MIMO loop L(jω) (N, n, n) broken at n inputs.

    Loop at a time (the others closed): α_i = min over ω of 1/|S_ii − 1/2|, S = (I + L)⁻¹
    ([S]_ii = 1/(1 + L_i), L_i the channel's loop with the others closed). Simultaneous (an
    independent disk-shaped gain and phase change in every channel at once): α = 1/max over ω of
    μ_Δ(S − I/2), Δ diagonal complex; μ is bounded above by `_mu_upper` (python-control's
    `disk_margins` computes the same α by SLICOT's ab13md, which needs slycot), so α here is a
    guaranteed (lower) bound. The margin presumes a stable closed loop.

    Returns {"disk_margin", "disk_gm_db", "disk_pm_deg", "disk_w_rps", "per_input": [α_i...]}."""
    n = Lw.shape[-1]
    diagonal = _diagonal(Lw)  # decoupled channels: S = diag(1/(1 + L_ii))
    T = np.zeros_like(Lw, dtype=complex)
    if not diagonal.all():
        rest = ~diagonal
        T[rest] = np.linalg.inv(np.eye(n) + Lw[rest])  # S
    for i in range(n):
        T[diagonal, i, i] = 1.0 / (1.0 + Lw[diagonal, i, i])
        T[:, i, i] -= 0.5  # S − I/2, in place
    diag = np.abs(np.diagonal(T, axis1=1, axis2=2))  # (N, n)
    with np.errstate(divide="ignore"):
        per = [float(np.min(1.0 / diag[:, i])) for i in range(n)]
    mu = _mu_upper(T)
    k = int(np.argmax(mu))
    alpha = float(1.0 / mu[k]) if mu[k] > 0 else math.inf
    return {**_disk_numbers(alpha), "disk_w_rps": float(w[k]), "per_input": per}


def _delay(s, tau_s: float, on: bool):
    return np.exp(-s * tau_s) if on and tau_s > 0.0 else 1.0


@dataclass(frozen=True)
class _Ctx:
    """Rates and options of one analysis."""

    inner_delay_s: float  # T_inner/2 + the IMU's latency
    outer_delay_s: float  # T_outer/2 + the position source's latency and half its period
    yaw_rad: float
    drag: bool
    latency_s: float = 0.0
    position_extra_s: float = 0.0  # the position source's latency and half its period [s]
    # the kernel's timing (the sampled closed loop): physics step [s], physics steps per inner
    # update, inner updates per outer update, the two latencies [physics steps], inner updates
    # per update of the position source
    dt_s: float = 1e-3
    steps_per_inner: int = 1
    inner_per_outer: int = 1
    latency_steps: int = 0
    latency_pos_steps: int = 0
    pos_every: int = 1


@dataclass(frozen=True)
class _Parts:
    """What a controller's analysis provides: loop functions L(s, delay) by name, the
    linear gain K (4, 12) (u = K·(q_des − q)), the closed loop, and LQR's K (None for PD)."""

    loops: dict
    descriptions: dict
    K_law: np.ndarray
    A_cl: np.ndarray
    B_ref: np.ndarray
    K: np.ndarray | None
    delays: dict  # name -> the hold and latency delay on the loop's path [s]
    grid_values: Callable | None = None  # (w, delay) -> {name: L(jw)} (shared work), or None
    own_grids: bool = False  # each loop's margins on its own grid (else all on the longest)
    scalars: dict | None = None  # name -> f(ω [rad/s], delay) = L(jω), fast, for the root finder
    pair: _Pair | None = None  # the plant's small-signal numbers (the sampled closed loop, the MIMO loop)
    ctx: _Ctx | None = None  # the rates, delays and timing (with the law's outer rate)


# ---------------------------------------------------------------------------------------------
# PD cascade
# ---------------------------------------------------------------------------------------------

def pd_gain_matrix(gains, model: Vehicle) -> np.ndarray:
    """K (4, 12) of the PD cascade linearised at hover (ψ = 0), u = K·(q_des − q), u = (F − m·g,
    M1, M2, M3), q = (r, ṙ, (φ, θ, ψ), (p, q, r)): F = m(kp_z·e_z + kd_z·e_ż),
    M1 = Ixx(kp_φ(−(kp_y·e_y + kd_y·e_ẏ)/g + e_φ) + kd_φ·e_p), M2 = Iyy(kp_θ((kp_x·e_x + kd_x·e_ẋ)/g + e_θ)
    + kd_θ·e_q), M3 = Izz(kp_ψ·e_ψ + kd_ψ·e_r) (the model's m, I, g)."""
    kp, kd = np.asarray(gains.kp_pos, float), np.asarray(gains.kd_pos, float)
    ka, kr = np.asarray(gains.kp_att, float), np.asarray(gains.kd_att, float)
    m, g = model.mass_kg, model.gravity_mps2
    Ixx, Iyy, Izz = model.inertia_kgm2
    K = np.zeros((4, 12))
    K[0, 2], K[0, 5] = m * kp[2], m * kd[2]
    K[1, 1], K[1, 4] = -Ixx * ka[0] * kp[1] / g, -Ixx * ka[0] * kd[1] / g
    K[1, 6], K[1, 9] = Ixx * ka[0], Ixx * kr[0]
    K[2, 0], K[2, 3] = Iyy * ka[1] * kp[0] / g, Iyy * ka[1] * kd[0] / g
    K[2, 7], K[2, 10] = Iyy * ka[1], Iyy * kr[1]
    K[3, 8], K[3, 11] = Izz * ka[2], Izz * kr[2]
    return K


def _pd_parts(gains, model: Vehicle, plant: Vehicle, ctx: _Ctx) -> _Parts:
    p = _pair(model, plant, 0.0, ctx.drag)
    kp, kd = np.asarray(gains.kp_pos, float), np.asarray(gains.kd_pos, float)
    ka, kr = np.asarray(gains.kp_att, float), np.asarray(gains.kd_att, float)
    di, do = ctx.inner_delay_s, ctx.outer_delay_s

    def act(c, s):
        return p.act[c] / (p.tau[c] * s + 1.0)

    def attitude(axis, s, delay):  # the attitude loop's L: a·E·(kd s + kp)·D_in / s²
        return p.i_ratio[axis] * act(axis + 1, s) * (kr[axis] * s + ka[axis]) * _delay(s, di, delay) / s**2

    def position(axis, att, s, delay):  # (kd s + kp)·T_att·g_p/g_m / (s (s + d)), T_att held at the outer rate
        a = p.i_ratio[att] * act(att + 1, s)
        t_att = a * ka[att] * _delay(s, do, delay) / (s**2 + a * _delay(s, di, delay) * (kr[att] * s + ka[att]))
        return p.g_ratio * (kd[axis] * s + kp[axis]) * t_att / (s * (s + p.drag[axis]))

    loops = {
        "x": lambda s, delay=True: position(0, 1, s, delay),
        "y": lambda s, delay=True: position(1, 0, s, delay),
        "z": lambda s, delay=True: (p.m_ratio * act(0, s) * (kd[2] * s + kp[2]) * _delay(s, do, delay)
                                    / (s * (s + p.drag[2]))),
        "roll": lambda s, delay=True: attitude(0, s, delay),
        "pitch": lambda s, delay=True: attitude(1, s, delay),
        "yaw": lambda s, delay=True: attitude(2, s, delay),
    }
    def grid_values(w, delay=True):  # the loops above on one grid, their common factors formed once
        s = 1j * np.asarray(w, dtype=float)
        d_in, d_out = _delay(s, di, delay), _delay(s, do, delay)
        e = [act(c, s) for c in range(4)]
        ia = [p.i_ratio[ax] * e[ax + 1] for ax in range(3)]  # a·E of each attitude axis
        pd_ = [kr[ax] * s + ka[ax] for ax in range(3)]
        s2 = s**2
        att = {name: ia[ax] * pd_[ax] * d_in / s2 for ax, name in enumerate(("roll", "pitch", "yaw"))}

        def pos(axis, a_):
            t_att = ia[a_] * ka[a_] * d_out / (s2 + ia[a_] * d_in * pd_[a_])
            return p.g_ratio * (kd[axis] * s + kp[axis]) * t_att / (s * (s + p.drag[axis]))

        z = p.m_ratio * e[0] * (kd[2] * s + kp[2]) * d_out / (s * (s + p.drag[2]))
        return {"x": pos(0, 1), "y": pos(1, 0), "z": z, **att}

    # the same loops at one frequency ω, in Python complex arithmetic (the root finder's: ~10×
    # faster than a one-element array)
    f_act, f_tau, f_ir, f_drag = ([float(v) for v in a] for a in (p.act, p.tau, p.i_ratio, p.drag))
    f_kp, f_kd, f_ka, f_kr = ([float(v) for v in a] for a in (kp, kd, ka, kr))
    f_m, f_g = float(p.m_ratio), float(p.g_ratio)

    def dl(x: complex, tau: float, on: bool) -> complex:
        return cmath.exp(-x * tau) if on and tau > 0.0 else 1.0

    def attitude_at(axis: int, w: float, delay: bool) -> complex:
        x = 1j * w
        return (f_ir[axis] * (f_act[axis + 1] / (f_tau[axis + 1] * x + 1.0)) * (f_kr[axis] * x + f_ka[axis])
                * dl(x, di, delay) / x**2)

    def position_at(axis: int, att: int, w: float, delay: bool) -> complex:
        x = 1j * w
        a = f_ir[att] * (f_act[att + 1] / (f_tau[att + 1] * x + 1.0))
        t_att = a * f_ka[att] * dl(x, do, delay) / (x**2 + a * dl(x, di, delay) * (f_kr[att] * x + f_ka[att]))
        return f_g * (f_kd[axis] * x + f_kp[axis]) * t_att / (x * (x + f_drag[axis]))

    def z_at(w: float, delay: bool = True) -> complex:
        x = 1j * w
        return (f_m * (f_act[0] / (f_tau[0] * x + 1.0)) * (f_kd[2] * x + f_kp[2]) * dl(x, do, delay)
                / (x * (x + f_drag[2])))

    scalars = {
        "x": lambda w, delay=True: position_at(0, 1, w, delay),
        "y": lambda w, delay=True: position_at(1, 0, w, delay),
        "z": z_at,
        "roll": lambda w, delay=True: attitude_at(0, w, delay),
        "pitch": lambda w, delay=True: attitude_at(1, w, delay),
        "yaw": lambda w, delay=True: attitude_at(2, w, delay),
    }
    desc = {
        "x": "x position through pitch, broken at θ_des (attitude loop closed)",
        "y": "y position through roll, broken at φ_des (attitude loop closed)",
        "z": "altitude, broken at the thrust input",
        "roll": "roll attitude, broken at the M1 input (position loop open)",
        "pitch": "pitch attitude, broken at the M2 input (position loop open)",
        "yaw": "yaw, broken at the M3 input",
    }
    K = pd_gain_matrix(gains, model)
    A_cl, B_ref = _closed_loop(p, K)
    delays = {k: do if k in ("x", "y", "z") else di for k in loops}
    return _Parts(loops=loops, descriptions=desc, K_law=K, A_cl=A_cl, B_ref=B_ref, K=None, delays=delays,
                  scalars=scalars, grid_values=grid_values, own_grids=True, pair=p, ctx=ctx)


# ---------------------------------------------------------------------------------------------
# LQR
# ---------------------------------------------------------------------------------------------

def _hover_terms(A: np.ndarray, B: np.ndarray, K: np.ndarray) -> tuple[Callable[[np.ndarray], np.ndarray],
                                                                         np.ndarray, np.ndarray] | None:
    """K·(sI − A)⁻¹·B of the hover model in closed form (`_loop_gain_fn`), as (coefficients, S, λ):
    s (N,) -> coefficients(s) (14, N) and S (14, 16), K·(sI − A)⁻¹·B = (coefficients(s).T @ S)
    reshaped (N, 4, 4), λ (3,) the eigenvalues of A_vv (the drag's poles); None when A, B are not
    of the hover model's form. The first 12 terms are the position and velocity feedback's (K_p,
    K_v), the last 2 the attitude and rate feedback's (K_a, K_ω): a delay on either group of
    measured states scales its coefficients."""
    Z = np.zeros((12, 12), dtype=bool)
    Z[0:3, 3:6] = Z[3:6, 3:9] = Z[6:9, 9:12] = True
    Avv = A[3:6, 3:6]
    hover = (not np.any(A[~Z]) and np.array_equal(A[0:3, 3:6], np.eye(3)) and np.array_equal(A[6:9, 9:12], np.eye(3))
             and np.allclose(Avv, Avv.T, rtol=0.0, atol=1e-12 * (1.0 + np.abs(Avv).max()))
             and not np.any(B[0:3]) and not np.any(B[6:9]))
    if not hover:
        return None
    lam, U = np.linalg.eigh(0.5 * (Avv + Avv.T))
    Bw = B[9:12]
    P1, P2 = K[:, 0:3] @ U, K[:, 3:6] @ U
    Q1, Q2 = U.T @ A[3:6, 6:9] @ Bw, U.T @ B[3:6]
    # G0(s) = Σ_k [P1_k Q1_k/s³ + P2_k Q1_k/s² + P1_k Q2_k/s + P2_k Q2_k]/(s − λ_k) + R1/s² + R2/s
    terms = [np.outer(P[:, k], Q[k]) for k in range(3) for P, Q in ((P1, Q1), (P2, Q1), (P1, Q2), (P2, Q2))]
    S = np.array([*terms, K[:, 6:9] @ Bw, K[:, 9:12] @ Bw]).reshape(14, 16)

    def coefficients(s: np.ndarray) -> np.ndarray:  # (14, N): each term's weights contiguous
        pw = (s**-3, s**-2, s**-1)
        out = np.empty((14, len(s)), dtype=complex)
        for k in range(3):  # [s⁻³, s⁻², s⁻¹, 1]·d_k, d_k = 1/(s − λ_k)
            dk = 1.0 / (s - lam[k])
            for j in range(3):
                np.multiply(pw[j], dk, out=out[4 * k + j])
            out[4 * k + 3] = dk
        out[12], out[13] = pw[1], pw[2]
        return out

    return coefficients, S, lam


def _loop_gain_fn(A: np.ndarray, B: np.ndarray, K: np.ndarray):
    """(s (N,) -> K·(sI − A)⁻¹·B (N, 4, 4) (with out: written into out (16, N), its entries row by
    row), the same for one complex s -> its 16 entries, row by row (a list of complex)). For the hover
    model's chains of integrators (ṗ = v, v̇ = A_vv·v + A_va·(φ, θ, ψ) + B_v·u, (φ̇, θ̇, ψ̇) = ω,
    ω̇ = B_ω·u; A_vv symmetric: the drag) in closed form, with A_vv = U·diag(λ)·Uᵀ:
    (K_p/s + K_v)·U·diag(1/(s − λ))·Uᵀ·(A_va·B_ω/s² + B_v) + K_a·B_ω/s² + K_ω·B_ω/s, i.e. a weighted
    sum of 14 fixed 4×4 matrices (~20× a batched solve; `_hover_terms`); any other A by a batched
    solve."""
    terms = _hover_terms(A, B, K)
    if terms is None:
        eye = np.eye(12)

        def solve(s, out=None):
            G = K @ np.linalg.solve(s[:, None, None] * eye - A, np.broadcast_to(B, (len(s), 12, 4)))
            if out is None:
                return G
            out[...] = G.reshape(-1, 16).T
            return out

        return solve, lambda x: solve(np.array([complex(x)]))[0].reshape(16).tolist()
    coefficients, S, lam = terms
    lam_l = [float(v) for v in lam]
    Sc = S.astype(complex)  # what a complex product would convert S to at every call

    def G0(s, out=None):  # out: a (16, N) array to hold the entries, row-major, each contiguous
        if out is None:
            return (coefficients(s).T @ S).reshape(-1, 4, 4)
        np.matmul(coefficients(s).T, S, out=out.T)
        return out

    def G0_scalar(x):
        i1 = 1.0 / x
        i2 = i1 * i1
        pw = (i2 * i1, i2, i1, 1.0)
        c = [pw[j] / (x - lk) for lk in lam_l for j in range(4)]
        return (np.array([*c, i2, i1]) @ Sc).tolist()

    return G0, G0_scalar


def _schur_at(i: int) -> Callable[[list, list], complex]:
    """`_schur(G, i)` for one frequency, G_rc = g[4r + c]·e[c] (g: 16 complex numbers row by row, e:
    the 4 channels' factors): the same operations in the same order, without the nested lists (the
    root finder's)."""
    o0, o1, o2 = (j for j in range(4) if j != i)

    def schur(g: list, e: list) -> complex:
        ei, e0, e1, e2 = e[i], e[o0], e[o1], e[o2]
        r0, r1, r2, ri = 4 * o0, 4 * o1, 4 * o2, 4 * i
        a, b, c = g[r0 + o0] * e0 + 1.0, g[r0 + o1] * e1, g[r0 + o2] * e2
        d, e_, f = g[r1 + o0] * e0, g[r1 + o1] * e1 + 1.0, g[r1 + o2] * e2
        g_, h, k = g[r2 + o0] * e0, g[r2 + o1] * e1, g[r2 + o2] * e2 + 1.0
        y0, y1, y2 = g[r0 + i] * ei, g[r1 + i] * ei, g[r2 + i] * ei
        c0, c1, c2 = e_ * k - f * h, f * g_ - d * k, d * h - e_ * g_
        det = a * c0 + b * c1 + c * c2
        u, v, t = f * y2 - y1 * k, y1 * h - e_ * y2, d * y2 - y1 * g_
        x0 = (y0 * c0 + b * u + c * v) / det
        x1 = (y0 * c1 - a * u + c * t) / det
        x2 = (y0 * c2 - (a * v + b * t)) / det
        return g[ri + i] * ei - (g[ri + o0] * e0 * x0 + g[ri + o1] * e1 * x1 + g[ri + o2] * e2 * x2)

    return schur


def _schur(G, i: int):
    """G_ii − G_io·(I + G_oo)⁻¹·G_oi of a 4×4 nested list G[r][c] of complex numbers or of equal
    arrays (elementwise; Cramer's rule on the 3×3 block, each cofactor difference formed once: the
    written-out rule's values, as a − b = −(b − a) and a·(−b) = −(a·b) exactly)."""
    o = [j for j in range(4) if j != i]
    (a, b, c), (d, e, f), (g, h, k) = ([G[r][q] + 1.0 if r == q else G[r][q] for q in o] for r in o)
    y0, y1, y2 = (G[r][i] for r in o)
    c0, c1, c2 = e * k - f * h, f * g - d * k, d * h - e * g
    det = a * c0 + b * c1 + c * c2
    u, v, t = f * y2 - y1 * k, y1 * h - e * y2, d * y2 - y1 * g  # each cofactor difference once (±)
    x0 = (y0 * c0 + b * u + c * v) / det
    x1 = (y0 * c1 - a * u + c * t) / det
    x2 = (y0 * c2 - (a * v + b * t)) / det
    return G[i][i] - (G[i][o[0]] * x0 + G[i][o[1]] * x1 + G[i][o[2]] * x2)


def _state_feedback_parts(law: StateFeedback, model: Vehicle, plant: Vehicle, ctx: _Ctx) -> _Parts:
    K = law.gain_matrix(model, ctx.yaw_rad)
    p = _pair(model, plant, ctx.yaw_rad, ctx.drag)
    G0, G0_scalar = _loop_gain_fn(p.A, p.B, K)
    act, tau, td = [float(v) for v in p.act], [float(v) for v in p.tau], ctx.inner_delay_s
    last: dict[str, np.ndarray] = {}  # the grid's K(sI − A)⁻¹B, shared by the margins with and without delays

    def entries(s, delay):
        """The 16 entries G_rc(s) (N,) of G(s) = K (sI − A)⁻¹ B E(s), s (N,), as rows[r][c]
        (contiguous vectors: faster arithmetic than strided ones)."""
        s = np.asarray(s, dtype=complex).reshape(-1)
        E = p.act / (p.tau * s[:, None] + 1.0) * np.asarray(_delay(s, td, delay)).reshape(-1, 1)
        if s.size < 16:
            G = G0(s) * E[:, None, :]
            return [[G[:, r, c] for c in range(4)] for r in range(4)]
        if last.get("s") is None or last["s"].shape != s.shape or not np.array_equal(last["s"], s):
            last["s"] = s
            last["G0t"] = G0(s, np.empty((16, s.size), dtype=complex))  # (16, N)
        G0t = last["G0t"]
        Et = [np.ascontiguousarray(E[:, c]) for c in range(4)]
        return [[G0t[4 * r + c] * Et[c] for c in range(4)] for r in range(4)]

    def make(i):
        def L(s, delay=True):
            s = np.asarray(s)
            return _schur(entries(s, delay), i).reshape(s.shape)
        return L

    def make_scalar(i):
        schur = _schur_at(i)

        def f(w: float, delay: bool = True) -> complex:
            x = 1j * w
            dl = cmath.exp(-x * td) if delay and td > 0.0 else 1.0
            e = [act[c] * dl / (tau[c] * x + 1.0) for c in range(4)]
            return schur(G0_scalar(x), e)
        return f

    loops = {name: make(i) for i, name in enumerate(LQR_LOOPS)}
    scalars = {name: make_scalar(i) for i, name in enumerate(LQR_LOOPS)}
    desc = {name: f"{name} input, loop at a time (the other channels closed)" for name in LQR_LOOPS}

    def grid_values(w, delay=True):
        rows = entries(1j * np.asarray(w, dtype=float), delay)
        return {name: _schur(rows, i) for i, name in enumerate(LQR_LOOPS)}

    A_cl, B_ref = _closed_loop(p, K)
    return _Parts(loops=loops, descriptions=desc, K_law=K, A_cl=A_cl, B_ref=B_ref, K=K.copy(),
                  delays={k: ctx.inner_delay_s for k in loops}, grid_values=grid_values, scalars=scalars,
                  pair=p, ctx=dataclasses.replace(ctx, inner_per_outer=1))


def _cascade_parts(law: Cascade, model: Vehicle, plant: Vehicle, ctx: _Ctx) -> _Parts:
    if law.outer_at_inner_rate:  # a single-loop law: the position path is held by the inner period
        ctx = dataclasses.replace(ctx, outer_delay_s=ctx.inner_delay_s - ctx.latency_s + ctx.position_extra_s,
                                  inner_per_outer=1)
    return _pd_parts(law, model, plant, ctx)


# The linear analysis of each form a controller's law takes at hover (its registry entry's
# `linearised`); no controller is named here.
_FORMS: dict[type, Callable[..., _Parts]] = {Cascade: _cascade_parts, StateFeedback: _state_feedback_parts}


# ---------------------------------------------------------------------------------------------
# the analysis of a scenario
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class LoopMargins:
    """Margins of one loop (conventions: module docstring), with all delays and without the hold and
    latency delays (`*_no_delay`; the motor lag stays); delay_s: the hold and latency delay on the
    loop's path [s] (the PD's x and y loops hold their attitude loop at the inner rate)."""

    gm_db: float
    pm_deg: float
    wc_rps: float
    wpc_rps: float
    dm_s: float
    gm_low_db: float
    gm_db_no_delay: float
    pm_deg_no_delay: float
    wc_rps_no_delay: float
    dm_s_no_delay: float
    delay_s: float = 0.0
    description: str = ""
    crossovers: tuple = ()
    phase_crossovers: tuple = ()
    dm_w_rps: float = math.nan
    disk_margin: float = math.nan
    disk_gm_db: float = math.nan
    disk_pm_deg: float = math.nan
    disk_w_rps: float = math.nan

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "description"}


def _json(x):
    """Non-finite floats → None (strict JSON), arrays → lists."""
    if isinstance(x, dict):
        return {k: _json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_json(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def _warnings(loops: dict, poles: np.ndarray, disc: dict | None = None) -> list[str]:
    """The warnings, consistent with the sampled closed loop's poles (`disc`): a loop is called
    unstable only when that closed loop is; a stable closed loop whose loop has a negative phase
    margin (at one of several gain crossovers, or a loop with unstable open-loop poles) is said so,
    with its disk margin, never "unstable"."""
    out = []
    stable = True if disc is None else disc["stable"]
    for name, m in loops.items():
        if math.isnan(m.pm_deg):
            out.append(f"{name}: gain crossover above {W_TOP_LIMIT_RPS:.0e} rad/s (|L| > 1 there): not analysed")
            continue
        n_c = len(m.crossovers)
        if not stable and m.dm_s_no_delay < m.delay_s:  # says it all: the PM and GM at a crossover so high mean little
            out.append(f"{name}: unstable at this control rate: without delays it tolerates "
                       f"{1e3 * m.dm_s_no_delay:.3g} ms of delay, its hold and latency are {1e3 * m.delay_s:.3g} ms")
            continue
        if stable and m.pm_deg <= 0.0:
            times = f"the loop crosses 0 dB {n_c} times" if n_c > 1 else "the loop has unstable open-loop poles"
            out.append(f"{name}: phase margin {m.pm_deg:.1f}° at its {m.wc_rps:.3g} rad/s crossover but the closed "
                       f"loop is stable ({times}): judge it by its disk margin {m.disk_margin:.3g} "
                       f"(±{m.disk_gm_db:.2g} dB, ±{m.disk_pm_deg:.2g}°)")
            continue
        if m.pm_deg < PM_WARN_DEG:
            out.append(f"{name}: phase margin {m.pm_deg:.1f}° < {PM_WARN_DEG:g}°")
        if m.gm_db < GM_WARN_DB:
            out.append(f"{name}: gain margin {m.gm_db:.1f} dB < {GM_WARN_DB:g} dB")
    if not stable and disc is not None:
        out.append(f"closed loop unstable as sampled: largest pole |z| {disc['max_abs_pole_z']:.6g} per "
                   f"{1e3 * disc['sample_s']:.3g} ms (Re {disc['re_per_s']:.3g} 1/s)")
    if len(poles) and np.max(poles.real) > 0.0:
        p = poles[int(np.argmax(poles.real))]
        out.append(f"closed loop unstable even without delays: pole at {p.real:.3g} {'+' if p.imag >= 0 else '−'} "
                   f"{abs(p.imag):.3g}j 1/s")
    return out


def _fmt(x: float, scale: float = 1.0, digits: int = 1) -> str:
    if x is None or not math.isfinite(x):
        return "inf" if x is not None and x > 0 else ("-inf" if x is not None and x < 0 else "—")
    return f"{x * scale:.{digits}f}"


@dataclass(frozen=True, eq=False)
class Analysis:
    """The linear analysis of a scenario at hover (module docstring), as `analyze` returns it.

    Attributes
    ----------
    controller : str
        The controller's registry name ('pd', 'lqr', 'se3', 'mellinger').
    loops : dict
        Loop name → `LoopMargins` (PD, SE(3): x, y, z, roll, pitch, yaw; LQR: thrust, M1, M2, M3).
    poles : (n,) complex array
        Poles of the delay-free closed loop, sorted by real part.
    K : (4, 12) array or None
        The LQR gain matrix (None for PD).
    warnings : tuple of str
        Each naming the loop: PM < 30°, GM < 6 dB, a hold and latency delay beyond the delay-free
        loop's delay margin, a crossover above the grid; an unstable delay-free closed loop.
    K_law : (4, 12) array
        The linear law u = K_law·(q_des − q) (PD: the linearised cascade).
    A_cl, B_ref : arrays
        The delay-free closed loop q̇ = A_cl·q + B_ref·q_des (motor-lag states after the 12).
    settings : dict
        The delays, lag and options used (inner_delay_s, outer_delay_s, latency_s [s],
        motor_tau_s [s], drag, yaw_rad [rad]).
    stable : bool
        All poles of the sampled closed loop inside the unit circle (module docstring).
    max_abs_pole_z, pole_re_per_s : float
        Its largest |z| per inner period, and ln|z|/T [1/s].
    worst_loop : str
        The loop with the smallest disk margin.
    simultaneous : dict
        The MIMO disk margin at the plant input: disk_margin, disk_gm_db, disk_pm_deg, disk_w_rps,
        per_input (loop-at-a-time α of F, M1, M2, M3).
    sampled : dict
        The sampled model: sample_s, step_s, period_s, states, latency steps, lifted.
    poles_z : complex array
        The sampled closed loop's nonzero poles per inner period, |z| descending.

    Examples
    --------
    >>> from quadsim.analysis import analyze
    >>> from quadsim.simulation.simulate import Scenario
    >>> a = analyze(Scenario())
    >>> a.controller, round(a.loops["z"].pm_deg, 1), a.warnings, a.K is None
    ('pd', 87.2, (), True)
    """

    controller: str
    loops: dict
    poles: np.ndarray
    K: np.ndarray | None
    warnings: tuple
    K_law: np.ndarray
    A_cl: np.ndarray
    B_ref: np.ndarray
    settings: dict
    stable: bool = True
    max_abs_pole_z: float = math.nan
    pole_re_per_s: float = math.nan
    worst_loop: str = ""
    simultaneous: dict = field(default_factory=dict)
    sampled: dict = field(default_factory=dict)
    poles_z: np.ndarray = field(default_factory=lambda: np.zeros(0, complex), repr=False)
    _fns: dict = field(default_factory=dict, repr=False)

    def loop_fn(self, loop: str, *, delay: bool = True) -> LoopFn:
        """L(s) of a loop (complex s, vectorised), with or without the hold and latency delays."""
        if loop not in self._fns:
            raise ValueError(f"loop: unknown {loop!r}; choose from {', '.join(self._fns)}")
        fn = self._fns[loop]
        return lambda s: fn(s, delay)

    def bode(self, loop: str, w=None, *, delay: bool = True):
        """(w [rad/s], |L| [dB], phase [deg]) of a loop on w (default: the margins' grid), with or
        without the delays; the phase unwrapped and, for both, in (−360°, 0] at the loop's gain
        crossover (with delays; PM = phase + 180° there) when there is one on w."""
        fn = self.loop_fn(loop, delay=delay)
        m = self.loops[loop]
        ref = m.wc_rps if math.isfinite(m.wc_rps) else m.wc_rps_no_delay
        return bode_of(fn, w, w_ref=ref if math.isfinite(ref) else None)

    def closed_loop_ss(self):
        """python-control StateSpace of the delay-free closed loop: input q_des (12), output q (12)."""
        import control

        n = self.A_cl.shape[0]
        C = np.zeros((12, n))
        C[:, :12] = np.eye(12)
        return control.ss(self.A_cl, self.B_ref, C, np.zeros((12, 12)))

    def to_dict(self) -> dict:
        """JSON-ready (non-finite numbers as None: gm_db None = no phase crossover)."""
        return _json({
            "controller": self.controller,
            "loops": {k: m.to_dict() for k, m in self.loops.items()},
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "K": None if self.K is None else self.K.tolist(),
            "warnings": list(self.warnings),
            "settings": dict(self.settings),
            "stable": bool(self.stable),
            "max_abs_pole_z": float(self.max_abs_pole_z),
            "pole_re_per_s": float(self.pole_re_per_s),
            "worst_loop": self.worst_loop,
            "simultaneous_disk_margin": self.simultaneous.get("disk_margin", math.nan),
            "simultaneous_disk_gm_db": self.simultaneous.get("disk_gm_db", math.nan),
            "simultaneous_disk_pm_deg": self.simultaneous.get("disk_pm_deg", math.nan),
            "input_disk_margins": dict(zip(INPUTS, self.simultaneous.get("per_input", ()), strict=False)),
            "sampled": dict(self.sampled),
        })

    def format_table(self) -> str:
        """A plain-text table of the margins, the slowest and fastest poles, and the warnings."""
        head = f"{'loop':<8}{'GM [dB]':>9}{'PM [deg]':>10}{'DM [ms]':>9}{'wc [rad/s]':>12}{'w180 [rad/s]':>14}" \
               f"{'PM no delay':>13}{'disk α':>8}{'n wc':>6}"
        lines = [f"{label_of(self.controller)} loops at hover ({self._setting_text()})", head, "-" * len(head)]
        for name, m in self.loops.items():
            lines.append(f"{name:<8}{_fmt(m.gm_db):>9}{_fmt(m.pm_deg):>10}{_fmt(m.dm_s, 1e3, 2):>9}"
                         f"{_fmt(m.wc_rps, 1.0, 2):>12}{_fmt(m.wpc_rps, 1.0, 1):>14}{_fmt(m.pm_deg_no_delay):>13}"
                         f"{_fmt(m.disk_margin, 1.0, 3):>8}{len(m.crossovers):>6}")
        if self.sampled:
            d = self.sampled
            lines.append(f"{'stable' if self.stable else 'UNSTABLE'} as sampled: largest pole |z| "
                         f"{self.max_abs_pole_z:.6g} per {1e3 * d['sample_s']:.3g} ms (Re {self.pole_re_per_s:.4g} 1/s)"
                         + (f", lifted over {1e3 * d['period_s']:.3g} ms" if d.get("lifted") else ""))
        if self.simultaneous:
            sm = self.simultaneous
            worst = self.loops[self.worst_loop].disk_margin
            lines.append(f"disk margins: worst loop {self.worst_loop} (α {worst:.3g}); "
                         f"all inputs at once α {sm['disk_margin']:.3g} (±{_fmt(sm['disk_gm_db'], 1.0, 2)} dB, "
                         f"±{_fmt(sm['disk_pm_deg'], 1.0, 1)}°)")
        if len(self.poles):
            re = self.poles.real
            lines.append(f"poles without delays: {len(self.poles)}, slowest Re {re.max():.4g} 1/s, "
                         f"fastest Re {re.min():.4g} 1/s")
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def _setting_text(self) -> str:
        s = self.settings
        lag = "no motor lag" if not s["motor_tau_s"] else f"motor lag τ {1e3 * s['motor_tau_s']:.3g} ms"
        return (f"delays (hold + latency) {1e3 * s['inner_delay_s']:.3g} / {1e3 * s['outer_delay_s']:.3g} ms "
                f"inner / outer, {lag}, drag {'on' if s['drag'] else 'off'}")


def _ctx_of(scenario, drag: bool) -> _Ctx:
    cfg = scenario.config
    d = getattr(scenario, "disturbance", None)
    lat = float(getattr(d, "latency_s", 0.0) or 0.0)
    pos_lat = getattr(d, "position_latency_s", None)
    pos_lat = lat if pos_lat is None else float(pos_lat)
    rate = getattr(d, "position_rate_hz", None)
    pos_hold = 0.0 if rate is None else 0.5 / float(rate)  # the source's hold: its mean delay
    yaw = float(getattr(scenario.trajectory, "initial_yaw_rad", 0.0) or 0.0)
    dt = cfg.dt_s  # the kernel's timing, rounded as quadsim.simulation.simulate rounds it
    pos_every = 1 if rate is None else max(1, int(round(cfg.inner_rate_hz / float(rate))))
    return _Ctx(inner_delay_s=0.5 / cfg.inner_rate_hz + lat, outer_delay_s=0.5 / cfg.outer_rate_hz + pos_lat + pos_hold,
                yaw_rad=yaw, drag=bool(drag), latency_s=lat, position_extra_s=pos_lat + pos_hold, dt_s=dt,
                steps_per_inner=int(cfg.steps_per_inner),
                inner_per_outer=int(cfg.steps_per_outer // cfg.steps_per_inner),
                latency_steps=int(round(lat / dt)), latency_pos_steps=int(round(pos_lat / dt)), pos_every=pos_every)


def _parts_of(scenario, plant: Vehicle | None, drag: bool) -> tuple[_Parts, _Ctx, str]:
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
    name = getattr(scenario.gains, "name", type(scenario.gains).__name__)
    spec = REGISTRY.get(name)
    if spec is None or spec.linearised is None:
        available = ", ".join(n for n, s in REGISTRY.items() if s.linearised is not None)
        raise ValueError(f"analysis: no linear analysis for controller {name!r}; available: {available}")
    law = spec.linearised(scenario.gains)
    ctx = _ctx_of(scenario, drag)
    plant = scenario.vehicle if plant is None else plant
    return _FORMS[type(law)](law, scenario.design_vehicle, plant, ctx), ctx, name


def _loop_margins(parts: _Parts, with_delay=True, no_delay=True) -> dict:
    """{True: name -> margins with the delays, False: without}: each loop on its own grid
    (`_Parts.own_grids`) or all on the longest, a grid's values by `_Parts.grid_values` when given."""
    out = {}
    for delay, on in ((True, with_delay), (False, no_delay)):
        if not on:
            continue
        fns = {k: functools.partial(f, delay=delay) for k, f in parts.loops.items()}
        at = {k: functools.partial(g, delay=delay) for k, g in (parts.scalars or {}).items()}
        tops = {k: _grid_top(f, at.get(k)) for k, f in fns.items()}  # the loops' grids differ by their tops only
        if parts.grid_values is None:
            out[delay] = {k: margins(f, frequency_grid(top=tops[k]), at=at.get(k)) for k, f in fns.items()}
            continue
        if not parts.own_grids:  # all on the longest
            tops = dict.fromkeys(tops, max(tops.values()))
        vals: dict = {}
        for top in set(tops.values()):
            w = frequency_grid(top=top)
            got = parts.grid_values(w, delay)
            vals.update({k: (w, got[k]) for k in fns if tops[k] == top})
        out[delay] = {k: margins(f, vals[k][0], Lw=vals[k][1], at=at.get(k)) for k, f in fns.items()}
    return out


def depends_on(scenario) -> tuple:
    """What `analyze` and `margins_under_errors` read of a scenario (hashable): equal keys give
    equal analyses, so a caller may reuse one (the app does, across trajectory or world edits)."""
    return (scenario.gains, scenario.design_vehicle, scenario.vehicle, scenario.config,
            scenario.disturbance.latency_s, scenario.disturbance.position_latency_s,
            scenario.disturbance.position_rate_hz, scenario.trajectory.initial_yaw_rad)


def analyze(scenario, *, drag: bool = True) -> Analysis:
    """The linear analysis of `scenario` at hover (module docstring).

    It reads the controller's gains (`scenario.gains`, read through its registry entry's
    `linearised` form), the model the controller believes in (`scenario.design_vehicle`), the
    plant (`scenario.vehicle`), the loop rates (`scenario.config`) and the measurement latency
    (`scenario.disturbance.latency_s`).

    Parameters
    ----------
    scenario : Scenario
        The flight to analyse (its trajectory only gives the initial yaw).
    drag : bool, default True
        Include the plant's linear drag.

    Returns
    -------
    Analysis
        Margins per loop, closed-loop poles, the linear law and warnings.

    Raises
    ------
    ValueError
        For a controller without a linear analysis.

    Examples
    --------
    >>> from quadsim.analysis import analyze
    >>> from quadsim.simulation.simulate import Scenario
    >>> a = analyze(Scenario())
    >>> list(a.loops), round(a.loops["z"].pm_deg, 1)
    (['x', 'y', 'z', 'roll', 'pitch', 'yaw'], 87.2)
    """
    parts, ctx, name = _parts_of(scenario, None, drag)
    m = _loop_margins(parts)
    loops = {}
    for k in parts.loops:
        a, b = m[True][k], m[False][k]
        loops[k] = LoopMargins(**a, gm_db_no_delay=b["gm_db"], pm_deg_no_delay=b["pm_deg"],
                               wc_rps_no_delay=b["wc_rps"], dm_s_no_delay=b["dm_s"], delay_s=parts.delays[k],
                               description=parts.descriptions.get(k, ""))
    poles = np.linalg.eigvals(parts.A_cl)
    poles = poles[np.lexsort((poles.imag, poles.real))]
    plant = scenario.vehicle
    settings = {"inner_delay_s": ctx.inner_delay_s, "outer_delay_s": ctx.outer_delay_s,
                "latency_s": ctx.latency_s,
                "motor_tau_s": motor_tau_s(plant),
                "drag": ctx.drag, "yaw_rad": ctx.yaw_rad if name != "pd" else 0.0}
    assert parts.pair is not None and parts.ctx is not None  # every law's parts carry them
    disc = sampled_closed_loop(parts.pair, parts.K_law, parts.ctx)
    w = frequency_grid()
    sim = simultaneous_disk_margin(mimo_loop_at_input(parts.pair, parts.K_law, parts.ctx, w), w)
    worst = min(loops, key=lambda k: (loops[k].disk_margin if math.isfinite(loops[k].disk_margin) else math.inf))
    stable = disc["stable"]
    if not stable:  # a disk margin presumes a stable closed loop: none left
        sim = {**sim, **_disk_numbers(0.0)}
    return Analysis(controller=name, loops=loops, poles=poles, K=parts.K,
                    warnings=tuple(_warnings(loops, poles, disc)),
                    K_law=parts.K_law, A_cl=parts.A_cl, B_ref=parts.B_ref, settings=settings,
                    stable=stable, max_abs_pole_z=disc["max_abs_pole_z"], pole_re_per_s=disc["re_per_s"],
                    worst_loop=worst, simultaneous=sim, sampled={k: v for k, v in disc.items() if k != "poles_z"},
                    poles_z=disc["poles_z"], _fns=dict(parts.loops))


@dataclass(frozen=True)
class MarginSummary:
    """The stability numbers of a scenario's loops that a tuner's constraints read, as
    `loop_margins` returns them: each the same number as `analyze` gives.

    Attributes
    ----------
    controller : str
        The controller's registry name.
    loops : dict
        Loop name → {"disk_margin", "dm_s", "delay_s", "pm_deg", "gm_db"}: the loop's disk margin α,
        delay margin [s], hold and latency delay [s], phase margin [deg] and gain margin [dB], with
        all delays (`LoopMargins`).
    stable : bool
        The sampled closed loop's poles inside the unit circle (`Analysis.stable`).
    max_abs_pole_z : float
        Its largest |z| per inner period.
    pole_re_per_s : float
        ln|z|/T [1/s] of that pole.
    """

    controller: str
    loops: dict[str, dict[str, float]]
    stable: bool
    max_abs_pole_z: float
    pole_re_per_s: float

    def to_dict(self) -> dict:
        """JSON-ready (non-finite numbers as None)."""
        return _json({"controller": self.controller, "loops": self.loops, "stable": bool(self.stable),
                      "max_abs_pole_z": self.max_abs_pole_z, "pole_re_per_s": self.pole_re_per_s})


def loop_margins(scenario: Scenario, *, drag: bool = True) -> MarginSummary:
    """Each loop's disk, delay, phase and gain margin (with all delays) and the sampled closed
    loop's stability of `scenario`: the numbers of `analyze` that a tuner's margin constraints read
    (`quadsim.studies.tune.check_constraints`), without the rest (the delay-free margins, the
    closed-loop poles, the simultaneous disk margin): a few times faster.

    Parameters
    ----------
    scenario : Scenario
        The flight to analyse (`analyze` reads the same of it: `depends_on`).
    drag : bool, default True
        Include the plant's linear drag.

    Returns
    -------
    MarginSummary
        Per loop disk_margin, dm_s [s], delay_s [s], pm_deg, gm_db; stable, max_abs_pole_z,
        pole_re_per_s.

    Raises
    ------
    ValueError
        For a controller without a linear analysis.

    Examples
    --------
    >>> from quadsim.analysis import analyze, loop_margins
    >>> from quadsim.simulation.simulate import Scenario
    >>> m = loop_margins(Scenario())
    >>> m.stable, list(m.loops), round(m.loops["roll"]["disk_margin"], 3), round(1e3 * m.loops["roll"]["dm_s"], 2)
    (True, ['x', 'y', 'z', 'roll', 'pitch', 'yaw'], 1.552, 17.01)
    >>> m.loops["z"]["pm_deg"] == analyze(Scenario()).loops["z"].pm_deg
    True
    """
    parts, _, name = _parts_of(scenario, None, drag)
    m = _loop_margins(parts, with_delay=True, no_delay=False)[True]
    assert parts.pair is not None and parts.ctx is not None  # every law's parts carry them
    disc = sampled_closed_loop(parts.pair, parts.K_law, parts.ctx)
    loops = {k: {"disk_margin": m[k]["disk_margin"], "dm_s": m[k]["dm_s"], "delay_s": parts.delays[k],
                 "pm_deg": m[k]["pm_deg"], "gm_db": m[k]["gm_db"]} for k in parts.loops}
    return MarginSummary(controller=name, loops=loops, stable=bool(disc["stable"]),
                         max_abs_pole_z=float(disc["max_abs_pole_z"]), pole_re_per_s=float(disc["re_per_s"]))


# ---------------------------------------------------------------------------------------------
# margins under parameter errors
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ErrorMargins:
    """Margins over n random plants (the controller keeps its model): per loop, the draws' PM
    [deg], GM [dB] and DM [s] (arrays (n,)) and `loops`: name → {pm_deg_min, pm_deg_p5,
    gm_db_min, gm_db_p5, dm_s_min, dm_s_p5}; errors_pct: the draws (n, 4) of (mass, inertia, kF,
    arm) errors [%] (`Vehicle.with_errors`); sigma_pct the standard deviations used."""

    controller: str
    n: int
    seed: int
    sigma_pct: dict
    errors_pct: np.ndarray
    pm_deg: dict
    gm_db: dict
    dm_s: dict
    loops: dict

    def to_dict(self) -> dict:
        return _json({"controller": self.controller, "n": self.n, "seed": self.seed, "sigma_pct": self.sigma_pct,
                      "loops": self.loops})

    def format_table(self) -> str:
        head = f"{'loop':<8}{'PM min':>9}{'PM p5':>9}{'GM min':>9}{'GM p5':>9}{'DM min [ms]':>13}"
        sig = ", ".join(f"{k.removesuffix('_error')} {v:g} %" for k, v in self.sigma_pct.items() if v)
        lines = [f"{label_of(self.controller)} margins over {self.n} plants (σ: {sig or 'none'}; seed {self.seed})",
                 head, "-" * len(head)]
        for k, d in self.loops.items():
            lines.append(f"{k:<8}{_fmt(d['pm_deg_min']):>9}{_fmt(d['pm_deg_p5']):>9}{_fmt(d['gm_db_min']):>9}"
                         f"{_fmt(d['gm_db_p5']):>9}{_fmt(d['dm_s_min'], 1e3, 2):>13}")
        return "\n".join(lines)


def margins_under_errors(scenario, n: int = 200, seed: int = 0, *, mass_error: float = 10.0,
                         inertia_error: float = 10.0, kf_error: float = 5.0, arm_error: float = 0.0,
                         drag: bool = True) -> ErrorMargins:
    """Margins (with all delays) of `scenario`'s loops over n plants drawn around the scenario's plant.

    Each relative error [%] (the representation of `Vehicle.with_errors` and the CLI's
    --mass-error …) is normal with the given standard deviation [%] (inertia: one draw for all
    three axes; kM follows kF), clipped to ±90 %; numpy Generator(PCG64(seed)). The controller
    keeps `scenario.design_vehicle`.

    Parameters
    ----------
    scenario : Scenario
        The flight whose loops are analysed (`analyze`).
    n : int, default 200
        Number of plants drawn, in [1, 100000].
    seed : int, default 0
        Seed of the draws (≥ 0).
    mass_error, inertia_error, kf_error, arm_error : float, default 10.0, 10.0, 5.0, 0.0
        Standard deviations of the mass, inertia, kF and arm-length errors [%], in [0, 100].
    drag : bool, default True
        Include the plant's linear drag.

    Returns
    -------
    ErrorMargins
        Per loop the min and 5th percentile of PM [deg], GM [dB] and DM [s] (`loops`), the
        draws' margins and the errors drawn (`errors_pct`, (n, 4)).

    Raises
    ------
    ValueError
        For an n, seed or standard deviation out of range, or a controller without a linear
        analysis.

    Examples
    --------
    >>> from quadsim.analysis import margins_under_errors
    >>> from quadsim.simulation.simulate import Scenario
    >>> e = margins_under_errors(Scenario(), n=5)
    >>> e.errors_pct.shape, round(e.loops["z"]["pm_deg_min"], 1)
    ((5, 4), 87.2)
    >>> margins_under_errors(Scenario(), n=0)
    Traceback (most recent call last):
    ...
    ValueError: n: expected an integer in [1, 100000], got 0
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= 100_000:
        raise ValueError(f"n: expected an integer in [1, 100000], got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: expected an integer >= 0, got {seed!r}")
    sig = {"mass_error": mass_error, "inertia_error": inertia_error, "kf_error": kf_error, "arm_error": arm_error}
    for k, v in sig.items():
        if not isinstance(v, (int, float, np.floating, np.integer)) or isinstance(v, bool) or not math.isfinite(v) \
                or not 0.0 <= v <= 100.0:
            raise ValueError(f"{k}: expected a standard deviation in [0, 100] %, got {v!r}")
    parts, ctx, name = _parts_of(scenario, None, drag)  # checks the scenario and the controller
    rng = np.random.Generator(np.random.PCG64(int(seed)))
    draws = np.clip(rng.standard_normal((int(n), 4)) * np.array(list(sig.values()), dtype=float), -90.0, 90.0)
    base = scenario.vehicle
    loop_names = list(parts.loops)
    pm = {k: np.empty(n) for k in loop_names}
    gm = {k: np.empty(n) for k in loop_names}
    dm = {k: np.empty(n) for k in loop_names}
    for i, (em, ei, ek, ea) in enumerate(draws):
        plant = base.with_errors(mass_pct=em, inertia_pct=ei, k_f_pct=ek, arm_pct=ea)
        parts_i, _, _ = _parts_of(scenario, plant, drag)
        res = _loop_margins(parts_i, no_delay=False)[True]
        for k in loop_names:
            pm[k][i], gm[k][i], dm[k][i] = res[k]["pm_deg"], res[k]["gm_db"], res[k]["dm_s"]

    def p5(a):
        return float(np.percentile(a, 5.0, method="lower"))

    loops = {k: {"pm_deg_min": float(pm[k].min()), "pm_deg_p5": p5(pm[k]), "gm_db_min": float(gm[k].min()),
                 "gm_db_p5": p5(gm[k]), "dm_s_min": float(dm[k].min()), "dm_s_p5": p5(dm[k])} for k in loop_names}
    return ErrorMargins(controller=name, n=int(n), seed=int(seed), sigma_pct={k: float(v) for k, v in sig.items()},
                        errors_pct=draws, pm_deg=pm, gm_db=gm, dm_s=dm, loops=loops)
