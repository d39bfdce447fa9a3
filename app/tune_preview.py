"""The Auto-tune folder's preview of a result: the current and the tuned gains checked on the frozen
scenario (`Checked`: their margins on the vehicle with the default constraints, and their fresh
runs' statistics), the table, the notes and the warnings shown before the sliders take a result
(`Preview`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import quadsim
from quadsim.model.scenario import Gains
from quadsim.simulation.metrics import Metrics
from quadsim.studies.tune import (
    FRESH_SEED,
    PLANT_SPREAD_PCT,
    Constraints,
    FreshCheck,
    TuneResult,
    check_constraints,
    fresh_scenarios,
)
from quadsim_app.plots import fmt_mse


def spreads() -> str:
    """The tuner's plant spreads in words (mass ±10 %, …)."""
    names = {"mass": "mass", "inertia": "inertia", "k_f": "kF", "motor": "motor dynamics"}
    return ", ".join(f"{names.get(k, k)} ±{v:g} %" for k, v in PLANT_SPREAD_PCT.items())


@dataclass(frozen=True)
class Checked:
    """One gain set of the preview: its margins on the frozen scenario's vehicle (`check_constraints`
    with the default Constraints and the fresh runs' rotor-limit share), its fresh runs' metrics
    (run order; empty when they were not flown) and their statistics (`FreshCheck`: a crash is an
    infinite error; None when the runs were not flown)."""

    gains: Gains
    runs: tuple[Metrics, ...]
    feasible: bool
    violations: tuple[str, ...]
    margins: dict[str, Any]
    fresh: FreshCheck | None = None

    @property
    def loops(self) -> dict[str, dict[str, Any]]:
        return {k: v for k, v in self.margins.items() if isinstance(v, dict) and "disk_margin" in v}

    @property
    def worst_disk(self) -> tuple[float, str] | None:
        """(α, loop) of the loop with the smallest disk margin (NaN counts as the worst); None
        without a linear analysis."""
        loops = self.loops
        if not loops:
            return None
        name = min(loops, key=lambda k: _worst_first(loops[k]["disk_margin"]))
        return float(loops[name]["disk_margin"]), name

    @property
    def worst_delay(self) -> tuple[float, str] | None:
        """(dm_s / dm_required_s, loop) of the loop with the smallest ratio; None without a linear
        analysis."""
        loops = self.loops
        if not loops:
            return None
        ratios = {k: float(m["dm_s"]) / float(m["dm_required_s"]) if m["dm_required_s"] > 0 else math.inf
                  for k, m in loops.items()}
        name = min(ratios, key=lambda k: _worst_first(ratios[k]))
        return ratios[name], name

    @property
    def stable(self) -> bool | None:
        cl = self.margins.get("closed_loop")
        return None if cl is None else bool(cl["stable"])


def _worst_first(x: float) -> float:
    return -math.inf if math.isnan(x) else x


@dataclass(frozen=True)
class Preview:
    """What the folder shows before the sliders take a result: the tuner's result, the current and
    the tuned gains checked (`Checked`), and why the fresh runs are missing if they are (error: the
    check failed; cancelled: skipped)."""

    scenario: quadsim.Scenario
    result: TuneResult
    current: Checked
    tuned: Checked
    fresh_runs: int
    error: str | None = None
    cancelled: bool = False

    def rows(self) -> list[tuple[str, str, str]]:
        """The table's rows: (what, current, tuned), as shown."""
        c, cur, tun = Constraints(), self.current, self.tuned
        out = [(f"worst disk margin α (≥ {c.disk_margin:g})", _disk(cur), _disk(tun)),
               ("worst delay margin / required (≥ 1)", _delay(cur), _delay(tun)),
               ("sampled closed loop stable", _stable(cur), _stable(tun))]
        a, b = cur.fresh, tun.fresh
        for key, what, fmt in (("mean_mse_m2", "MSE mean [m²] (a crash: ∞)", _mse),
                               ("p95_mse_m2", "MSE p95 [m²]", _mse),
                               ("mean_flown_mse_m2", "MSE mean without the crashes [m²]", _mse),
                               ("success_share", "no crash (not diverged)", _pct),
                               ("reached_goal_share", "reached the goal", _pct),
                               ("rotor_limit_share", f"rotor at a limit (≤ {100 * c.rotor_limit_share:g} %)", _pct)):
            out.append((what, "—" if a is None else fmt(getattr(a, key)), "—" if b is None else fmt(getattr(b, key))))
        return out

    def markdown(self) -> str:
        r = self.result
        if self.error is not None:
            runs = f"the {self.fresh_runs} fresh runs failed: {self.error}"
        elif self.cancelled:
            runs = f"the {self.fresh_runs} fresh runs were skipped (cancelled)"
        else:
            d = fresh_scenarios(self.scenario, 1)[0].disturbance
            world = (f"the world's random streams of seed {d.seed}" if d.random
                     else "a world without random streams (the plants differ)")
            runs = (f"{self.fresh_runs} fresh runs, none flown in the tuning: plants drawn with seed {FRESH_SEED} "
                    f"({spreads()}), {world}")
        lines = ["**Tuned vs current gains**", "", "| | current | tuned |", "|---|---:|---:|",
                 *(f"| {a} | {b} | {c} |" for a, b, c in self.rows()), "",
                 f"<small>Margins on the vehicle (the default constraints); {runs}.</small>", "",
                 f"Tuner ({r.objective}, {'constrained' if r.constrained else 'unconstrained'}): {r.message}"]
        return "\n".join(lines)

    def warnings(self) -> list[str]:
        """What the user should know before taking the tuned gains."""
        r, out = self.result, []
        if not r.improved:
            out.append("**not improved**: the tuner found nothing clearly better than the current gains")
        if not r.feasible:
            out.append("**infeasible**: " + "; ".join(r.violations))
        elif self.tuned.violations:
            out.append("**outside the margin constraints**: " + "; ".join(self.tuned.violations))
        ct, tt = self.current.fresh, self.tuned.fresh
        if ct is not None and tt is not None:
            if tt.success_share < ct.success_share:
                out.append("**more fresh runs diverge** with the tuned gains")
            elif tt.p95_mse_m2 > ct.p95_mse_m2 or tt.mean_flown_mse_m2 > ct.mean_flown_mse_m2:
                out.append("**worse on the fresh runs**: a higher MSE than the current gains")
        return out


def _disk(s: Checked) -> str:
    w = s.worst_disk
    return "no linear analysis" if w is None else f"{_num(w[0])} ({w[1]})"


def _delay(s: Checked) -> str:
    w = s.worst_delay
    return "no linear analysis" if w is None else f"{_num(w[0])} ({w[1]})"


def _stable(s: Checked) -> str:
    st = s.stable
    return "no linear analysis" if st is None else ("yes" if st else "**no**")


def _num(x: float) -> str:
    if math.isnan(x):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    return f"{x:.3g}"


def _mse(x: float) -> str:
    return _num(x) if not math.isfinite(x) else fmt_mse(x)


def _pct(x: float) -> str:
    return "—" if math.isnan(x) else f"{100 * x:.3g} %"


def check_gains(scenario: quadsim.Scenario, gains: Gains, runs: list[Metrics]) -> Checked:
    """`Checked` of gains on the frozen scenario, with its fresh runs (maybe none)."""
    fresh = FreshCheck.of(runs, FRESH_SEED) if runs else None  # once: the table and the warnings read it
    ok, _, msgs, margins = check_constraints(scenario.with_(gains=gains), Constraints(),
                                             rotor_limit_share=0.0 if fresh is None else fresh.rotor_limit_share)
    return Checked(gains=gains, runs=tuple(runs), feasible=ok, violations=tuple(msgs), margins=margins, fresh=fresh)
