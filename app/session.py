"""One browser tab: the composition of its folders, scene and plots, its latest-wins worker and
the drawn run (docs/internals.md §4).

Created in `server.App` on client connect, closed on disconnect. Every GUI and scene element is
added through `client.gui` / `client.scene`, so two tabs never share (or fight over) a widget. The
folders are components: each builds its widgets into the gui it is handed, exposes what it reads
and reports through the callbacks it was built with; none of them imports this module.

- Panel (app/panel.py): the Controller, Trajectory and World folders → a Scenario.
- MonteCarloFolder (app/montecarlo.py), CompareFolder (app/compare.py), AnalysisFolder
  (app/analysis.py), TuneFolder (app/tune.py): background work as jobs on the server's scheduler
  (app/jobs.py; the tab's share is `jobs`, cancelled when the tab closes).
- CrazyfliesFolder (app/crazyflies.py): the drawn run flown on every identified vehicle, a job.
- PlaybackFolder (app/playback.py), FilesFolder (app/files.py), WaypointHandles (app/waypoints.py).

Below the MSE, the Result names gains that are fragile on the vehicle (`fragile_md`: a loop's
phase margin < 30°, gain margin < 6 dB or an unstable closed-loop pole, from the Analysis folder's
`analyze` of the drawn scenario, computed off the GUI thread and cached by what it reads); nothing
for a controller without a linear analysis.

Data flow of a change: a widget callback reads the panel into a Scenario (`request_run`) and hands
it to the worker (app/worker.py), which holds the scheduler's interactive gate while the run is
pending or in flight (every background job waits meanwhile); the worker simulates and calls
`_apply`, which updates scene, plots and readout inside `client.atomic()`, tells the folders that
follow the drawn run (Monte-Carlo, compare, analysis, playback) and flushes.

What is drawn is always the run the controls describe. A diverged run is drawn up to the
divergence, marked, with the last good run as the ghost. Controls that describe no valid run (a
ValueError) draw no run: the error is named, the last run stays only as the grey ghost and the
plots are cleared. A value the input guard refuses never reaches the controls, so the run on screen
still matches them.

Gestures and committed runs: a gesture is a run of changes of one control less than
`ghost_settle_s` apart (a slider drag: viser sends at most one value per 50 ms and nothing when the
pointer is released, so the end of a drag is the value staying still). The guard tells the tab when
each value arrives (`_input`), so a gesture is timed by the browser's messages, not by when a busy
callback pool got round to them; changes that come from no message (a waypoint handle dragged in
the 3D view, a load, a test writing a widget) are timed by their requests. A run is committed when
its gesture ends: the controls stayed still for `ghost_settle_s` (a timer), or another gesture
began, or a history action (Undo / Redo / Restore / Pin) came. Committed runs, diverged ones too,
go into the history (app/history.py); the in-between runs of a drag are drawn but not recorded.
`commits` (app/commits.py) keeps these rules; the tab records what it commits (`_record`).

The ghost ("previous") is the last committed non-diverged run before the current gesture, so after
a drag it is the run from before the drag, not an in-between value (after a restore: the run on
screen before it); drawn only when it flew the same trajectory; otherwise the readout names its
trajectory. While a run waits on its kernel variant
being compiled (`kernel_ready`), the result line says so and counts the seconds.

Locks: the session `_lock` (handed to every folder that draws) is innermost but for the
scheduler's. Panel methods are never called while it is held (the panel runs our callbacks with
its own lock held).
"""

from __future__ import annotations

import collections
import html
import logging
import threading
import time
from pathlib import Path

import quadsim
from quadsim.analysis import Analysis
from quadsim.model.controllers import label_of
from quadsim.model.vehicles import name_of
from quadsim.simulation.packing import kernel_ready
from quadsim_app.analysis import AnalysisFolder, fragile_text
from quadsim_app.commits import Commits, RunMeta
from quadsim_app.compare import CompareFolder
from quadsim_app.crazyflies import CrazyfliesFolder
from quadsim_app.files import FilesFolder
from quadsim_app.guard import install_guard
from quadsim_app.history import PAIR_SLOTS, Entry, History, HistoryFolder
from quadsim_app.jobs import Scheduler
from quadsim_app.keys import KEYBOARD_FIX_HTML, PIN_RESULT_HTML
from quadsim_app.montecarlo import MonteCarloFolder
from quadsim_app.panel import Panel
from quadsim_app.playback import PlaybackFolder
from quadsim_app.plots import (
    CURSOR_LEGEND_HTML,
    HEIGHT_PX,
    LARGE_HEIGHT_PX,
    Plots,
    fmt_mse,
    readout_markdown,
    same_course,
)
from quadsim_app.readout import LEGEND_MD, compiling_markdown, error_markdown, no_run_markdown, step_metrics
from quadsim_app.scene import SceneView, load_assets
from quadsim_app.trajectory import WAYPOINTS_TRAJECTORY
from quadsim_app.tune import TuneFolder
from quadsim_app.viser_internals import connection_closed
from quadsim_app.waypoints import WaypointHandles
from quadsim_app.worker import Request, Worker

log = logging.getLogger(__name__)

TUNE_COLOR = "#e377c2"  # the auto-tuner's best-so-far path
# The right panel: the Result pinned on top, then one tab per kind of work.
TAB_NAMES = ("Tune", "History", "World", "Compare", "Analysis", "Auto-tune", "Files")
GHOST_SETTLE_S = 0.6  # a gesture ends when its control has been still this long


class Session:
    def __init__(self, client, *, scheduler: Scheduler | None = None, exports_root: Path | str = "exports",
                 simulate=quadsim.simulate, vehicle_scale: float = 4.0, ghost_settle_s: float = GHOST_SETTLE_S,
                 render_timeout_s: float = 10.0, playback: bool = True, plots_panel: bool = True):
        self.client = client
        self._lock = threading.RLock()  # serialises scene/GUI writes (worker vs playback vs callbacks)
        self._submit_lock = threading.Lock()  # one panel read + submit at a time (request_run)
        self._closed = threading.Event()
        self.shown: quadsim.Result | None = None  # the drawn run (the controls' run; may have diverged)
        self.previous: quadsim.Result | None = None  # ghost: the last good run that settled on screen
        self.drawn_ghost: quadsim.Result | None = None  # the ghost actually drawn (same trajectory), exported
        self.last_good: quadsim.Result | None = None  # the newest run that did not diverge
        self.error: str | None = None
        self.last_request: Request | None = None
        self.latencies_s: collections.deque[float] = collections.deque(maxlen=2000)  # event → run drawn
        self._error_seq = 0  # a shown non-run error stays until a run submitted after it is applied
        self._shown_seq = 0  # the request seq of the drawn run
        self._local = threading.local()  # .restoring: the entry a restore on this thread writes back
        self.commits = Commits(ghost_settle_s=ghost_settle_s, lock=self._lock, shown=lambda: self.shown,
                               closed=lambda: self.closed, last_seq=lambda: self.worker.last_submitted_seq,
                               record=self._record, flush=lambda: self.client.flush())
        self.history = History()
        self.pair: dict[str, Entry] = {}  # the history entries pinned as A and B (the Compare tab)
        # The scheduler and the worker first: a widget callback may fire as soon as the widget
        # exists. If building the tab fails after that, nothing of it may outlive the session.
        self._own_scheduler = scheduler is None
        self.scheduler = Scheduler(name=f"quadsim-jobs-{client.client_id}") if scheduler is None else scheduler
        self.jobs = self.scheduler.tab(self)
        self._simulate = simulate
        self.compiling_since: float | None = None  # monotonic time a run began waiting on a kernel compile
        self.worker = Worker(self._apply, compute=self._compute, name=f"quadsim-worker-{client.client_id}",
                             gate=self.scheduler.interactive)
        try:
            self._limits: dict[str, tuple] = {}  # the folders' app limits, read by the guard per message
            install_guard(client, self._rejected, self._limits, on_value=self.commits.on_input)
            self._build(client, exports_root=Path(exports_root), render_timeout_s=render_timeout_s,
                        vehicle_scale=vehicle_scale, playback=playback, plots_panel=plots_panel)
        except BaseException:
            self.close()
            raise

    def _build(self, client, *, exports_root: Path, render_timeout_s: float, vehicle_scale: float,
               playback: bool, plots_panel: bool) -> None:
        """Folders, scene, plots, callbacks, the first run and the playback thread."""
        gui = client.gui
        shown, closed = (lambda: self.shown), (lambda: self.closed)
        drawing = {"client": client, "lock": self._lock, "shown": shown, "closed": closed}
        with client.atomic():
            gui.set_panel_label("quadsim · gain tuning")
            gui.main_panel.dock_right()
            gui.add_html(KEYBOARD_FIX_HTML)
            gui.add_html(CURSOR_LEGEND_HTML)
            self.scene = SceneView(client.scene, assets=load_assets(), vehicle_scale=vehicle_scale)
            # The result first, pinned above the tabs: whatever is being edited, it stays in view.
            result = gui.add_folder("Result", order=0)
            with result:
                gui.add_html(PIN_RESULT_HTML)
                self.status_md = gui.add_markdown("", visible=False)  # "compiling the simulator… 7 s"
                self.readout = gui.add_markdown(readout_markdown(None, None))
                self.fragile_md = gui.add_markdown("", visible=False)  # gains fragile on this vehicle
            self.tabs = gui.add_tab_group(order=1)
            tab = {name: self.tabs.add_tab(name) for name in TAB_NAMES}
            with tab["Tune"]:
                self.panel = panel = Panel(gui, on_change=self.request_run, order=10, on_reject=self._rejected,
                                           on_shape=lambda: self.waypoints.redraw(), world_container=tab["World"])
            with tab["History"]:
                self.history_folder = HistoryFolder(gui, restore=self.restore, undo=self.undo, redo=self.redo,
                                                    pin=self.pin, order=10)
                self.history_folder.folder.expand_by_default = True
            with tab["World"]:
                self.montecarlo = MonteCarloFolder(gui, jobs=self.jobs, scene=self.scene, order=13, **drawing)
            with result:
                self.montecarlo.add_summary(gui)  # the Monte-Carlo summary, beside the MSE
                self.error_md = gui.add_markdown("", visible=False)
            with tab["Compare"]:
                self.compare = CompareFolder(gui, jobs=self.jobs, scene=self.scene, read_lock=self._submit_lock,
                                             scenario=panel.scenario, gains_of=panel.controller.gains_of,
                                             preset_name=panel.controller.preset_name,
                                             playback_time=lambda: self.playback.t, on_clear=self._pair_cleared,
                                             order=12.5, **drawing)
                self.compare.folder.expand_by_default = True
                self.crazyflies = CrazyfliesFolder(gui, jobs=self.jobs, order=12.7, **drawing)
            with tab["Tune"]:
                self.playback = PlaybackFolder(gui, scene=self.scene, cursor=self._cursor,
                                               vehicle_scale=vehicle_scale, trajectory=panel.trajectory.trajectory,
                                               scenario=panel.scenario, order=15, **drawing)
            with tab["Analysis"]:
                self.analysis = AnalysisFolder(gui, jobs=self.jobs, order=14,
                                               name=f"quadsim-analysis-{client.client_id}",
                                               on_analysis=self._analysed, **drawing)
                self.analysis.folder.expand_by_default = True
            with tab["Auto-tune"]:
                self.tune = TuneFolder(gui, jobs=self.jobs, scenario=panel.scenario, apply_gains=self._tuned,
                                       links=panel.controller.links, on_best=self._tune_best,
                                       on_discard=self._tune_dropped, order=13)
            with tab["Files"]:
                self.files = FilesFolder(gui, client=client, gains=panel.controller.gains,
                                         saved_trajectory=self._saved_trajectory, load_gains=panel.load_gains,
                                         load_scenario=panel.load_scenario, drawn=self._drawn,
                                         show_error=self.show_error, exports_root=exports_root,
                                         render_timeout_s=render_timeout_s, order=20,
                                         firmware=lambda: (panel.controller.gains_of(panel.controller.name),
                                                           panel.vehicle_folder.name))
            self._limits.update(panel.limits)
            self._limits.update(self.montecarlo.limits)
            self._build_plots(gui, client, plots_panel)
            self.waypoints = WaypointHandles(trajectory=panel.trajectory, scene=self.scene, client=client,
                                             lock=self._lock, rerun=self.request_run, show_error=self.show_error,
                                             closed=closed)
        panel.trajectory.dropdown.on_update(lambda _e: self.playback.aim_camera())
        self.playback.aim_camera()
        self.waypoints.redraw()
        self.request_run()
        if playback:
            self.playback.start(f"quadsim-playback-{client.client_id}")

    def _build_plots(self, gui, client, plots_panel: bool) -> None:
        """The plots (a panel docked left, or a folder), the legend and the large-plots switch."""
        def controls() -> None:
            self.legend_md = gui.add_markdown(LEGEND_MD)
            self.large_plots = gui.add_checkbox("Large plots", False, hint="taller plots and a wider plot panel")
            self.montecarlo.add_envelope(gui, height=HEIGHT_PX)
            self.plots = Plots(gui)

        if plots_panel:
            self.plots_panel = gui.add_panel()
            with self.plots_panel.add_tab("Plots"):
                controls()
            self.plots_panel.dock_left()
            wide = getattr(client.camera, "image_width", 0) >= 1500
            self.plots_panel.set_width(380 if wide else 330)
        else:
            self.plots_panel = None
            with gui.add_folder("Plots", order=5):
                controls()
        self.large_plots.on_update(self._plots_resized)

    def _plots_resized(self, _e=None) -> None:
        large = bool(self.large_plots.value)
        with self._lock:
            self.plots.set_height(LARGE_HEIGHT_PX if large else HEIGHT_PX)
            self.compare.overlay.set_height(LARGE_HEIGHT_PX if large else HEIGHT_PX)
            if self.plots_panel is not None:
                self.plots_panel.set_width(620 if large else 380)

    def _cursor(self, t: float) -> None:
        """The plots' time cursor (the lock held)."""
        self.plots.set_cursor(t)
        self.compare.overlay.cursor(t)

    @property
    def ghost_settle_s(self) -> float:
        """How long a control stays still before its gesture ends [s] (`commits`)."""
        return self.commits.ghost_settle_s

    @ghost_settle_s.setter
    def ghost_settle_s(self, value: float) -> None:
        self.commits.ghost_settle_s = value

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
        """Stop the worker, the tab's jobs and the playback thread (the client is gone: nothing is removed)."""
        self._closed.set()
        self.commits.close()
        self.jobs.cancel_all()
        self.worker.close()
        for part in ("analysis", "tune", "playback"):  # absent when building the tab failed
            folder = getattr(self, part, None)
            if folder is not None:
                folder.close()
        if self._own_scheduler:
            self.scheduler.close()

    # ---- the run of the controls -----------------------------------------------------------------

    def request_run(self) -> int:
        """Read the panel and hand the scenario (or the reason it is invalid) to the worker. Reading
        and submitting happen under one lock: callbacks on viser's thread pool can overlap, and a
        read that was overtaken must not be submitted last (latest-wins would keep a stale run)."""
        t_event = time.time()
        restoring = getattr(self._local, "restoring", None)
        with self._submit_lock:
            self.commits.begin_request(restoring is not None)
            try:
                self.panel.controller.refresh_label()
                if getattr(self, "files", None) is not None:  # built after the panel
                    self.files.follow_controller(self.panel.controller.name)
                scenario, controls = self.panel.read()
            except ValueError as exc:
                self.compare.controls_changed(None)
                return self.worker.submit(error=str(exc), t_event=t_event)
            except Exception as exc:  # a bug in the panel must not take the tab down
                log.exception("reading the panel failed")
                self.compare.controls_changed(None)
                return self.worker.submit(error=f"internal error: {type(exc).__name__}: {exc}", t_event=t_event)
            self.compare.controls_changed(scenario)
            return self.worker.submit(scenario, t_event=t_event, meta=RunMeta(controls, restoring))

    def _compute(self, scenario: quadsim.Scenario) -> quadsim.Result:
        """The worker's simulate: when the run must first compile (or load from the disk cache) its
        kernel variant, the result line says so and counts the seconds until the run is drawn."""
        try:
            ready = kernel_ready(scenario)
        except Exception:  # the question must never cost the run
            log.exception("kernel_ready failed")
            ready = True
        if ready:
            return self._simulate(scenario)
        start = self.compiling_since = time.monotonic()
        ticker = threading.Thread(target=self._count_compile, args=(start, scenario), daemon=True,
                                  name=f"quadsim-compiling-{self.client.client_id}")
        ticker.start()
        try:
            return self._simulate(scenario)
        finally:
            with self._lock:
                self.compiling_since = None
                if not self.closed:
                    self.status_md.visible = False

    def _count_compile(self, start: float, scenario: quadsim.Scenario) -> None:
        """Once a second while the run waits on its kernel: the elapsed time in the result line."""
        what = f"{label_of(scenario.gains.name)} controller"
        while True:
            with self._lock:
                if self.compiling_since != start or self.closed:
                    return
                elapsed = time.monotonic() - start
                self.status_md.content = compiling_markdown(what, elapsed)
                self.status_md.visible = True
            time.sleep(1.0)

    def _apply(self, request: Request, result: quadsim.Result | None, error: str | None) -> None:
        with self._lock:
            if self.closed:
                return
            with self.client.atomic():
                if error is not None:
                    self._apply_no_run(error)
                else:
                    self._apply_run(result, request)
            self.client.flush()
            self.last_request = request
            self.latencies_s.append(time.time() - request.t_event)

    def _apply_no_run(self, error: str) -> None:
        """The controls describe no valid run: say why, draw none (the last one only as the ghost)."""
        self.error = error
        last = self.shown or self.last_good
        self.error_md.content = error_markdown(error, "Fix the field to fly again.")
        self.error_md.visible = True
        self.readout.content = no_run_markdown(last)
        self.scene.show_no_run(last)
        self.drawn_ghost = last
        self.plots.clear()
        self.commits.try_commit()  # the run on screen, if its gesture ended
        self.commits.drawn(None)
        self.previous = self.commits.committed_good
        self.shown = None
        self.montecarlo.clear()
        self.analysis.show_no_run()
        self._show_fragile("")
        self.compare.shown_changed()
        self.crazyflies.shown_changed(None)

    def _apply_run(self, result: quadsim.Result, request: Request) -> None:
        """Draw `result`, the run of the current controls, diverged or not."""
        if request.seq > self._error_seq:
            self.error = None
            self.error_md.visible = False
        self.commits.try_commit()  # the run on screen, if its gesture ended
        self.previous = self.commits.committed_good  # the last committed run before this gesture
        diverged = result.status == "diverged"
        ghost = self.last_good if diverged else self.previous
        before = self.shown
        self.shown, self._shown_seq = result, request.seq
        if not diverged:
            self.last_good = result
        drawn_ghost = ghost if ghost is not None and same_course(ghost, result) else None
        self.drawn_ghost = drawn_ghost
        self.scene.show_result(result, drawn_ghost)
        if self.scene.should_frame(self.client.camera, result, before):  # a new course, a path off-screen
            self.scene.frame(self.client.camera, result)
        self.playback.show(result)
        self.plots.update(result, self.playback.t)
        self.readout.content = readout_markdown(result, ghost, step=step_metrics(result))
        self.compare.shown_changed()
        self.crazyflies.shown_changed(result)
        self.montecarlo.follow(result, request.t_event)
        cached = self.analysis.cached(result.scenario)  # else the warning waits for the analysis
        self._analysed(result.scenario, cached)
        self.analysis.follow(result, request.t_event)
        self.commits.drawn(request)
        self.commits.try_commit()
        if self.commits.uncommitted is not None:  # Undo is possible at once (it commits this run first); Redo is not
            self._refresh_history()

    def _analysed(self, scenario: quadsim.Scenario, analysis: Analysis | None) -> None:
        """The analysis of a drawn scenario, or None (none, or not yet): the fragile-gains line (the
        lock held)."""
        shown = self.shown
        if shown is None or shown.scenario != scenario:
            return
        text = ""
        if analysis is not None:
            text = fragile_text(analysis, name_of(scenario.design_vehicle) or "custom")
        self._show_fragile(text)

    def _show_fragile(self, text: str) -> None:
        content = f'<span style="color:#b26a00">{html.escape(text)}</span>' if text else ""
        if self.fragile_md.content != content:
            self.fragile_md.content = content
        if self.fragile_md.visible != bool(text):
            self.fragile_md.visible = bool(text)

    # ---- committed runs and the history ----------------------------------------------------------

    def _record(self, request: Request, result: quadsim.Result) -> None:
        """A committed run (`commits`; the lock held): a history entry (a restore moves the cursor
        to its entry instead)."""
        meta = request.meta
        if not isinstance(meta, RunMeta):
            return
        entry = meta.restoring
        if entry is not None and entry in self.history.entries:
            self.history.move_to(entry)
            if result.metrics.mse_m2 == entry.mse and result.scenario == entry.result.scenario:
                self.history_folder.say(f"Restored #{entry.n}: MSE {fmt_mse(result.metrics.mse_m2)}, as recorded.")
            else:  # never expected: the controls did not come back exactly
                log.warning("restoring history entry %d flew MSE %r, recorded %r", entry.n,
                            result.metrics.mse_m2, entry.mse)
                self.history_folder.say(f"Restored #{entry.n}, but it flew MSE {fmt_mse(result.metrics.mse_m2)}, "
                                        f"not the recorded {fmt_mse(entry.mse)}.")
        else:
            self.history.add(result, meta.controls)
            self.history_folder.say("")
        self._refresh_history()

    def _refresh_history(self) -> None:
        self.pair = {slot: e for slot, e in self.pair.items() if e in self.history.entries}
        self.history_folder.refresh(self.history, self.pair, pending=self.commits.uncommitted is not None)

    def _pair_cleared(self) -> None:
        """Compare's Clear also unpins the history pair (the lock held)."""
        self.pair = {}
        self._refresh_history()

    def _entry(self, n: int):
        """History entry #n after committing a pending run (the lock held); None when the tab is
        closed or there is no such entry."""
        if self.closed:
            return None
        self.commits.flush()
        return self.history.find(n)

    def restore(self, n: int) -> bool:
        """Set every control back to history entry #n and fly it (no new entry: the cursor moves
        there). False if there is no such entry or the controls cannot show it (named in the error line)."""
        with self._lock:
            entry = self._entry(n)
            if entry is None:
                return False
            self.history.move_to(entry)
            self._refresh_history()
        self._local.restoring = entry
        try:
            self.panel.restore(entry.controls)
        except ValueError as exc:
            self.show_error(f"cannot restore #{n}: {exc}")
            return False
        finally:
            self._local.restoring = None
        return True

    def undo(self) -> bool:
        """Back to the entry before the current one (False: there is none)."""
        return self._step(-1)

    def redo(self) -> bool:
        """Forward to the entry after the current one (after an undo; False: there is none)."""
        return self._step(+1)

    def _step(self, step: int) -> bool:
        with self._lock:
            self.commits.flush()
            entry = self.history.target(step)
        return entry is not None and self.restore(entry.n)

    def pin(self, slot: str, n: int) -> bool:
        """Pin history entry #n as A or B: the Compare tab shows the pair side by side."""
        if slot not in PAIR_SLOTS:
            raise ValueError(f"slot: must be one of {', '.join(PAIR_SLOTS)}, got {slot!r}")
        with self._lock:
            entry = self._entry(n)
            if entry is None:
                return False
            self.pair[slot] = entry
            self._refresh_history()
            self.compare.set_pair({s: (e.label(), e.result) for s, e in self.pair.items()})
            self.client.flush()
        return True

    def _drawn(self) -> tuple[quadsim.Result | None, quadsim.Result | None]:
        """(the drawn run, its drawn ghost): what Export writes."""
        with self._lock:
            return self.shown, self.drawn_ghost

    def _saved_trajectory(self):
        """The trajectory "Save gains" writes beside the gains: the minimum-snap one (its waypoints)."""
        trajectory = self.panel.trajectory
        return trajectory.trajectory() if trajectory.name == WAYPOINTS_TRAJECTORY else None

    # ---- errors that are not a run's -------------------------------------------------------------

    def show_error(self, text: str, note: str = "") -> None:
        """An error that is not a run's (a refused value, a file, a drag): it stays until a run
        requested after it is drawn (a run already on its way must not hide it)."""
        with self._lock:
            self.error = text
            self.error_md.content = error_markdown(text, note)
            self.error_md.visible = True
            self._error_seq = self.worker.last_submitted_seq

    def _rejected(self, field: str, text: str) -> None:
        """A GUI value the guard refused: named in the error line; the widget and the result on
        screen stay as they were."""
        if self.closed:
            return
        self.show_error(f"{field}: {text}", "The control keeps its last valid value; the run on screen is "
                                             "still the one the controls describe.")

    # ---- auto-tune -------------------------------------------------------------------------------

    def _tune_best(self, result: quadsim.Result, _tune_result) -> None:
        """The auto-tuner's best-so-far flight (the tuning job's thread): its path, in the tuner's colour."""
        with self._lock:
            if self.closed:
                return
            self.scene.show_runs("autotune", [("best so far", TUNE_COLOR, result)])

    def _tune_dropped(self) -> None:
        """The tuned gains were not taken ("Keep current gains", a new auto-tune): their path goes."""
        with self._lock:
            if not self.closed:
                self.scene.show_runs("autotune", [])

    def _tuned(self, gains, links: dict[str, bool] | None = None) -> None:
        """The tuned gains taken ("Take tuned gains"; or an undo, with the link checkboxes from
        before): the sliders take them, one rerun; the tuner's path goes."""
        self._tune_dropped()
        self.panel.controller.set_gains(gains, links=links)
