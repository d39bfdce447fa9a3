"""The analysis of a scenario: `analyze` (every loop's margins, the poles, the sampled stability,
the MIMO disk margin, warnings, tables and JSON), `loop_margins` (what a tuner reads of it) and
`margins_under_errors` (the margins over random plant-parameter errors)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, fields

import numpy as np

from quadsim.analysis.frequency import (
    W_MIN_RPS,
    W_TOP_LIMIT_RPS,
    LoopFn,
    _disk_numbers,
    _grid_top,
    bode_of,
    frequency_grid,
    margins,
    simultaneous_disk_margin,
)
from quadsim.analysis.linear import INPUTS, _Parts, mimo_loop_at_input, motor_tau_s, sampled_closed_loop
from quadsim.analysis.parts import _parts_of
from quadsim.model.controllers.registry import label_of
from quadsim.model.scenario import Scenario

PM_WARN_DEG = 30.0
"""A loop's phase margin below this [deg] is warned about."""


GM_WARN_DB = 6.0
"""A loop's gain margin below this [dB] is warned about."""


DISK_WARN = 0.35
"""A loop's disk margin α below this is fragile (warned about): it tolerates less than ±3.1 dB and
±20° at once."""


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
    >>> from quadsim.model.scenario import Scenario
    >>> a = analyze(Scenario())
    >>> a.controller, round(a.loops["z"].pm_deg, 1), a.warnings, a.K is None
    ('pd', 87.2, (), True)
    """

    controller: str
    loops: dict
    poles: np.ndarray
    K: np.ndarray | None
    warnings: tuple
    K_law: np.ndarray | None
    A_cl: np.ndarray | None
    B_ref: np.ndarray | None
    settings: dict
    stable: bool = True
    max_abs_pole_z: float = math.nan
    pole_re_per_s: float = math.nan
    worst_loop: str = ""
    simultaneous: dict = field(default_factory=dict)
    sampled: dict = field(default_factory=dict)
    poles_z: np.ndarray = field(default_factory=lambda: np.zeros(0, complex), repr=False)
    _fns: dict = field(default_factory=dict, repr=False)
    w_max: dict = field(default_factory=dict, repr=False)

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
        if w is None and loop in self.w_max:  # a discrete loop: up to its Nyquist frequency
            w = np.logspace(math.log10(W_MIN_RPS), math.log10(self.w_max[loop]), 1000)
        ref = m.wc_rps if math.isfinite(m.wc_rps) else m.wc_rps_no_delay
        return bode_of(fn, w, w_ref=ref if math.isfinite(ref) else None)

    def closed_loop_ss(self):
        """python-control StateSpace of the delay-free closed loop: input q_des (12), output q (12)."""
        import control

        if self.A_cl is None:
            raise ValueError(f"closed_loop_ss: the {label_of(self.controller)} is a discrete law: no continuous "
                             "closed loop (its sampled one: Analysis.poles_z)")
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
            what = "without delays" if self.A_cl is not None else "as sampled (s = ln z/T)"
            lines.append(f"poles {what}: {len(self.poles)}, slowest Re {re.max():.4g} 1/s, "
                         f"fastest Re {re.min():.4g} 1/s")
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)

    def _setting_text(self) -> str:
        s = self.settings
        lag = "no motor lag" if not s["motor_tau_s"] else f"motor lag τ {1e3 * s['motor_tau_s']:.3g} ms"
        return (f"delays (hold + latency) {1e3 * s['inner_delay_s']:.3g} / {1e3 * s['outer_delay_s']:.3g} ms "
                f"inner / outer, {lag}, drag {'on' if s['drag'] else 'off'}")


def _loop_margins(parts: _Parts, with_delay=True, no_delay=True) -> dict:
    """{True: name -> margins with the delays, False: without}: each loop on its own grid
    (`_Parts.own_grids`) or all on the longest, a grid's values by `_Parts.grid_values` when given."""
    out = {}
    for delay, on in ((True, with_delay), (False, no_delay)):
        if not on:
            continue
        if parts.margins_of is not None:
            out[delay] = parts.margins_of(delay)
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


def _sampled(parts: _Parts) -> dict:
    """The sampled closed loop of the parts: a discrete law's own, else `sampled_closed_loop`."""
    if parts.sampled is not None:
        return parts.sampled()
    assert parts.pair is not None and parts.ctx is not None and parts.K_law is not None  # every other law's
    return sampled_closed_loop(parts.pair, parts.K_law, parts.ctx)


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
        For a controller without a linear analysis (the message lists those with one).

    Examples
    --------
    >>> from quadsim.analysis import analyze
    >>> from quadsim.model.scenario import Scenario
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
    disc = _sampled(parts)
    if parts.A_cl is not None:
        poles = np.linalg.eigvals(parts.A_cl)
        poles = poles[np.lexsort((poles.imag, poles.real))]
    else:  # a discrete law: its sampled closed loop's poles as s = ln(z)/T
        poles = disc.pop("poles_s")
    plant = scenario.vehicle
    settings = {"inner_delay_s": ctx.inner_delay_s, "outer_delay_s": ctx.outer_delay_s,
                "latency_s": ctx.latency_s,
                "motor_tau_s": motor_tau_s(plant),
                "drag": ctx.drag, "yaw_rad": ctx.yaw_rad if name != "pd" else 0.0}
    if parts.K_law is not None and parts.pair is not None and parts.ctx is not None:
        w = frequency_grid()
        sim = simultaneous_disk_margin(mimo_loop_at_input(parts.pair, parts.K_law, parts.ctx, w), w)
    else:  # a dynamic law: no static gain to break the MIMO loop with
        sim = {}
    worst = min(loops, key=lambda k: (loops[k].disk_margin if math.isfinite(loops[k].disk_margin) else math.inf))
    stable = disc["stable"]
    if not stable and sim:  # a disk margin presumes a stable closed loop: none left
        sim = {**sim, **_disk_numbers(0.0)}
    return Analysis(controller=name, loops=loops, poles=poles, K=parts.K,
                    warnings=tuple(_warnings(loops, poles, disc)),
                    K_law=parts.K_law, A_cl=parts.A_cl, B_ref=parts.B_ref, settings=settings,
                    stable=stable, max_abs_pole_z=disc["max_abs_pole_z"], pole_re_per_s=disc["re_per_s"],
                    worst_loop=worst, simultaneous=sim, sampled={k: v for k, v in disc.items() if k != "poles_z"},
                    poles_z=disc["poles_z"], _fns=dict(parts.loops), w_max=dict(parts.w_max or {}))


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
        As `analyze`: for a controller without a linear analysis.

    Examples
    --------
    >>> from quadsim.analysis import analyze, loop_margins
    >>> from quadsim.model.scenario import Scenario
    >>> m = loop_margins(Scenario())
    >>> m.stable, list(m.loops), round(m.loops["roll"]["disk_margin"], 3), round(1e3 * m.loops["roll"]["dm_s"], 2)
    (True, ['x', 'y', 'z', 'roll', 'pitch', 'yaw'], 1.552, 17.01)
    >>> m.loops["z"]["pm_deg"] == analyze(Scenario()).loops["z"].pm_deg
    True
    """
    parts, _, name = _parts_of(scenario, None, drag)
    m = _loop_margins(parts, with_delay=True, no_delay=False)[True]
    disc = _sampled(parts)
    loops = {k: {"disk_margin": m[k]["disk_margin"], "dm_s": m[k]["dm_s"], "delay_s": parts.delays[k],
                 "pm_deg": m[k]["pm_deg"], "gm_db": m[k]["gm_db"]} for k in parts.loops}
    return MarginSummary(controller=name, loops=loops, stable=bool(disc["stable"]),
                         max_abs_pole_z=float(disc["max_abs_pole_z"]), pole_re_per_s=float(disc["re_per_s"]))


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
    >>> from quadsim.model.scenario import Scenario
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
