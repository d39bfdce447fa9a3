"""Result readout and time-series plots of one tab (uPlot through `gui.add_uplot`; plotly would cost
~4.8 MB of JavaScript per client). Plots are decimated to at most MAX_POINTS samples per series."""

from __future__ import annotations

import math

import numpy as np

import quadsim

MAX_POINTS = 400
_C = ("#d62728", "#2ca02c", "#1f77b4", "#9467bd")  # x/roll/rotor1, y/pitch/rotor2, z/yaw/rotor3, rotor4
_X_SCALE = {"x": {"time": False, "auto": True}}


def fmt_mse(x: float) -> str:
    """MSE as shown in the panel (4 significant digits)."""
    return f"{x:.4g}" if math.isfinite(x) else str(x)


def _status_line(result: quadsim.Result) -> str:
    return f"**{result.reason}**"  # "reached goal after …", "timeout at …", "diverged at t = …"


def readout_markdown(shown: quadsim.Result | None, previous: quadsim.Result | None,
                     latest: quadsim.Result | None = None) -> str:
    """Markdown of the metrics of `shown` (the last good run), the previous run's MSE beside it, and
    — when the newest run diverged — that run's reason on top."""
    lines = []
    if latest is not None and latest is not shown:
        lines += [f"**DIVERGED** — {latest.reason}. Showing the last good run:", ""]
    if shown is None:
        lines.append("*simulating…*")
        return "\n".join(lines)
    m = shown.metrics
    sc = shown.scenario
    ax = ", ".join(f"{a} {fmt_mse(v)}" for a, v in zip("xyz", m.mse_axis_m2, strict=True))
    prev = f" · previous **{fmt_mse(previous.metrics.mse_m2)}**" if previous is not None else ""
    lines += [
        _status_line(shown),
        "",
        f"**MSE {fmt_mse(m.mse_m2)} m²**{prev}",
        "",
        f"per axis: {ax} m²",
        "",
        f"iterations **{m.iterations}** · flight time **{m.flight_time_s:.2f} s** · "
        f"rotor at limit **{100.0 * m.rotor_limit_fraction:.1f} %** of samples",
        "",
        f"<small>{sc.controller.name.upper()} on the {sc.trajectory.name} helix, "
        f"start {_pt(sc.start)} → goal {_pt(sc.stop)}</small>",
    ]
    return "\n".join(lines)


def _pt(p) -> str:
    return "(" + ", ".join(f"{c:g}" for c in p) + ")"


def _decimate(n: int) -> np.ndarray:
    step = max(1, math.ceil(n / MAX_POINTS))
    idx = np.arange(0, n, step)
    if n and idx[-1] != n - 1:
        idx = np.r_[idx, n - 1]
    return idx


def _series(label: str, color: str, *, dash: bool = False, width: float = 1.5) -> dict:
    s = {"label": label, "stroke": color, "width": width}
    if dash:
        s["dash"] = [6, 4]
    return s


def _axes(y_label: str) -> tuple:
    return ({"label": "t [s]"}, {"label": y_label, "size": 56})


class Plots:
    """Four uPlots: position error, desired vs actual position, attitude, rotor thrusts vs limits."""

    def __init__(self, gui, *, order: float | None = None, height: int = 170):
        empty = (np.zeros(2), np.zeros(2))
        t = {"label": "t [s]"}
        self.error = gui.add_uplot(
            empty + (np.zeros(2),) * 2, (t, *(_series(f"e{a}", _C[i]) for i, a in enumerate("xyz"))),
            title="Position error p − p_des [m]", scales=_X_SCALE, axes=_axes("m"), height=height, order=order)
        pos_series = []
        for i, a in enumerate("xyz"):
            pos_series += [_series(a, _C[i]), _series(f"{a} des", _C[i], dash=True, width=1.0)]
        self.position = gui.add_uplot(
            empty + (np.zeros(2),) * 5, (t, *pos_series), title="Position: actual (solid) vs desired (dashed) [m]",
            scales=_X_SCALE, axes=_axes("m"), height=height, order=order)
        self.attitude = gui.add_uplot(
            empty + (np.zeros(2),) * 2,
            (t, *(_series(n, _C[i]) for i, n in enumerate(("roll φ", "pitch θ", "yaw ψ")))),
            title="Attitude (Z-X-Y Euler) [deg]", scales=_X_SCALE, axes=_axes("deg"), height=height, order=order)
        self.thrust = gui.add_uplot(
            empty + (np.zeros(2),) * 5,
            (t, *(_series(f"f{i + 1}", _C[i], width=1.0) for i in range(4)),
             _series("min", "#777777", dash=True, width=1.0), _series("max", "#777777", dash=True, width=1.0)),
            title="Rotor thrusts vs limits [N]", scales=_X_SCALE, axes=_axes("N"), height=height, order=order)

    def update(self, result: quadsim.Result) -> None:
        idx = _decimate(len(result.t_s))
        t = result.t_s[idx]
        e = result.error_m[idx]
        self.error.data = (t, e[:, 0], e[:, 1], e[:, 2])
        p, pd = result.pos_m[idx], result.ref.pos_m[idx]
        self.position.data = (t, p[:, 0], pd[:, 0], p[:, 1], pd[:, 1], p[:, 2], pd[:, 2])
        a = np.degrees(result.euler_rad[idx])
        self.attitude.data = (t, a[:, 0], a[:, 1], a[:, 2])
        f = result.rotor_thrust_N[idx]
        lo, hi = result.scenario.vehicle.rotor_thrust_limits_N
        self.thrust.data = (t, f[:, 0], f[:, 1], f[:, 2], f[:, 3], np.full(len(t), lo), np.full(len(t), hi))
