"""The Analysis folder of a tab: the linear view of the drawn scenario (`quadsim.analysis`).

A margins table (loop | GM dB | PM ° | DM ms | ωc rad/s), a warning line when a loop has less than
30° of phase or 6 dB of gain margin (or the analysis failed), a loop picker, the picked loop's Bode
plot (magnitude and phase, two uPlots on a log frequency axis; dashed: without the hold and
latency delays) and the pole map of the delay-free closed loop (uPlot points, both axes on an
arcsinh scale so poles from 0.1 to 1e7 1/s stay readable).

uPlot options stay JSON (viser 1.1.1 sends them as they are): no functions, no series "value"
option (it breaks uPlot), every series as a float array of the x array's length. `AnalysisPanel`
does not compute: `show(analysis)` draws a `quadsim.analysis.Analysis`, `show_error(msg)` says why
there is none, `clear()` empties it. The folder heading counts the warnings, so a collapsed folder
still shows them ("Analysis: ⚠ 2 warnings").

`AnalysisFolder` computes it for the tab: after each drawn run (`follow`) a latest-wins worker of
its own runs `analyze` of its scenario, never delaying the run and only once the run has stayed
drawn ANALYSIS_SETTLE_S (a drag does not analyse every intermediate run); it is shown if that run
is still the drawn one, and reused while nothing it reads changes (`depends_on`; the last
MEMO_SIZE analyses are kept). The margins over MC_PLANTS random plants (off by default, ≈ 0.5 s)
are a job on the server's scheduler. Each analysis shown (or its failure) is also handed to
`on_analysis(scenario, analysis or None)`: the tab's Result names gains that are fragile on the
vehicle (`fragile_text`)."""

from __future__ import annotations

import collections
import html
import math
import threading
import time
from collections.abc import Callable

import numpy as np

import quadsim
from quadsim.analysis import (
    DISK_WARN,
    GM_WARN_DB,
    PD_LOOPS,
    PM_WARN_DEG,
    W_MIN_RPS,
    Analysis,
    analyze,
    depends_on,
    margins_under_errors,
)
from quadsim.model.controllers import label_of
from quadsim_app.job import FAILED, QUEUED, Job
from quadsim_app.jobs import TabJobs
from quadsim_app.plots import PADDING, _series, x_axis, y_axis
from quadsim_app.worker import Request, Worker

BODE_POINTS = 400
TITLE = "Analysis"
HEIGHT_PX = 190
_C = ("#1f77b4", "#d62728", "#777777", "#2ca02c")
_LOG_X = {"x": {"time": False, "distr": 3}}
_GRID = {"grid": {"stroke": "#eeeeee", "width": 0.5}}
_NO_ZOOM = {"drag": {"x": False, "y": False}}  # static decade ticks: the Bode plots are not zoomed


def si_label(x: float) -> str:
    """A decade's tick label: 0.01, 0.1, 1, 10, 100, 1k, 10k, 100k, 1M, …"""
    for div, prefix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if x >= div:
            return f"{x / div:g}{prefix}"
    return f"{x:g}"


def decade_axis(w: np.ndarray) -> dict:
    """The Bode plots' ω axis: a tick and a grid line at each decade of w only (uPlot's log axis
    draws a grid line at every 1…9 × 10ⁿ), labelled with SI prefixes; static, as JSON allows."""
    lo, hi = math.ceil(math.log10(float(w[0])) - 1e-9), math.floor(math.log10(float(w[-1])) + 1e-9)
    splits = [10.0 ** k for k in range(lo, hi + 1)]
    return x_axis("ω [rad/s]", splits=splits, values=[si_label(v) for v in splits], **_GRID)


MEMO_SIZE = 32  # analyses kept, by what they read (depends_on)
MC_PLANTS = 100  # draws of the Monte-Carlo margins (≈ 0.5 s per analysis, off by default)
ANALYSIS_SETTLE_S = 0.08  # the analysis of a drawn run waits this long; skipped if another run is drawn by then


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


def fragile_text(analysis: Analysis, vehicle: str) -> str:
    """One line when the gains are fragile on the vehicle: the sampled closed loop unstable (its
    growth rate), else the loop with the smallest disk margin when that is below DISK_WARN (the
    gain and phase variations it tolerates at once). "" when nothing is."""
    if not analysis.stable:
        what = f"the closed loop is unstable (it grows at {analysis.pole_re_per_s:+.2g} 1/s as sampled)"
        return f"⚠ on {vehicle}: {what} — these gains will not fly this vehicle"
    k = analysis.worst_loop
    m = analysis.loops.get(k) if k else None
    if m is None or not math.isfinite(m.disk_margin) or m.disk_margin >= DISK_WARN:
        return ""
    what = (f"{k} disk margin {m.disk_margin:.2f} (&lt; {DISK_WARN:g}: it tolerates ±{m.disk_gm_db:.1f} dB, "
            f"±{m.disk_pm_deg:.0f}° at once)")
    return f"⚠ on {vehicle}: {what} — these gains are fragile on this vehicle"


def bode_grid(analysis: Analysis, loop: str, points: int = BODE_POINTS) -> np.ndarray:
    """Frequencies [rad/s] of the Bode plot: 1e-2 … 1e4 rad/s, wider when the crossover is high; a
    discrete loop's (the firmware PID's) up to its Nyquist frequency."""
    m = analysis.loops[loop]
    if loop in analysis.w_max:
        return np.logspace(math.log10(W_MIN_RPS), math.log10(analysis.w_max[loop]), points)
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
            self.mc_status = gui.add_markdown("", visible=False)  # the margins' job, while it waits or runs
            self.loop = gui.add_dropdown("Loop", PD_LOOPS, initial_value="z",
                                         hint="the loop of the Bode plot (where it is broken: see the docs)")
            empty = (np.array([W_MIN_RPS, 1e4]),) + (np.zeros(2),) * 2
            w = {"label": "ω [rad/s]"}
            x = decade_axis(empty[0])
            self.magnitude = gui.add_uplot(
                empty, (w, _series("|L|", _C[0]), _series("0 dB", _C[2], dash=True, width=1.0)),
                title="Bode magnitude [dB]", scales=_LOG_X, axes=(x, y_axis("|L| [dB]", **_GRID)), height=height,
                padding=PADDING, cursor=_NO_ZOOM)
            self.phase = gui.add_uplot(
                (empty[0],) + (np.zeros(2),) * 3,
                (w, _series("∠L", _C[0]), _series("∠L no delay", _C[0], dash=True, width=1.0),
                 _series("−180°", _C[1], dash=True, width=1.0)),
                title="Bode phase [deg]", scales=_LOG_X, axes=(x, y_axis("∠L [deg]", **_GRID)), height=height,
                padding=PADDING, cursor=_NO_ZOOM)
            points = {"show": True, "size": 8, "width": 1, "stroke": _C[1], "fill": _C[1]}
            self.poles = gui.add_uplot(
                (np.zeros(2), np.zeros(2)),
                ({"label": "Re [1/s]"}, {"label": "poles", "stroke": "rgba(0,0,0,0)", "width": 1, "points": points}),
                title="Closed-loop poles (delay free; asinh axes)", scales=_pole_scales(np.zeros(1), np.zeros(1)),
                axes=(x_axis("Re [1/s]", **_GRID), y_axis("Im [1/s]", **_GRID)), height=height, padding=PADDING,
                cursor=_NO_ZOOM)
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
        title = ("Closed-loop poles (delay free; asinh axes)" if analysis.A_cl is not None
                 else "Closed-loop poles (as sampled, s = ln z/T; asinh axes)")  # a discrete law's
        if self.poles.title != title:
            self.poles.title = title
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
        x = decade_axis(w)
        if self.magnitude.axes[0] != x:  # a wider grid (a high crossover): more decades
            self.magnitude.axes = (x, self.magnitude.axes[1])
            self.phase.axes = (x, self.phase.axes[1])
        self.magnitude.title = f"Bode magnitude [dB]: {name} (ωc {_num(m.wc_rps, 1.0, '.4g')} rad/s)"
        self.magnitude.data = (w, _finite(mag), np.zeros(len(w)))
        self.phase.title = f"Bode phase [deg]: {name} (PM {_num(m.pm_deg)}°, GM {_num(m.gm_db)} dB)"
        self.phase.scales = {**_LOG_X, "y": {"auto": False, "range": [lo - pad, hi + pad]}}
        self.phase.data = (w, ph, ph0, np.full(len(w), -180.0))


class AnalysisFolder(AnalysisPanel):
    """The Analysis folder of a tab (module docstring): it draws with the tab's `lock` held and
    inside `client.atomic()`; shown() is the drawn run (None: none), closed() whether the tab is
    gone; the margins job goes to `jobs` (the tab's share of the scheduler)."""

    def __init__(self, gui, *, jobs: TabJobs, client, lock: threading.RLock,
                 shown: Callable[[], quadsim.Result | None], closed: Callable[[], bool], order: float | None = None,
                 name: str = "quadsim-analysis",
                 on_analysis: Callable[[quadsim.Scenario, Analysis | None], None] | None = None):
        super().__init__(gui, order=order, expand_by_default=False)
        self._jobs, self._client, self._lock, self._shown, self._closed = jobs, client, lock, shown, closed
        self._on_analysis = on_analysis
        self._stop = threading.Event()
        self._memo: collections.OrderedDict = collections.OrderedDict()  # depends_on key → Analysis, newest last
        self._margins: tuple | None = None  # (depends_on key, ErrorMargins) last computed
        self.margins_job: Job | None = None
        self.latencies_s: collections.deque[float] = collections.deque(maxlen=2000)  # run → analysis drawn
        self.worker = Worker(self._apply, compute=self._analyze_settled, name=name)
        self.mc_on.on_update(lambda _e: self.reanalyze())

    def follow(self, result: quadsim.Result, t_event: float) -> None:
        """A run was drawn: analyse its scenario (t_event: the GUI event it answers)."""
        self.worker.submit(result.scenario, t_event=t_event)

    def show_no_run(self) -> None:
        """The controls describe no valid run (the tab's lock held)."""
        self._drop_margins()
        self.show_error("No analysis: the controls describe no valid run.")

    def reanalyze(self) -> None:
        """The analysis of the drawn run again (the Monte-Carlo margins were switched)."""
        shown = self._shown()
        if shown is not None:
            self.worker.submit(shown.scenario, t_event=time.time())

    def close(self) -> None:
        self._stop.set()
        self.worker.close()
        self._drop_margins()

    # ---- the worker (its thread) -----------------------------------------------------------------

    def _analyze_settled(self, scenario: quadsim.Scenario) -> Analysis | None:
        """analyze(scenario) once its run has stayed drawn ANALYSIS_SETTLE_S (during a drag most runs
        are replaced sooner: their analyses would only compete with the next run for the CPU);
        None if it was replaced."""
        if self._stop.wait(ANALYSIS_SETTLE_S):
            return None
        shown = self._shown()
        if shown is None or shown.scenario != scenario:
            return None
        a = self.cached(scenario)
        if a is None:
            a = analyze(scenario)
            key = depends_on(scenario)
            self._memo[key] = a
            while len(self._memo) > MEMO_SIZE:
                self._memo.popitem(last=False)
        return a

    def cached(self, scenario: quadsim.Scenario) -> Analysis | None:
        """The analysis of `scenario` if one was computed (and is still kept), else None."""
        try:
            key = depends_on(scenario)
            a = self._memo.get(key)
        except (TypeError, AttributeError):  # unhashable: never cached
            return None
        if a is not None:
            try:
                self._memo.move_to_end(key)
            except KeyError:  # dropped meanwhile by the worker thread
                pass
        return a

    def _apply(self, request: Request, analysis: Analysis | None, error: str | None) -> None:
        """The linear analysis of a drawn run's scenario: shown only if that run is still drawn."""
        with self._lock:
            shown = self._shown()
            if (self._closed() or (analysis is None and error is None) or shown is None
                    or shown.scenario != request.scenario):
                return
            with self._client.atomic():
                if error is not None:
                    self._drop_margins()
                    self.show_error(error)
                else:
                    self.show(analysis)
                    self._follow_margins(request.scenario)
                if self._on_analysis is not None:
                    self._on_analysis(request.scenario, analysis)
            self._client.flush()
            self.latencies_s.append(time.time() - request.t_event)

    # ---- the margins over random plants (a job) ----------------------------------------------------

    def _follow_margins(self, scenario: quadsim.Scenario) -> None:
        """Show the margins of `scenario` over random plants if they are asked for: the last ones if
        they still apply, else a job computes them (lock held)."""
        if not self.mc_on.value:
            self._drop_margins()
            return
        key = depends_on(scenario)
        if self._margins is not None and self._margins[0] == key:
            self._drop_margins(keep_table=True)
            self.show_under_errors(self._margins[1])
            return
        self.show_under_errors(None)
        self._margins_status(f"Margins over {MC_PLANTS} random plants: computing…")
        job = Job(lambda job: margins_under_errors(scenario, n=MC_PLANTS), name="margins",
                  on_update=self._margins_update, on_done=lambda job: self._margins_done(job, key))
        self.margins_job = self._jobs.submit(job, replace=self.margins_job)

    def _drop_margins(self, *, keep_table: bool = False) -> None:
        if self.margins_job is not None:
            self.margins_job.cancel()
            self.margins_job = None
        self._margins_status("")
        if not keep_table:
            self.show_under_errors(None)

    def _margins_status(self, text: str) -> None:
        if self.mc_status.content != text:
            self.mc_status.content = text
        self.mc_status.visible = bool(text)

    def _margins_update(self, job: Job) -> None:
        with self._lock:
            if job is self.margins_job and not self._closed():
                what = job.queue_text() if job.state == QUEUED else "computing…"
                self._margins_status(f"Margins over {MC_PLANTS} random plants: {what}")

    def _margins_done(self, job: Job, key) -> None:
        with self._lock:
            if self._closed() or job is not self.margins_job:
                return
            self.margins_job = None
            shown = self._shown()
            if job.state == FAILED:
                self._margins_status(f"Margins over {MC_PLANTS} random plants failed: {job.error}")
                return
            self._margins_status("")
            if job.result is None or shown is None or depends_on(shown.scenario) != key or not self.mc_on.value:
                return
            self._margins = (key, job.result)
            with self._client.atomic():
                self.show_under_errors(job.result)
            self._client.flush()
