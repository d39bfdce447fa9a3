"""The Playback folder of a tab: the vehicle flying the drawn run at 30 fps, the time slider, the
speed, the vehicle's drawn size and the camera.

A thread of its own advances the time by 1/30 s × speed, skipping frames rather than catching up,
holds END_HOLD_S on the last frame, then loops. Each frame sets the vehicle's pose in the scene;
the time slider is written every 3rd frame and the plots' time cursor (`cursor(t)`) every
CURSOR_EVERY frames; moving the slider pauses playback. "Reset camera view" (and every trajectory
change) points the camera at the trajectory, its start/stop points and the drawn run's path where
it stays near them.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np

import quadsim
from quadsim_app.scene import SPIN_VISUAL_SCALE
from quadsim_app.scene_geometry import bbox_camera, framing_points

log = logging.getLogger(__name__)

PLAYBACK_FPS = 30.0
END_HOLD_S = 1.0  # playback pauses this long (simulated time) on the last frame before looping
CURSOR_EVERY = 15  # playback frames per plot time-cursor update (2 Hz: each one resends the plot data)


def view_note(scale: float) -> str:
    arm_cm = 100.0 * quadsim.Vehicle().arm_length_m
    return (f"<small>Vehicle drawn {scale:g}× life size (real arm {arm_cm:.3g} cm). Propellers spin at "
            f"1/{round(1 / SPIN_VISUAL_SCALE)} of the rotor speed.</small>")


class PlaybackFolder:
    """The Playback folder under `gui` (module docstring). It draws into the tab's `scene` with the
    tab's `lock` held and inside `client.atomic()`. shown(): the drawn run (None: none); cursor(t):
    move the plots' time cursor; trajectory() and scenario(): what the controls describe, for the
    camera (ValueError if they describe none); closed(): the tab is gone."""

    def __init__(self, gui, *, client, scene, lock: threading.RLock, shown: Callable[[], quadsim.Result | None],
                 cursor: Callable[[float], None], trajectory: Callable[[], object],
                 scenario: Callable[[], quadsim.Scenario], closed: Callable[[], bool], vehicle_scale: float = 4.0,
                 order: float = 15.0):
        self._client, self._scene, self._lock, self._shown, self._cursor = client, scene, lock, shown, cursor
        self._trajectory, self._scenario, self._closed = trajectory, scenario, closed
        self._stop = threading.Event()
        self.t = 0.0  # the playback time [s]
        self._playing = True
        self._frame = 0
        self.thread: threading.Thread | None = None
        with gui.add_folder("Playback", order=order):
            self.play_button = gui.add_button("Pause", icon="player-pause")
            self.time_slider = gui.add_slider("Time [s]", 0.0, 1.0, 0.01, 0.0)
            self.speed = gui.add_slider("Speed ×", 0.25, 4.0, 0.25, 1.0)
            self.vehicle_scale = gui.add_slider("Vehicle size ×", 1.0, 10.0, 0.5, vehicle_scale,
                                                hint="the 12 cm vehicle is drawn enlarged to be visible")
            self.view_note = gui.add_markdown(view_note(vehicle_scale))
            self.reset_view = gui.add_button("Reset camera view")
        self.play_button.on_click(lambda _e: self.toggle())
        self.time_slider.on_update(self._scrubbed)
        self.vehicle_scale.on_update(self._rescaled)
        self.reset_view.on_click(lambda _e: self.aim_camera())

    def start(self, name: str) -> None:
        self.thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self._stop.set()
        if self.thread is not None and self.thread is not threading.current_thread():
            self.thread.join(timeout=2.0)

    # ---- the drawn run (the tab's lock held, inside client.atomic()) ----------------------------

    def show(self, result: quadsim.Result) -> None:
        """A run was drawn: the time stays (within its length), the slider spans it, the vehicle is posed."""
        t_end = float(result.t_s[-1]) if len(result.t_s) else 0.0
        self.t = min(self.t, t_end)
        self.time_slider.max = max(t_end, 0.01)
        self.time_slider.value = round(self.t, 2)
        self._scene.set_pose(result, self.t)

    # ---- controls --------------------------------------------------------------------------------

    def toggle(self) -> None:
        with self._lock:
            self._set_playing(not self._playing)

    def _set_playing(self, playing: bool) -> None:
        self._playing = playing
        self.play_button.label = "Pause" if playing else "Play"
        self.play_button.icon = "player-pause" if playing else "player-play"

    def _scrubbed(self, event) -> None:
        if event.client is None:  # our own write from playback / a drawn run
            return
        with self._lock:
            self._set_playing(False)
            self.t = float(self.time_slider.value)
            shown = self._shown()
            if shown is not None:
                self._scene.set_pose(shown, self.t)
                self._cursor(self.t)

    def _rescaled(self, _e) -> None:
        with self._lock:
            s = float(self.vehicle_scale.value)
            self._scene.set_vehicle_scale(s)
            self.view_note.content = view_note(s)

    def aim_camera(self) -> None:
        """Point the camera at the current trajectory, its start/stop points and the drawn run's
        path where it stays near them (a run that flew far off does not shrink the view)."""
        try:
            traj = self._trajectory()
            pts = traj.evaluate(np.linspace(0.0, traj.duration_s, 200)).pos_m
            try:
                sc = self._scenario()
                pts = np.vstack([pts, sc.start, sc.stop])
            except ValueError:
                pass
            with self._lock:
                shown = self._shown()
            flown = shown.pos_m if shown is not None and shown.scenario.trajectory == traj else None
            position, look_at = bbox_camera(framing_points(pts, flown))
        except ValueError:
            return
        cam = self._client.camera
        cam.up_direction = (0.0, 0.0, 1.0)
        cam.position = position
        cam.look_at = look_at

    # ---- the playback thread ---------------------------------------------------------------------

    def _loop(self) -> None:
        period = 1.0 / PLAYBACK_FPS
        next_t = time.monotonic()
        while not self._stop.wait(max(0.0, next_t - time.monotonic())):
            next_t += period
            now = time.monotonic()
            if next_t < now - period:
                next_t = now  # fell behind (e.g. GIL busy): skip frames, do not catch up
            try:
                self._step(period)
            except Exception:
                if self._closed():
                    return
                log.exception("playback step failed")

    def _step(self, period: float) -> None:
        with self._lock:
            r = self._shown()
            if r is None or not self._playing or self._closed() or not len(r.t_s):
                return
            dt = period * float(self.speed.value)
            t_end = float(r.t_s[-1])
            self.t += dt
            if self.t > t_end + END_HOLD_S:
                self.t = 0.0
            self._frame += 1
            t = min(self.t, t_end)
            with self._client.atomic():
                self._scene.set_pose(r, t, spin_dt_s=dt if self.t <= t_end else 0.0)
                if self._frame % 3 == 0:
                    self.time_slider.value = round(t, 2)
                if self._frame % CURSOR_EVERY == 0:
                    self._cursor(t)
