"""The report's table (the README shows it) and our re-run of every case, for the README and `quadsim table`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from quadsim.model.controllers import default_gains
from quadsim.model.scenario import Scenario
from quadsim.model.trajectories import CircleHelix, DiamondHelix
from quadsim.simulation.simulate import simulate

# (controller, preset, trajectory, start, stop, report's iterations, flight time [s], MSE [m²])
CASES = (
    ("pd", "report", "diamond", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 180, 9.0, 0.012),
    ("pd", "report", "circle", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 600, 30.0, 0.027),
    ("pd", "report", "circle", None, None, None, None, None),
    ("lqr", "report", "diamond", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 193, 9.63, 0.035),
    ("lqr", "report", "circle", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 300, 15.0, 0.064),
    ("lqr", "report", "circle", None, None, None, None, None),
    ("lqr", "tuned", "diamond", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), None, None, None),
    ("lqr", "tuned", "circle", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), None, None, None),
    ("lqr", "tuned", "circle", None, None, None, None, None),
)
_TRAJ = {"diamond": DiamondHelix, "circle": CircleHelix}


def case_scenario(controller: str, preset: str, trajectory: str, start: tuple[float, float, float] | None,
                  stop: tuple[float, float, float] | None, **overrides: Any) -> Scenario:
    return Scenario(trajectory=_TRAJ[trajectory](), gains=default_gains(controller, preset),
                    start_m=start, stop_m=stop, **overrides)


def reproduce_table(**overrides: Any) -> list[dict[str, Any]]:
    """Re-fly every case of the report's table: the report's figures beside ours.

    Parameters
    ----------
    **overrides
        Scenario fields every case is flown with (e.g. ``config=SimConfig(...)``,
        ``vehicle=...``), on top of the case's trajectory, gains, start and stop.

    Returns
    -------
    list of dict
        One row per CASES entry: controller, preset, trajectory, start_m, stop_m [m]; the
        report's report_iterations, report_time_s [s], report_mse_m2 [m²] (None where the
        report has no figure); ours: iterations, flight_time_s [s], status, mse_m2 [m²],
        rotor_limit_fraction. `table_markdown` renders them.

    Examples
    --------
    >>> from quadsim.studies.report import reproduce_table
    >>> rows = reproduce_table()
    >>> len(rows)
    9
    >>> r = rows[0]
    >>> r["controller"], r["trajectory"], r["report_iterations"], r["iterations"], r["status"]
    ('pd', 'diamond', 180, 180, 'reached_goal')
    >>> r["report_mse_m2"], round(r["mse_m2"], 4)
    (0.012, 0.0126)
    """
    rows = []
    for ctrl, preset, traj, start, stop, it, t, mse in CASES:
        sc = case_scenario(ctrl, preset, traj, start, stop, **overrides)
        m = simulate(sc).metrics
        rows.append({"controller": ctrl, "preset": preset, "trajectory": traj, "start_m": list(sc.start),
                     "stop_m": list(sc.stop), "report_iterations": it, "report_time_s": t, "report_mse_m2": mse,
                     "iterations": m.iterations, "flight_time_s": m.flight_time_s, "status": m.status,
                     "mse_m2": m.mse_m2, "rotor_limit_fraction": m.rotor_limit_fraction})
    return rows


def table_markdown(rows: list[dict[str, Any]]) -> str:
    def pt(p: Sequence[float]) -> str:
        return "(" + ", ".join(f"{c:g}" for c in p) + ")"

    def rep(r: dict[str, Any]) -> str:
        if r["report_iterations"] is None:
            return "—"
        return f"{r['report_iterations']} it, {r['report_time_s']:g} s, {r['report_mse_m2']:g}"

    out = ["| controller | trajectory | start → stop | report | ours: iterations, time, status | ours: MSE [m²] "
           "| rotor at limit |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['controller']} ({r['preset']}) | {r['trajectory']} | {pt(r['start_m'])} → {pt(r['stop_m'])} "
                   f"| {rep(r)} | {r['iterations']}, {r['flight_time_s']:.2f} s, {r['status']} | {r['mse_m2']:.4f} "
                   f"| {100 * r['rotor_limit_fraction']:.1f} % |")
    return "\n".join(out)
