"""The minimum-snap waypoints as 3D handles of a tab: one translation handle per waypoint of the
Trajectory folder's minimum-snap trajectory (`SceneView.show_waypoints`), none for the others.

`redraw()` follows the folder's shape changes. Releasing a handle (the drag's "end" phase, on
viser's event loop) commits on a thread of its own: every handle is read, rounded to 0.1 mm and
handed to `set_waypoints`, which reruns (latest-wins, as any change). A drag the controls cannot
fly (two waypoints on top of each other, beyond the app's limits) is refused: named in the error
line (`show_error`), the handles go back to the last valid points and the run on screen stays
theirs.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from quadsim_app.trajectory import WAYPOINTS_TRAJECTORY

log = logging.getLogger(__name__)

WAYPOINT_DECIMALS = 4  # a dragged waypoint is kept to 0.1 mm


class WaypointHandles:
    """The handles of `trajectory` (a TrajectoryFolder) in the tab's `scene`, drawn with the tab's
    `lock` held and inside `client.atomic()`. rerun(): read the controls and fly them;
    show_error(text, note): name a refused drag; closed(): the tab is gone."""

    def __init__(self, *, trajectory, scene, client, lock: threading.RLock, rerun: Callable[[], object],
                 show_error: Callable[[str, str], None], closed: Callable[[], bool]):
        self._trajectory, self._scene, self._client, self._lock = trajectory, scene, client, lock
        self._rerun, self._show_error, self._closed = rerun, show_error, closed
        self._shape_lock = threading.Lock()  # one read of the waypoints + redraw of their handles at a time
        self._commit_lock = threading.Lock()  # one drag release committed at a time

    def redraw(self, *, force: bool = False) -> None:
        """The selected trajectory or the waypoints changed: one handle per waypoint for the
        minimum-snap trajectory, none otherwise."""
        if self._closed():
            return
        with self._shape_lock:
            try:
                folder = self._trajectory
                pts = folder.waypoints() if folder.name == WAYPOINTS_TRAJECTORY else None
            except Exception:  # a folder bug must not take the tab down
                log.exception("reading the waypoints failed")
                pts = None
            with self._lock:
                if self._closed():
                    return
                with self._client.atomic():
                    self._scene.show_waypoints(pts, self._event, force=force)

    async def _event(self, event) -> None:
        """A handle's drag phase (on viser's event loop, in order): a release commits the points on
        a thread of its own (the loop must not wait for the folder or the tab's lock)."""
        name = event.target.name
        if event.phase == "start":
            self._scene.dragging.add(name)
        elif event.phase == "end":
            self._scene.dragging.discard(name)
            threading.Thread(target=self.commit, name=f"quadsim-waypoints-{self._client.client_id}",
                             daemon=True).start()

    def commit(self) -> bool:
        """Read every handle into the folder's waypoints and rerun (True), or refuse points the
        controls cannot fly: the error line names why, the handles go back to the last valid
        points and the run on screen stays theirs (False)."""
        folder = self._trajectory
        try:
            with self._commit_lock:
                if self._closed() or folder.name != WAYPOINTS_TRAJECTORY:
                    return False
                with self._lock:
                    pts = self._scene.waypoint_positions()
                old = folder.waypoints()
                pts = tuple(tuple(round(c, WAYPOINT_DECIMALS) + 0.0 for c in p) for p in pts)
                if len(pts) != len(old) or pts == old:
                    return False  # handles being rebuilt, or nothing moved
                try:
                    folder.trajectory()
                    valid_before = True
                except ValueError:
                    valid_before = False  # another field is invalid already: the run names it
                changed = False
                try:
                    folder.set_waypoints(pts, notify=False)
                    changed = True
                    if valid_before:
                        folder.trajectory()  # the minimum-snap path through them (and the app's limits)
                except ValueError as exc:
                    if changed:
                        folder.set_waypoints(old, notify=False)
                        self._rerun()  # a run read meanwhile must not stay on screen
                    self._show_error(f"waypoint drag refused: {exc}", "The handles went back to the last valid "
                                     "waypoints; the run on screen is theirs.")
                    self.redraw(force=True)
                    return False
                self._rerun()
                return True
        except Exception:  # nothing a drag does may take the tab down
            log.exception("committing the waypoints failed")
            return False
