"""One browser tab: its panel, scene, plots, runner and playback thread (docs/architecture.md §4).

Created in `server.on_client_connect`, closed in `on_client_disconnect`. Every GUI and scene element
is added through `client.gui` / `client.scene`, so two tabs never share (or fight over) a widget.

Data flow of a change: a widget callback reads the panel into a Scenario (`Panel.scenario`) and
hands it to the runner; the runner's worker simulates and calls `_apply`, which updates scene,
plots and readout inside `client.atomic()` and flushes.

What is drawn is always the run the controls describe. A diverged run is drawn up to the
divergence, marked, with the last good run as the ghost. Controls that describe no valid run (a
ValueError) draw no run: the error is named, the last run stays only as the grey ghost and the
plots are cleared. A value the input guard refuses never reaches the controls, so the run on screen
still matches them.

The ghost ("previous") is the last non-diverged run that stayed on screen for at least
`ghost_settle_s` (while a slider is dragged it keeps showing the run from before the drag), drawn
only when it flew the same trajectory; otherwise the readout names its trajectory.

The lab:

- Waypoints: for the minimum-snap trajectory one 3D translation handle per waypoint
  (`SceneView.show_waypoints`, redrawn on the panel's `on_shape`). Releasing a handle reads every
  handle and hands the points to `Panel.set_waypoints`, then reruns (latest-wins, as any change). A
  drag the controls cannot fly (two waypoints on top of each other, beyond the app's limits) is
  refused: named in the error line, the handles go back to the last valid points and the run on
  screen stays theirs. The knots of the drawn target are marked. "Save gains" writes the
  minimum-snap trajectory into the file; "Load" shows a file's [trajectory] table.
- Compare controllers: "Pin current run" keeps a run (labelled, drawn in its own colour, a series
  of the overlay error plot); "Fly all controllers" flies the controls' scenario with every
  registered controller (`Panel.gains_of`) on a third latest-wins worker and shows each in its
  colour, the overlaid error norms and `Comparison.markdown()`. It is only drawn while the controls
  still describe it: any change marks it stale (table kept, marked; paths and series removed), and
  a comparison that was overtaken by a change while flying is not shown.
- Analysis: after each drawn run a fourth latest-wins worker computes `quadsim.analysis.analyze`
  of its scenario (never delaying the run; once the run has stayed drawn ANALYSIS_SETTLE_S, so a
  drag does not analyse every intermediate run); `AnalysisPanel` shows it if that run is still the
  drawn one. A step test's metrics (`step_response`) are in the readout.

Locks: the session `_lock` is innermost. Panel methods are never called while it is held (the
panel runs our callbacks, e.g. `aim_camera`, with its own lock held).
"""

from __future__ import annotations

import collections
import html
import logging
import threading
import time
from pathlib import Path

import numpy as np

import quadsim
from app.analysis import MC_PLANTS, AnalysisPanel
from app.export import ExportResult, export_run, gains_text, new_export_dir, png_bytes
from app.guard import install_guard
from app.keys import KEYBOARD_FIX_HTML
from app.panel import Panel
from app.plots import (
    HEIGHT_PX,
    LARGE_HEIGHT_PX,
    OverlayPlot,
    Plots,
    course_name,
    readout_markdown,
    same_course,
)
from app.robustness import (
    BIG_RUNS,
    DEFAULT_RUNS,
    MAX_RUNS,
    BigRun,
    Bundle,
    fly_bundle,
    histogram_series,
    summary_markdown,
)
from app.runner import Job, Runner
from app.scene import SPIN_VISUAL_SCALE, SceneView, bbox_camera, framing_points, load_assets
from app.tuning import TunePanel
from app.viser_internals import connection_closed, widget_id
from quadsim.analysis import analyze, depends_on, margins_under_errors
from quadsim.files import gains_file_from_toml, scenario_from_json
from quadsim.model.controllers import REGISTRY, label_of
from quadsim.simulation.metrics import step_response
from quadsim.studies.compare import Comparison
from quadsim.studies.compare import scenarios as compare_scenarios

log = logging.getLogger(__name__)

PLAYBACK_FPS = 30.0
END_HOLD_S = 1.0  # playback pauses this long (simulated time) on the last frame before looping
CURSOR_EVERY = 15  # playback frames per plot time-cursor update (2 Hz: each one resends the plot data)
EXPORT_SIZE_PX = (1920, 1080)  # scene.png (width, height), whatever the browser's canvas size
LEGEND_MD = ("<small><b>3D view:</b> <span style='color:#285adc'>■</span> target · path colour = tracking "
             "error, <span style='color:#2ca02c'>green</span> 0 → <span style='color:#d62728'>red</span> "
             "≥ 20 cm · <span style='color:#999'>■</span> grey: previous run (same trajectory) · "
             "<span style='color:#285adc'>●</span> the reference now · <span style='color:#c80000'>●</span> "
             "where a run diverged · <span style='color:#141e78'>●</span> minimum-snap knots (drag the numbered "
             "handles to move the waypoints). Plots: drag to zoom (all follow), double-click to reset.</small>")
WAYPOINTS_TRAJECTORY = "minsnap"  # the trajectory whose waypoints have 3D handles (Panel.waypoints)
WAYPOINT_DECIMALS = 4  # a dragged waypoint is kept to 0.1 mm
MAX_PINS = 4
COMPARE_COLORS = ("#ff7f0e", "#9467bd", "#17becf", "#bcbd22", "#8c564b")  # per controller, registry order
PIN_COLORS = ("#111111", "#e377c2", "#7f7f7f", "#a05a2c")
CURRENT_COLOR = "#2ca02c"  # the drawn run, in the overlay plot beside pinned runs
OVERLAY_TITLE = "Tracking error ‖p − p_des‖ [mm]: compared and pinned runs"
ANALYSIS_SETTLE_S = 0.08  # the analysis of a drawn run waits this long; skipped if another run is drawn by then


def _error_markdown(text: str, note: str = "") -> str:
    """The error line: text (several lines become a list) and an optional note."""
    note = f"<br/><small>{html.escape(note)}</small>" if note else ""
    body = "<br/>".join(html.escape(line) for line in str(text).splitlines())
    return f'<span style="color:#c62828"><b>Error:</b> {body}</span>{note}'


TUNE_COLOR = "#e377c2"  # the auto-tuner's best-so-far path


def controller_color(name: str) -> str:
    """The comparison colour of a registered controller (by registry order)."""
    names = list(REGISTRY)
    return COMPARE_COLORS[(names.index(name) if name in names else len(names)) % len(COMPARE_COLORS)]


def fly_plan(request: tuple) -> tuple:
    """(((name, scenario), …), known Result or None) → ((name, Result), …): the comparison's runs,
    one after the other; a scenario equal to the known (drawn) run's is not flown again."""
    plan, known = request
    return tuple((name, known if known is not None and known.scenario == sc else quadsim.simulate(sc))
                 for name, sc in plan)


def _swatch(color: str, label: str) -> str:
    return f"<span style='color:{color}'>■</span> {html.escape(label)}"


def _no_run_markdown(last: quadsim.Result | None) -> str:
    grey = ""
    if last is not None:
        sc = last.scenario
        grey = (f" Grey in the 3D view: the last run ({label_of(sc.gains.name)}, "
                f"{html.escape(course_name(last))}), for comparison.")
    return f"**No run**: the controls describe no valid flight (see the error below).{grey}"


class Session:
    def __init__(self, client, *, exports_root: Path | str = "exports", simulate=quadsim.simulate,
                 vehicle_scale: float = 4.0, ghost_settle_s: float = 0.8, render_timeout_s: float = 10.0,
                 playback: bool = True, plots_panel: bool = True):
        self.client = client
        self.exports_root = Path(exports_root)
        self.ghost_settle_s = ghost_settle_s
        self.render_timeout_s = render_timeout_s
        self._lock = threading.RLock()  # serialises scene/GUI writes (runner vs playback vs callbacks)
        self._submit_lock = threading.Lock()  # one panel read + submit at a time (request_run)
        self._closed = threading.Event()
        self.shown: quadsim.Result | None = None  # the drawn run (the controls' run; may have diverged)
        self.previous: quadsim.Result | None = None  # ghost: the last good run that settled on screen
        self.drawn_ghost: quadsim.Result | None = None  # the ghost actually drawn (same trajectory), exported
        self.last_good: quadsim.Result | None = None  # the newest run that did not diverge
        self.error: str | None = None
        self.last_job: Job | None = None
        self.last_export: ExportResult | None = None
        self.latencies_s: collections.deque[float] = collections.deque(maxlen=2000)
        self.mc_latencies_s: collections.deque[float] = collections.deque(maxlen=2000)  # event → bundle drawn
        self._error_seq = 0  # a shown non-run error stays until a run submitted after it is applied
        self._shown_since = 0.0
        self._t = 0.0
        self._playing = True
        self._frame = 0
        self._player: threading.Thread | None = None

        # Runner first: a widget callback may fire as soon as the widget exists. If building the
        # tab fails after that, the runner (and a playback thread) must not outlive the session.
        self.runner = Runner(self._apply, simulate=simulate, name=f"quadsim-runner-{client.client_id}")
        # Monte-Carlo bundles: a second latest-wins worker, fed after each nominal result
        self.mc_runner = Runner(self._apply_mc, simulate=lambda req: fly_bundle(*req),
                                name=f"quadsim-mc-{client.client_id}")
        self.bundle: Bundle | None = None  # the Monte-Carlo runs on screen (of the drawn scenario)
        # Compare controllers: a third latest-wins worker; analysis: a fourth (after each drawn run)
        cid = client.client_id
        self.compare_runner = Runner(self._apply_compare, simulate=fly_plan, name=f"quadsim-compare-{cid}")
        self._analysis_memo = None  # (depends_on key, Analysis, margins over random plants) last computed
        self.analysis_runner = Runner(self._apply_analysis, simulate=self._analyze_settled,
                                      name=f"quadsim-analysis-{cid}")
        self.comparison: Comparison | None = None  # the controllers' runs on screen (or marked stale)
        self.compare_stale = False  # the controls changed since `comparison` was requested
        self._compare_plan: dict | None = None  # controller → scenario of the requested / shown comparison
        self._compare_seq = 0  # the compare_runner job whose result may be shown (0: none)
        self.pins: list[tuple[str, str, quadsim.Result]] = []  # (label, colour, run), oldest first
        self._n_pins = 0
        self.compare_latencies_s: collections.deque[float] = collections.deque(maxlen=200)
        self.analysis_latencies_s: collections.deque[float] = collections.deque(maxlen=2000)  # run → analysis
        self._shape_lock = threading.Lock()  # one read of the waypoints + redraw of their handles at a time
        self._waypoint_lock = threading.Lock()  # one drag release committed at a time
        self.big_run: BigRun | None = None
        self.big_result: quadsim.MonteCarloResult | None = None  # the last finished 1000-run job
        try:
            self._limits: dict[str, tuple] = {}  # the panel's app limits, read by the guard per message
            install_guard(client, self._rejected, self._limits)
            self._build(client, vehicle_scale=vehicle_scale, playback=playback, plots_panel=plots_panel)
        except BaseException:
            self.close()
            raise

    def _build(self, client, *, vehicle_scale: float, playback: bool, plots_panel: bool) -> None:
        """Widgets, scene, callbacks, the first run and the playback thread."""
        gui, scene = client.gui, client.scene
        with client.atomic():
            gui.set_panel_label("quadsim · gain tuning")
            gui.main_panel.dock_right()
            gui.add_html(KEYBOARD_FIX_HTML)
            with gui.add_folder("Result", order=0):
                self.readout = gui.add_markdown(readout_markdown(None, None))
                self.mc_md = gui.add_markdown("", visible=False)  # the Monte-Carlo summary, beside the MSE
                self.error_md = gui.add_markdown("", visible=False)
            self.compare_folder = gui.add_folder("Compare controllers", order=12.5, expand_by_default=False)
            with self.compare_folder:
                self.pin_button = gui.add_button("Pin current run", icon="pin",
                                                 hint=f"keep the drawn run on screen (its own colour, labelled; "
                                                      f"up to {MAX_PINS}) to compare later runs with it")
                self.fly_all_button = gui.add_button(
                    "Fly all controllers", hint="fly the scenario of the controls with every controller ("
                    + ", ".join(label_of(n) for n in REGISTRY) + "), each with the gains its folder holds")
                self.compare_clear = gui.add_button("Clear", hint="remove pinned and compared runs")
                self.compare_md = gui.add_markdown("", visible=False)
            self.overlay = OverlayPlot(gui, self.compare_folder, title=OVERLAY_TITLE)
            with gui.add_folder("Robustness", order=13, expand_by_default=False):
                self.mc_on = gui.add_checkbox("Monte-Carlo runs", True,
                                              hint="fly the scenario N more times under its random disturbance "
                                                   "(turbulence, noise) after each change")
                self.mc_runs = gui.add_number("Runs N", DEFAULT_RUNS, step=1,
                                              hint=f"2 … {MAX_RUNS}; each run its own random stream")
                self._mc_limits = {widget_id(self.mc_runs): (2, MAX_RUNS)}
                self.big_button = gui.add_button(f"Run {BIG_RUNS}", hint=f"{BIG_RUNS} runs, metrics only: "
                                                 "histogram and statistics")
                self.big_progress = gui.add_progress_bar(0.0, visible=False, animated=True)
                self.big_cancel = gui.add_button("Cancel", visible=False, color="red")
                self.big_md = gui.add_markdown("", visible=False)
                self.mc_hist = gui.add_uplot(
                    (np.zeros(2), np.zeros(2)), ({"label": "MSE [m²]"}, {"label": "runs", "stroke": "#1f77b4",
                                                                         "fill": "rgba(31,119,180,0.25)"}),
                    title="MSE histogram of the Monte-Carlo runs", scales={"x": {"time": False, "auto": True}},
                    height=150, visible=False)
            with gui.add_folder("Playback", order=15):
                self.play_button = gui.add_button("Pause", icon="player-pause")
                self.time_slider = gui.add_slider("Time [s]", 0.0, 1.0, 0.01, 0.0)
                self.speed = gui.add_slider("Speed ×", 0.25, 4.0, 0.25, 1.0)
                self.vehicle_scale = gui.add_slider("Vehicle size ×", 1.0, 10.0, 0.5, vehicle_scale,
                                                    hint="the 12 cm vehicle is drawn enlarged to be visible")
                self.view_note = gui.add_markdown(self._view_note(vehicle_scale))
                self.reset_view = gui.add_button("Reset camera view")
            self.panel = Panel(gui, on_change=self.request_run, order=10, on_reject=self._rejected,
                               on_shape=self._shape_changed)
            self.analysis = AnalysisPanel(gui, order=14, expand_by_default=False)
            self.tuner = TunePanel(gui, scenario=self.panel.scenario, apply_gains=self._tuned, on_best=self._tune_best,
                                   order=13)
            self._limits.update(self.panel.limits)
            self._limits.update(self._mc_limits)
            with gui.add_folder("Gains file (TOML)", order=20):
                self.save_button = gui.add_button("Save gains", hint="download the gains as the TOML file "
                                                  "`quadsim run --gains` reads")
                self.load_button = gui.add_upload_button(
                    "Load gains or run", mime_type=".toml,.json,text/plain,application/toml,application/json",
                    hint="a gains TOML file, or an exported summary.json (the whole run: trajectory, "
                         "start/stop, gains)")
                self.file_md = gui.add_markdown("", visible=False)
            with gui.add_folder("Export", order=30):
                self.export_button = gui.add_button("Export run", hint="3D view PNG, plot PNGs, JSON summary, "
                                                    "CSV samples and gains → exports folder + zip download")
                self.export_md = gui.add_markdown(f"<small>writes into `{self.exports_root}/<timestamp>/`</small>")
            if plots_panel:
                self.plots_panel = gui.add_panel()
                with self.plots_panel.add_tab("Plots"):
                    self._plot_controls(gui)
                self.plots_panel.dock_left()
                wide = getattr(client.camera, "image_width", 0) >= 1500
                self.plots_panel.set_width(380 if wide else 330)
            else:
                self.plots_panel = None
                with gui.add_folder("Plots", order=5):
                    self._plot_controls(gui)
            self.scene = SceneView(scene, assets=load_assets(), vehicle_scale=vehicle_scale)

        self.large_plots.on_update(self._plots_resized)
        self.mc_on.on_update(lambda _e: self._mc_settings_changed())
        self.mc_runs.on_update(lambda _e: self._mc_settings_changed())
        self.big_button.on_click(lambda _e: self._start_big_run())
        self.big_cancel.on_click(lambda _e: self._cancel_big_run())
        self.play_button.on_click(self._toggle_play)
        self.time_slider.on_update(self._scrubbed)
        self.vehicle_scale.on_update(self._rescaled)
        self.reset_view.on_click(lambda _e: self.aim_camera())
        self.save_button.on_click(self._save_gains)
        self.load_button.on_upload(self._load_gains)
        self.export_button.on_click(self._export)
        self.pin_button.on_click(lambda _e: self.pin_current())
        self.analysis.mc_on.on_update(lambda _e: self._reanalyze())
        self.fly_all_button.on_click(lambda _e: self.fly_all())
        self.compare_clear.on_click(lambda _e: self.clear_comparison())
        self.panel.trajectory.on_update(lambda _e: self.aim_camera())

        self.aim_camera()
        self._shape_changed()
        self.request_run()
        if playback:
            self._player = threading.Thread(target=self._play_loop, name=f"quadsim-playback-{client.client_id}",
                                            daemon=True)
            self._player.start()

    def _plot_controls(self, gui) -> None:
        self.legend_md = gui.add_markdown(LEGEND_MD)
        self.large_plots = gui.add_checkbox("Large plots", False, hint="taller plots and a wider plot panel")
        self.envelope = gui.add_uplot(
            (np.zeros(2),) * 5,
            ({"label": "t [s]"}, {"label": "nominal", "stroke": "#d62728", "width": 1.5},
             {"label": "MC median", "stroke": "#1f77b4", "width": 1.2},
             {"label": "p5", "stroke": "rgba(31,119,180,0.4)", "width": 0.5},
             {"label": "p95", "stroke": "rgba(31,119,180,0.4)", "width": 0.5}),
            bands=({"series": (4, 3), "fill": "rgba(31,119,180,0.15)"},),
            title="Tracking error ‖p − p_des‖ [mm]: nominal, Monte-Carlo median and p5–p95",
            scales={"x": {"time": False, "auto": True}}, cursor={"sync": {"key": "quadsim-time"}},
            axes=({"label": "t [s]"}, {"label": "mm", "size": 56}), height=HEIGHT_PX, visible=False)
        self.plots = Plots(gui)

    def _plots_resized(self, _e=None) -> None:
        large = bool(self.large_plots.value)
        with self._lock:
            self.plots.set_height(LARGE_HEIGHT_PX if large else HEIGHT_PX)
            self.overlay.set_height(LARGE_HEIGHT_PX if large else HEIGHT_PX)
            if self.plots_panel is not None:
                self.plots_panel.set_width(620 if large else 380)

    # ---- lifecycle -------------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """True once closed, or once the tab's connection is gone (viser closes the connection a
        moment before on_client_disconnect runs; writes in between would only pile up)."""
        if self._closed.is_set():
            return True
        gone = connection_closed(self.client)
        if gone:
            self._closed.set()
        return gone

    def close(self) -> None:
        """Stop the runners and the playback thread (the client is gone: nothing is removed)."""
        self._closed.set()
        self.runner.close()
        self.mc_runner.close()
        self.compare_runner.close()
        self.analysis_runner.close()
        tuner = getattr(self, "tuner", None)  # absent when building the GUI failed
        if tuner is not None:
            tuner.close()
        if self.big_run is not None:
            self.big_run.cancel()
        if self._player is not None and self._player is not threading.current_thread():
            self._player.join(timeout=2.0)

    # ---- auto-tune -------------------------------------------------------------------------------

    def _tune_best(self, result: quadsim.Result, _tr) -> None:
        """The auto-tuner's best-so-far flight (tuning thread): its path, in the tuner's colour."""
        with self._lock:
            if self.closed:
                return
            self.scene.show_runs("autotune", [("best so far", TUNE_COLOR, result)])

    def _tuned(self, gains) -> None:
        """The tuner's result (or an undo): the sliders take it, one rerun; the live path goes."""
        with self._lock:
            if not self.closed:
                self.scene.show_runs("autotune", [])
        self.panel.set_gains(gains)

    # ---- simulation ------------------------------------------------------------------------------

    def request_run(self) -> int:
        """Read the panel and hand the scenario (or the reason it is invalid) to the runner. Reading
        and submitting happen under one lock: callbacks on viser's thread pool can overlap, and a
        read that was overtaken must not be submitted last (latest-wins would keep a stale run)."""
        t_event = time.time()
        with self._submit_lock:
            try:
                self.panel.refresh_labels()
                scenario = self.panel.scenario()
            except ValueError as exc:
                self._controls_changed(None)
                return self.runner.submit(error=str(exc), t_event=t_event)
            except Exception as exc:  # a bug in the panel must not take the tab down
                log.exception("reading the panel failed")
                self._controls_changed(None)
                return self.runner.submit(error=f"internal error: {type(exc).__name__}: {exc}", t_event=t_event)
            self._controls_changed(scenario)
            return self.runner.submit(scenario, t_event=t_event)

    def _apply(self, job: Job, result: quadsim.Result | None, error: str | None) -> None:
        with self._lock:
            if self.closed:
                return
            with self.client.atomic():
                if error is not None:
                    self._apply_no_run(error)
                else:
                    self._apply_run(result, job)
            self.client.flush()
            self.last_job = job
            self.latencies_s.append(time.time() - job.t_event)

    def _apply_no_run(self, error: str) -> None:
        """The controls describe no valid run: say why, draw none (the last one only as the ghost)."""
        self.error = error
        last = self.shown or self.last_good
        self.error_md.content = _error_markdown(error, "Fix the field to fly again.")
        self.error_md.visible = True
        self.readout.content = _no_run_markdown(last)
        self.scene.show_no_run(last)
        self._show_mc(None, "")
        self._cancel_big_run()
        self.drawn_ghost = last
        self.plots.clear()
        if self.shown is not None:
            self.previous = self.shown if self.shown.status != "diverged" else self.previous
        self.shown = None
        self.analysis.show_error("No analysis: the controls describe no valid run.")
        self._draw_overlay()

    def _apply_run(self, result: quadsim.Result, job: Job) -> None:
        """Draw `result`, the run of the current controls, diverged or not."""
        if job.seq > self._error_seq:
            self.error = None
            self.error_md.visible = False
        now = time.monotonic()
        if (self.shown is not None and self.shown.status != "diverged"
                and (self.previous is None or now - self._shown_since >= self.ghost_settle_s)):
            self.previous = self.shown
        diverged = result.status == "diverged"
        ghost = self.last_good if diverged else self.previous
        self.shown, self._shown_since = result, now
        if not diverged:
            self.last_good = result
        drawn_ghost = ghost if ghost is not None and same_course(ghost, result) else None
        self.drawn_ghost = drawn_ghost
        self.scene.show_result(result, drawn_ghost)
        t_end = float(result.t_s[-1]) if len(result.t_s) else 0.0
        self._t = min(self._t, t_end)
        self.plots.update(result, self._t)
        self.readout.content = readout_markdown(result, ghost, step=self._step_metrics(result))
        self.time_slider.max = max(t_end, 0.01)
        self.time_slider.value = round(self._t, 2)
        self.scene.set_pose(result, self._t)
        self._draw_overlay()
        self._request_mc(result, job.t_event)
        self.analysis_runner.submit(result.scenario, t_event=job.t_event)

    @staticmethod
    def _step_metrics(result: quadsim.Result) -> dict | None:
        try:
            return step_response(result)
        except Exception:  # the readout must not fail over a metric
            log.exception("step metrics failed")
            return None

    # ---- analysis --------------------------------------------------------------------------------

    def _analyze_settled(self, scenario: quadsim.Scenario):
        """analyze(scenario) once its run has stayed drawn ANALYSIS_SETTLE_S (during a drag most runs
        are replaced sooner: their analyses would only compete with the next run for the CPU);
        None if it was replaced."""
        if self._closed.wait(ANALYSIS_SETTLE_S):
            return None
        shown = self.shown
        if shown is None or shown.scenario != scenario:
            return None
        key = depends_on(scenario)
        memo = self._analysis_memo  # (key, analysis, margins over random plants or None)
        a, em = (memo[1], memo[2]) if memo is not None and memo[0] == key else (analyze(scenario), None)
        want_mc = bool(self.analysis.mc_on.value)
        if want_mc and em is None:
            em = margins_under_errors(scenario, n=MC_PLANTS)
        self._analysis_memo = (key, a, em)
        return a, em if want_mc else None

    def _reanalyze(self) -> None:
        """The analysis of the drawn run again (the Monte-Carlo margins were switched)."""
        shown = self.shown
        if shown is not None:
            self.analysis_runner.submit(shown.scenario, t_event=time.time())

    def _apply_analysis(self, job: Job, analysis, error: str | None) -> None:
        """The linear analysis of a drawn run's scenario: shown only if that run is still drawn."""
        with self._lock:
            if (self.closed or (analysis is None and error is None) or self.shown is None
                    or self.shown.scenario != job.scenario):
                return
            with self.client.atomic():
                if error is not None:
                    self.analysis.show_error(error)
                else:
                    self.analysis.show(analysis[0])
                    self.analysis.show_under_errors(analysis[1])
            self.client.flush()
            self.analysis_latencies_s.append(time.time() - job.t_event)

    # ---- minimum-snap waypoint handles ------------------------------------------------------------

    def _shape_changed(self, *, force: bool = False) -> None:
        """The panel's on_shape (the selected trajectory or the waypoints changed): one handle per
        waypoint for the minimum-snap trajectory, none otherwise."""
        if self.closed:
            return
        with self._shape_lock:
            try:
                pts = self.panel.waypoints() if self.panel.trajectory_name == WAYPOINTS_TRAJECTORY else None
            except Exception:  # a panel bug must not take the tab down
                log.exception("reading the waypoints failed")
                pts = None
            with self._lock:
                if self.closed:
                    return
                with self.client.atomic():
                    self.scene.show_waypoints(pts, self._waypoint_event, force=force)

    async def _waypoint_event(self, event) -> None:
        """A handle's drag phase (on viser's event loop, in order): a release commits the points on
        a thread of its own (the loop must not wait for the panel or the session lock)."""
        name = event.target.name
        if event.phase == "start":
            self.scene.dragging.add(name)
        elif event.phase == "end":
            self.scene.dragging.discard(name)
            threading.Thread(target=self.commit_waypoints, name=f"quadsim-waypoints-{self.client.client_id}",
                             daemon=True).start()

    def commit_waypoints(self) -> bool:
        """Read every handle into the panel's waypoints and rerun (True), or refuse points the
        controls cannot fly: the error line names why, the handles go back to the last valid
        points and the run on screen stays theirs (False)."""
        try:
            with self._waypoint_lock:
                if self.closed or self.panel.trajectory_name != WAYPOINTS_TRAJECTORY:
                    return False
                with self._lock:
                    pts = self.scene.waypoint_positions()
                old = self.panel.waypoints()
                pts = tuple(tuple(round(c, WAYPOINT_DECIMALS) + 0.0 for c in p) for p in pts)
                if len(pts) != len(old) or pts == old:
                    return False  # handles being rebuilt, or nothing moved
                try:
                    self.panel.trajectory_obj()
                    valid_before = True
                except ValueError:
                    valid_before = False  # another field is invalid already: the run names it
                changed = False
                try:
                    self.panel.set_waypoints(pts, notify=False)
                    changed = True
                    if valid_before:
                        self.panel.trajectory_obj()  # the minimum-snap path through them (and the app's limits)
                except ValueError as exc:
                    if changed:
                        self.panel.set_waypoints(old, notify=False)
                        self.request_run()  # a run read meanwhile must not stay on screen
                    self._show_error(f"waypoint drag refused: {exc}", "The handles went back to the last valid "
                                     "waypoints; the run on screen is theirs.")
                    self._shape_changed(force=True)
                    return False
                self.request_run()
                return True
        except Exception:  # nothing a drag does may take the tab down
            log.exception("committing the waypoints failed")
            return False

    # ---- compare controllers ---------------------------------------------------------------------

    def _controls_changed(self, scenario: quadsim.Scenario | None) -> None:
        """Every panel read (request_run): a comparison of another scenario becomes stale, and so
        does one whose other controllers' folders changed ("Fly all" flew their gains too). The
        panel is read before the session lock is taken (the lock order)."""
        plan = self._compare_plan
        if plan is None or self.compare_stale or self.closed:
            return
        stale = scenario is None or plan.get(scenario.gains.name) != scenario
        if not stale:
            try:
                stale = any(plan[name].gains != self.panel.gains_of(name) for name in plan)
            except ValueError:
                stale = True
        if not stale:
            return
        with self._lock:
            if self._compare_plan is plan and not self.compare_stale and not self.closed:
                self.compare_stale = True
                with self.client.atomic():
                    self._draw_lab()

    def fly_all(self) -> int:
        """Fly the controls' scenario with every registered controller (its folder's gains) on the
        compare worker; returns the job's seq (0 if the controls describe no valid run)."""
        t_event = time.time()
        with self._submit_lock:  # ordered with request_run's reads: a later change marks it stale
            try:
                sc = self.panel.scenario()
                plan = compare_scenarios(sc, gains={name: self.panel.gains_of(name) for name in REGISTRY})
            except ValueError as exc:
                with self._lock:
                    self.compare_md.content = f"Nothing to compare: {html.escape(str(exc))}"
                    self.compare_md.visible = True
                return 0
            with self._lock:
                self._compare_plan, self.compare_stale = plan, False
                self._compare_seq = self.compare_runner.submit((tuple(plan.items()), self.shown), t_event=t_event)
                self.compare_md.content = f"Flying {len(plan)} controllers…" + self._pins_markdown()
                self.compare_md.visible = True
                return self._compare_seq

    def _apply_compare(self, job: Job, runs: tuple | None, error: str | None) -> None:
        with self._lock:
            if self.closed or job.seq != self._compare_seq:
                return  # superseded (a newer request, or Clear)
            with self.client.atomic():
                if error is not None:
                    self.comparison = None
                    self._compare_plan = None
                    self.compare_md.content = f"Comparison failed: {html.escape(error)}" + self._pins_markdown()
                elif self.compare_stale:  # overtaken while flying: it no longer describes the controls
                    self.comparison = None
                    self._compare_plan = None
                    self.compare_stale = False
                    self._draw_lab()
                    self.compare_md.content = ("The controls changed while the controllers flew: not shown. Fly "
                                               "all controllers again." + self._pins_markdown())
                else:
                    self.comparison = Comparison(dict(runs))
                    self._draw_lab()
            self.client.flush()
            self.compare_latencies_s.append(time.time() - job.t_event)

    def pin_current(self) -> bool:
        """Keep the drawn run (labelled, its own colour): False if there is none."""
        with self._lock:
            shown = self.shown
        if shown is None:
            with self._lock:
                self.compare_md.content = "Nothing to pin: the controls describe no valid run." + self._pins_markdown()
                self.compare_md.visible = True
            return False
        name = shown.scenario.gains.name
        try:  # the preset the pinned gains are, if the panel still holds them
            preset = self.panel.preset_name(name) if self.panel.gains_of(name) == shown.scenario.gains else ""
        except ValueError:
            preset = ""
        with self._lock:
            self._n_pins += 1
            used = {c for _, c, _ in self.pins[-(MAX_PINS - 1):]}
            color = next((c for c in PIN_COLORS if c not in used), PIN_COLORS[0])
            label = f"pin {self._n_pins}: {label_of(name)}" + (f" {preset}" if preset else "")
            self.pins = [*self.pins, (label, color, shown)][-MAX_PINS:]
            with self.client.atomic():
                self._draw_lab()
        return True

    def clear_comparison(self) -> None:
        with self._lock:
            self.pins, self.comparison, self._compare_plan, self.compare_stale = [], None, None, False
            self._compare_seq = 0
            with self.client.atomic():
                self._draw_lab()

    @property
    def comparison_fresh(self) -> bool:
        """A comparison is drawn and still describes the controls."""
        return self.comparison is not None and not self.compare_stale

    def _draw_lab(self) -> None:
        """Compared and pinned runs: 3D paths, the overlay plot and the tables (lock held)."""
        fresh = self.comparison_fresh
        runs = self.comparison.results.items() if fresh else ()
        self.scene.show_runs("compare", [(n, controller_color(n), r) for n, r in runs])
        self.scene.show_runs("pins", list(self.pins))
        self._draw_overlay()
        parts = []
        if self.comparison is not None:
            c = self.comparison
            first = next(iter(c.results.values()))
            if self.compare_stale:
                head = ('<span style="color:#b26a00"><b>Stale</b></span>: the controls changed after this comparison '
                        "was flown; the table is of the scenario before the change (its paths are no longer drawn). "
                        "Fly all controllers again.")
            else:
                sc = first.scenario
                head = (f"**Controllers compared**: {html.escape(course_name(first))}, start {tuple(sc.start)} → "
                        f"goal {tuple(sc.stop)}")
            legend = " · ".join(_swatch(controller_color(n), label_of(n)) for n in c.results)
            parts += [head, "", legend, "", c.markdown()]
        self.compare_md.content = "\n".join(parts) + self._pins_markdown()
        self.compare_md.visible = bool(self.compare_md.content)

    def _pins_markdown(self) -> str:
        if not self.pins:
            return ""
        legend = " · ".join(_swatch(color, label) for label, color, _ in self.pins)
        other = [label for label, _, r in self.pins if self.shown is not None and not same_course(r, self.shown)]
        note = (f"<br/><small>Other trajectory than the drawn run: {html.escape(', '.join(other))}</small>"
                if other else "")
        table = Comparison({label: r for label, _, r in self.pins}).markdown()
        return f"\n\n**Pinned runs**\n\n{legend}{note}\n\n{table}"

    def _draw_overlay(self) -> None:
        """The overlay error plot: the compared controllers (while fresh) or the drawn run, and the
        pins (lock held)."""
        series = []
        if self.comparison_fresh:
            series = [(label_of(n), controller_color(n), r) for n, r in self.comparison.results.items()]
        elif self.pins and self.shown is not None:
            series = [(f"drawn run ({label_of(self.shown.scenario.gains.name)})", CURRENT_COLOR, self.shown)]
        series += [(label, color, r) for label, color, r in self.pins]
        if series or self.overlay.plot is not None:
            self.overlay.show(series, self._t)

    # ---- Monte-Carlo ----------------------------------------------------------------------------

    def _request_mc(self, result: quadsim.Result, t_event: float) -> None:
        """After a nominal result (lock held): fly its Monte-Carlo bundle, or say why not. t_event:
        the GUI event it answers (bundle latency is measured from it)."""
        sc = result.scenario
        if self.big_run is not None and self.big_run.scenario != sc:
            self._cancel_big_run()  # it describes another scenario now
        if self.big_result is not None and self.big_result.scenario != sc:
            self.big_result = None
            self.big_md.visible = False
        if not self.mc_on.value:
            self._show_mc(None, "")
            return
        if not sc.disturbance.random:
            self._show_mc(None, "<small>Monte-Carlo: the world is deterministic (no turbulence or noise), so every "
                                "run is the nominal one. Pick a disturbance to see the spread.</small>")
            return
        n = self.mc_runs.value
        if not float(n).is_integer():
            self._show_mc(None, f"<small>Monte-Carlo: Runs N must be a whole number, got {n:g}.</small>")
            return
        n = int(n)
        self.mc_md.content = f"<small>Monte-Carlo: flying {n} runs…</small>"
        self.mc_md.visible = True
        self.mc_runner.submit((sc, n), t_event=t_event)

    def _apply_mc(self, job, bundle: Bundle | None, error: str | None) -> None:
        with self._lock:
            if self.closed:
                return
            shown = self.shown
            if shown is None or job.scenario[0] != shown.scenario or not self.mc_on.value:
                return  # stale: the controls describe another run now
            with self.client.atomic():
                if error is not None:
                    self._show_mc(None, f"<small>Monte-Carlo failed: {html.escape(error)}</small>")
                else:
                    self._show_mc(bundle, summary_markdown(bundle.mc, shown.metrics.mse_m2))
            self.client.flush()
            self.mc_latencies_s.append(time.time() - job.t_event)

    def _show_mc(self, bundle: Bundle | None, text: str) -> None:
        """Draw a bundle (None: clear it) and the summary line (lock held)."""
        self.bundle = bundle
        self.mc_md.content = text
        self.mc_md.visible = bool(text)
        self.scene.show_bundle(bundle.results if bundle is not None else None)
        if bundle is None:
            self.envelope.visible = False
            if self.big_result is None:
                self.mc_hist.visible = False
            return
        t, med, p5, p95 = bundle.envelope()
        nominal = np.linalg.norm(self.shown.error_m, axis=1) if self.shown is not None else np.zeros(1)
        nom = nominal[np.minimum(np.round(t / bundle.scenario.config.sample_s).astype(int), len(nominal) - 1)]
        self.envelope.data = (t, 1e3 * nom, 1e3 * med, 1e3 * p5, 1e3 * p95)
        self.envelope.visible = True
        if self.big_result is None:
            self.mc_hist.data = histogram_series(bundle.mse_m2)
            self.mc_hist.visible = True

    def _mc_settings_changed(self) -> None:
        with self._lock:
            if self.shown is not None and not self.closed:
                self._request_mc(self.shown, time.time())

    def _start_big_run(self) -> None:
        with self._lock:
            if self.shown is None:
                self.big_md.content = "Nothing to fly: the controls describe no valid run."
                self.big_md.visible = True
                return
            self._cancel_big_run()
            self.big_progress.value = 0.0
            self.big_progress.visible = self.big_cancel.visible = True
            self.big_button.disabled = True
            self.big_md.content = f"Flying {BIG_RUNS} runs…"
            self.big_md.visible = True
            self.big_run = BigRun(self.shown.scenario, BIG_RUNS, self._big_progress, self._big_done).start()

    def _cancel_big_run(self) -> None:
        job = self.big_run
        if job is not None:
            job.cancel()

    def _big_progress(self, fraction: float) -> None:
        if not self.closed:
            self.big_progress.value = round(100.0 * fraction, 1)

    def _big_done(self, job: BigRun, mc: quadsim.MonteCarloResult | None, error: str | None) -> None:
        with self._lock:
            if self.closed or job is not self.big_run:
                return
            try:
                self.big_progress.visible = self.big_cancel.visible = False
                self.big_button.disabled = False
                if error is not None:
                    self.big_md.content = f"{BIG_RUNS}-run job {html.escape(error)}."
                    return
                self.big_result = mc
                nominal = self.shown.metrics.mse_m2 if self.shown is not None else float("nan")
                self.big_md.content = summary_markdown(mc, nominal)
                self.mc_hist.data = histogram_series(mc.mse_m2)
                self.mc_hist.visible = True
            finally:
                self.big_run = None  # last: whoever sees the job gone sees what it left on the panel

    # ---- playback --------------------------------------------------------------------------------

    def _play_loop(self) -> None:
        period = 1.0 / PLAYBACK_FPS
        next_t = time.monotonic()
        while not self._closed.wait(max(0.0, next_t - time.monotonic())):
            next_t += period
            now = time.monotonic()
            if next_t < now - period:
                next_t = now  # fell behind (e.g. GIL busy): skip frames, do not catch up
            try:
                self._step(period)
            except Exception:
                if self.closed:
                    return
                log.exception("playback step failed")

    def _step(self, period: float) -> None:
        with self._lock:
            r = self.shown
            if r is None or not self._playing or self.closed or not len(r.t_s):
                return
            dt = period * float(self.speed.value)
            t_end = float(r.t_s[-1])
            self._t += dt
            if self._t > t_end + END_HOLD_S:
                self._t = 0.0
            self._frame += 1
            t = min(self._t, t_end)
            with self.client.atomic():
                self.scene.set_pose(r, t, spin_dt_s=dt if self._t <= t_end else 0.0)
                if self._frame % 3 == 0:
                    self.time_slider.value = round(t, 2)
                if self._frame % CURSOR_EVERY == 0:
                    self.plots.set_cursor(t)
                    self.overlay.cursor(t)

    def _toggle_play(self, _e=None) -> None:
        with self._lock:
            self._set_playing(not self._playing)

    def _set_playing(self, playing: bool) -> None:
        self._playing = playing
        self.play_button.label = "Pause" if playing else "Play"
        self.play_button.icon = "player-pause" if playing else "player-play"

    def _scrubbed(self, event) -> None:
        if event.client is None:  # our own write from playback / apply
            return
        with self._lock:
            self._set_playing(False)
            self._t = float(self.time_slider.value)
            if self.shown is not None:
                self.scene.set_pose(self.shown, self._t)
                self.plots.set_cursor(self._t)
                self.overlay.cursor(self._t)

    def _rescaled(self, _e) -> None:
        with self._lock:
            s = float(self.vehicle_scale.value)
            self.scene.set_vehicle_scale(s)
            self.view_note.content = self._view_note(s)

    @staticmethod
    def _view_note(scale: float) -> str:
        arm_cm = 100.0 * quadsim.Vehicle().arm_length_m
        return (f"<small>Vehicle drawn {scale:g}× life size (real arm {arm_cm:.3g} cm). Propellers spin at "
                f"1/{round(1 / SPIN_VISUAL_SCALE)} of the rotor speed.</small>")

    def aim_camera(self) -> None:
        """Point the camera at the current trajectory, its start/stop points and the drawn run's
        path where it stays near them (a run that flew far off does not shrink the view)."""
        try:
            traj = self.panel.trajectory_obj()
            pts = traj.evaluate(np.linspace(0.0, traj.duration_s, 200)).pos_m
            try:
                sc = self.panel.scenario()
                pts = np.vstack([pts, sc.start, sc.stop])
            except ValueError:
                pass
            with self._lock:
                shown = self.shown
            flown = shown.pos_m if shown is not None and shown.scenario.trajectory == traj else None
            position, look_at = bbox_camera(framing_points(pts, flown))
        except ValueError:
            return
        cam = self.client.camera
        cam.up_direction = (0.0, 0.0, 1.0)
        cam.position = position
        cam.look_at = look_at

    # ---- files -----------------------------------------------------------------------------------

    def _show_error(self, text: str, note: str = "") -> None:
        """An error that is not a run's (a refused value, a file): it stays until a run requested
        after it is drawn (a run already on its way must not hide it)."""
        with self._lock:
            self.error = text
            self.error_md.content = _error_markdown(text, note)
            self.error_md.visible = True
            self._error_seq = self.runner.last_submitted_seq

    def _rejected(self, field: str, text: str) -> None:
        """A GUI value the guard refused: named in the error line; the widget and the result on
        screen stay as they were."""
        if self.closed:
            return
        self._show_error(f"{field}: {text}", "The control keeps its last valid value; the run on screen is "
                                              "still the one the controls describe.")

    def gains_file(self) -> tuple[str, str]:
        """(file name, TOML text) of "Save gains": the selected controller's gains and, for the
        minimum-snap trajectory, the trajectory (its waypoints) as the [trajectory] table."""
        gains = self.panel.gains()
        traj = self.panel.trajectory_obj() if self.panel.trajectory_name == WAYPOINTS_TRAJECTORY else None
        return f"quadsim_{gains.name}_gains.toml", gains_text(gains, traj)

    def _save_gains(self, _e=None) -> None:
        try:
            name, text = self.gains_file()
        except ValueError as exc:
            self._show_error(f"cannot save gains: {exc}")
            return
        self.client.send_file_download(name, text.encode("utf-8"), save_immediately=True)

    def _file_note(self, text: str) -> None:
        self.file_md.content = f'<small style="color:#2e7d32">{html.escape(text)}</small>'
        self.file_md.visible = True

    def _load_gains(self, event) -> None:
        """A gains TOML file or an exported run (summary.json): every error in it is listed."""
        f = event.target.value
        name = f.name or "file"
        try:
            try:
                text = f.content.decode("utf-8")
            except UnicodeDecodeError:
                raise ValueError("file: not UTF-8 text") from None
            if name.lower().endswith(".json") or text.lstrip().startswith("{"):
                scenario = scenario_from_json(text, source=name)
                self.panel.load_scenario(scenario, name)
                title = getattr(scenario.trajectory, "title", "") or scenario.trajectory.name
                what = (f"the run: {label_of(scenario.gains.name)}, {title}, "
                        f"start {tuple(scenario.start)} → goal {tuple(scenario.stop)}")
            else:
                gf = gains_file_from_toml(text)
                self.panel.load_gains(gf.gains, name, trajectory=gf.trajectory, disturbance=gf.disturbance)
                parts = [f"{label_of(gf.gains.name)} gains"]
                if gf.trajectory is not None:
                    parts.append(f"the {getattr(gf.trajectory, 'title', '') or gf.trajectory.name} trajectory")
                if gf.disturbance is not None:
                    parts.append("the world of its [disturbance] table")
                what = parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]
        except Exception as exc:  # ValueError naming the fields; anything else must not go unseen either
            if not isinstance(exc, ValueError):
                log.warning("loading %s failed: %s: %s", name, type(exc).__name__, exc)
            errors = getattr(exc, "errors", None) or [str(exc) if isinstance(exc, ValueError)
                                                       else f"{type(exc).__name__}: {exc}"]
            head = f"could not load {name}: " + (f"{len(errors)} errors" if len(errors) > 1 else errors[0])
            self._show_error("\n".join([head, *(f"• {e}" for e in errors)] if len(errors) > 1 else [head]))
            self.file_md.visible = False
            return
        self._file_note(f"Loaded {what} from {name}.")

    def _export(self, _e=None) -> ExportResult | None:
        with self._lock:
            result, previous = self.shown, self.drawn_ghost
        if result is None:
            self.export_md.content = "Nothing to export: the controls describe no valid run yet."
            return None
        self.export_button.disabled = True
        self.export_md.content = "Exporting…"
        try:
            warnings = []
            png = None
            try:
                w, h = EXPORT_SIZE_PX
                png = png_bytes(self.client.get_render(h, w, transport_format="png", timeout=self.render_timeout_s))
            except Exception as exc:
                warnings.append(f"3D view not captured ({type(exc).__name__}: {exc})")
            if png is not None and self.shown is not result:
                warnings.append("a newer run was drawn while the 3D view rendered: scene.png may show it, the "
                                "other files are the run that was on screen when Export was clicked")
            try:
                folder = new_export_dir(self.exports_root)
                res = export_run(result, folder, scene_png=png, previous=previous)
            except (OSError, ValueError) as exc:
                self.export_md.content = f"Export failed: {exc}"
                return None
            res.warnings[:0] = warnings
            self.client.send_file_download(f"quadsim_export_{folder.name}.zip", res.zip_bytes(),
                                           save_immediately=True)
            names = ", ".join(p.name for p in res.files)
            warn = "".join(f"\n\nWarning: {w}" for w in res.warnings)
            self.export_md.content = f"Saved to `{folder}`: {names}. Zip download offered.{warn}"
            self.last_export = res
            return res
        finally:
            self.export_button.disabled = False
