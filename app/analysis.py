"""The Analysis section of a tab: the linear view of the drawn scenario (`quadsim.analysis`).

A margins table (loop | GM dB | PM ° | DM ms | ωc rad/s), a warning line when a loop has less than
30° of phase or 6 dB of gain margin (or the analysis failed), a loop picker, the picked loop's Bode
plot (magnitude and phase, two uPlots on a log frequency axis; dashed: without the hold and
latency delays) and the pole map of the delay-free closed loop (uPlot points, both axes on an
arcsinh scale so poles from 0.1 to 1e7 1/s stay readable).

uPlot options stay JSON (viser 1.1.1 sends them as they are): no functions, no series "value"
option (it breaks uPlot), every series as a float array of the x array's length. The section does
not compute: `show(analysis)` draws a `quadsim.analysis.Analysis`, `show_error(msg)` says why there
is none, `clear()` empties it. The folder heading counts the warnings, so a collapsed folder still
shows them ("Analysis: ⚠ 2 warnings")."""

from __future__ import annotations

import html
import math

import numpy as np

from app.plots import _series
from quadsim.analysis import GM_WARN_DB, PD_LOOPS, PM_WARN_DEG, W_MIN_RPS, Analysis
from quadsim.model.controllers import label_of

BODE_POINTS = 400
TITLE = "Analysis"
HEIGHT_PX = 190
_C = ("#1f77b4", "#d62728", "#777777", "#2ca02c")
_LOG_X = {"x": {"time": False, "distr": 3}}
_GRID = {"grid": {"stroke": "#eeeeee", "width": 0.5}, "ticks": {"size": 4, "width": 0.5}}
_X_AXIS = {"label": "ω [rad/s]", **_GRID}


MC_PLANTS = 100  # draws of the Monte-Carlo margins (≈ 0.5 s per analysis, off by default)

def _num(x: float, scale: float = 1.0, fmt: str = ".1f") -> str:
    if x is None or math.isnan(x):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    return format(x * scale, fmt)


def margins_markdown(analysis: Analysis) -> str:
    """The margins table of an analysis (markdown)."""
    lines = ["| loop | GM dB | PM ° | DM ms | ωc rad/s |", "|---|---:|---:|---:|---:|"]
    for name, m in analysis.loops.items():
        lines.append(f"| {name} | {_num(m.gm_db)} | {_num(m.pm_deg)} | {_num(m.dm_s, 1e3, '.3g')} | "
                     f"{_num(m.wc_rps, 1.0, '.4g')} |")
    s = analysis.settings
    lag = f", motor lag τ {1e3 * s['motor_tau_s']:.3g} ms" if s.get("motor_tau_s") else ""
    lines += ["", f"<small>{label_of(analysis.controller)} at hover; delay (hold + latency) "
                  f"{1e3 * s['inner_delay_s']:.3g} ms inner, {1e3 * s['outer_delay_s']:.3g} ms outer{lag}. "
                  f"DM: the extra delay the loop tolerates.</small>"]
    return "\n".join(lines)


def bode_grid(analysis: Analysis, loop: str, points: int = BODE_POINTS) -> np.ndarray:
    """Frequencies [rad/s] of the Bode plot: 1e-2 … 1e4 rad/s, wider when the crossover is high."""
    m = analysis.loops[loop]
    wc = max((w for w in (m.wc_rps, m.wc_rps_no_delay) if w is not None and math.isfinite(w)), default=0.0)
    top = max(1e4, 10.0 ** math.ceil(math.log10(3.0 * wc))) if wc > 0 else 1e4
    return np.logspace(math.log10(W_MIN_RPS), math.log10(min(top, 1e9)), points)


def _finite(y: np.ndarray, lo: float = -1e6, hi: float = 1e6) -> np.ndarray:
    """Float array without inf or NaN (clipped), rounded for the legend."""
    y = np.nan_to_num(np.asarray(y, dtype=float), nan=0.0, posinf=hi, neginf=lo)
    return np.round(np.clip(y, lo, hi), 4) + 0.0


def pole_series(poles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Re, Im) of the poles sorted by real part (uPlot's x must not decrease)."""
    p = np.asarray(poles, dtype=complex).reshape(-1)
    if not len(p):
        return np.zeros(1), np.zeros(1)
    k = np.lexsort((p.imag, p.real))
    return _finite(p.real[k], -1e12, 1e12), _finite(p.imag[k], -1e12, 1e12)


def _pole_scales(re: np.ndarray, im: np.ndarray) -> dict:
    x_lo = min(float(re.min()) * 1.3, -1.0)
    x_hi = max(float(re.max()) * 1.3, 0.0) + 0.5
    y = max(float(np.abs(im).max()) * 1.3, 1.0)
    return {"x": {"time": False, "auto": False, "range": [x_lo, x_hi], "distr": 4, "asinh": 1},
            "y": {"auto": False, "range": [-y, y], "distr": 4, "asinh": 1}}


class AnalysisPanel:
    """The Analysis folder under `gui` (inside the caller's folder context, if any)."""

    def __init__(self, gui, *, order: float | None = None, expand_by_default: bool = False,
                 height: int = HEIGHT_PX):
        self._analysis: Analysis | None = None
        self._muted = False
        self.folder = gui.add_folder(TITLE, order=order, expand_by_default=expand_by_default)
        with self.folder:
            self.warning = gui.add_markdown("", visible=False)
            self.table = gui.add_markdown("*no analysis yet*")
            self.mc_on = gui.add_checkbox(f"Margins over {MC_PLANTS} random plants", False,
                                          hint="min and p5 of the margins when the plant's mass, inertia and kF "
                                               "differ from the controller's model (σ 10 %, 10 %, 5 %; seeded)")
            self.mc_table = gui.add_markdown("", visible=False)
            self.loop = gui.add_dropdown("Loop", PD_LOOPS, initial_value="z",
                                         hint="the loop of the Bode plot (where it is broken: see the docs)")
            empty = (np.array([W_MIN_RPS, 1e4]),) + (np.zeros(2),) * 2
            w = {"label": "ω [rad/s]"}
            self.magnitude = gui.add_uplot(
                empty, (w, _series("|L|", _C[0]), _series("0 dB", _C[2], dash=True, width=1.0)),
                title="Bode magnitude [dB]", scales=_LOG_X,
                axes=(_X_AXIS, {"label": "dB", "size": 50}), height=height)
            self.phase = gui.add_uplot(
                (empty[0],) + (np.zeros(2),) * 3,
                (w, _series("∠L", _C[0]), _series("∠L no delay", _C[0], dash=True, width=1.0),
                 _series("−180°", _C[1], dash=True, width=1.0)),
                title="Bode phase [deg]", scales=_LOG_X,
                axes=(_X_AXIS, {"label": "deg", "size": 50}), height=height)
            points = {"show": True, "size": 8, "width": 1, "stroke": _C[1], "fill": _C[1]}
            self.poles = gui.add_uplot(
                (np.zeros(2), np.zeros(2)),
                ({"label": "Re [1/s]"}, {"label": "poles", "stroke": "rgba(0,0,0,0)", "width": 1, "points": points}),
                title="Closed-loop poles (delay free; asinh axes)", scales=_pole_scales(np.zeros(1), np.zeros(1)),
                axes=({"label": "Re [1/s]", **_GRID}, {"label": "Im [1/s]", "size": 56, **_GRID}),
                height=height, cursor={"drag": {"x": False, "y": False}})
        self.loop.on_update(lambda _e: None if self._muted else self._draw_bode())

    # ---- updates ---------------------------------------------------------------------------------

    def show(self, analysis: Analysis) -> None:
        """Draw an analysis: table, warning line, loop choices (the pick kept when it exists), Bode
        plot of the picked loop, pole map."""
        self._analysis = analysis
        names = tuple(analysis.loops)
        self._muted = True
        try:
            if tuple(self.loop.options) != names:
                keep = self.loop.value if self.loop.value in names else names[0]
                self.loop.options = names
                self.loop.value = keep
        finally:
            self._muted = False
        self.table.content = margins_markdown(analysis)
        self._warn(list(analysis.warnings))
        self._draw_bode()
        re, im = pole_series(analysis.poles)
        self.poles.scales = _pole_scales(re, im)
        self.poles.data = (re, im)

    def show_under_errors(self, em) -> None:
        """The margins over random plants (a quadsim.analysis.ErrorMargins), or None: hidden."""
        if em is None:
            self.mc_table.visible = False
            return
        rows = ["| loop | PM min [°] | PM p5 [°] | GM min [dB] | GM p5 [dB] |", "|---|---|---|---|---|"]
        for name, d in em.loops.items():
            rows.append(f"| {name} | {_num(d['pm_deg_min'])} | {_num(d['pm_deg_p5'])} | {_num(d['gm_db_min'])} | "
                        f"{_num(d['gm_db_p5'])} |")
        sig = ", ".join(f"{k.removesuffix('_error')} {v:g} %" for k, v in em.sigma_pct.items() if v)
        self.mc_table.content = f"<small>{em.n} plants (σ {sig}; seed {em.seed})</small>\n\n" + "\n".join(rows)
        self.mc_table.visible = True

    def show_error(self, msg: str) -> None:
        """No analysis for the drawn scenario: say why (the plots are emptied)."""
        self.clear()
        self.warning.content = f'<span style="color:#c62828">⚠ {html.escape(str(msg))}</span>'
        self.warning.visible = True
        self._label(f"{TITLE}: not available")

    def clear(self) -> None:
        self._analysis = None
        self.mc_table.visible = False
        self.table.content = "*no analysis yet*"
        self._warn([])
        x = np.array([W_MIN_RPS, 1e4])
        self.magnitude.data = (x, np.zeros(2), np.zeros(2))
        self.phase.data = (x, np.zeros(2), np.zeros(2), np.full(2, -180.0))
        self.poles.data = (np.zeros(2), np.zeros(2))

    # ---- internals --------------------------------------------------------------------------------

    def _label(self, label: str) -> None:
        if self.folder.label != label:
            self.folder.label = label

    def _warn(self, warnings: list[str]) -> None:
        n = len(warnings)
        self._label(f"{TITLE}: ⚠ {n} warning{'s' if n > 1 else ''}" if n else TITLE)
        if not warnings:
            self.warning.content = ""
            self.warning.visible = False
            return
        text = "<br>".join(html.escape(w) for w in warnings)
        self.warning.content = (f'<span style="color:#b26a00">⚠ margins below {PM_WARN_DEG:g}° / {GM_WARN_DB:g} dB '
                                f'or worse:<br>{text}</span>')
        self.warning.visible = True

    def _draw_bode(self) -> None:
        a = self._analysis
        if a is None or self.loop.value not in a.loops:
            return
        name = self.loop.value
        w = bode_grid(a, name)
        _, mag, ph = a.bode(name, w)
        _, _, ph0 = a.bode(name, w, delay=False)
        m = a.loops[name]
        # the delay turns the phase by ω·τ: beyond the grid's resolution (π/4 per point) it is not drawn
        step = math.log(w[1] / w[0])
        ph = np.where(w * m.delay_s * step < math.pi / 4.0, _finite(ph), np.nan)
        ph0 = _finite(ph0)
        finite = np.concatenate([ph[np.isfinite(ph)], ph0, [-180.0]])
        lo, hi = float(finite.min()), float(finite.max())
        pad = max(10.0, 0.05 * (hi - lo))
        self.magnitude.title = f"Bode magnitude [dB]: {name} (ωc {_num(m.wc_rps, 1.0, '.4g')} rad/s)"
        self.magnitude.data = (w, _finite(mag), np.zeros(len(w)))
        self.phase.title = f"Bode phase [deg]: {name} (PM {_num(m.pm_deg)}°, GM {_num(m.gm_db)} dB)"
        self.phase.scales = {**_LOG_X, "y": {"auto": False, "range": [lo - pad, hi + pad]}}
        self.phase.data = (w, ph, ph0, np.full(len(w), -180.0))
