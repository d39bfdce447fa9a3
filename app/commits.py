"""Gestures and committed runs of one tab: which drawn run goes into the history, and when
(the Session's module docstring tells the rules; this component keeps them).

A gesture is a run of changes of one control less than `ghost_settle_s` apart. The guard reports
each value as it arrives (`on_input`, on the event loop), so a gesture is timed by the browser's
messages; changes that come from no message are timed by their requests (`begin_request`). The
drawn run (`drawn`) is committed when its gesture ends: the controls stayed still for
ghost_settle_s (a timer), another gesture began, or a history action came (`flush`). A committed
run is handed to `record(request, result)`; `committed_good` is the newest committed run that did
not diverge (the tab's "previous").

Locks: `try_commit`, `flush` and `drawn` run with the tab's lock held (`lock`, which the timer
takes); `on_input` takes none (the event loop must not block); `begin_request` runs under the
tab's submit lock.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import quadsim
from quadsim_app.history import Controls, Entry
from quadsim_app.worker import Request


@dataclass(frozen=True)
class RunMeta:
    """What a request carries for the history: the snapshot of the controls it was read with and,
    for a restore (Undo, Redo, Restore), the entry restored."""

    controls: Controls
    restoring: Entry | None = None


class Commits:
    """The gestures and the committed runs of a tab (module docstring)."""

    def __init__(self, *, ghost_settle_s: float, lock: threading.RLock, shown: Callable[[], quadsim.Result | None],
                 closed: Callable[[], bool], last_seq: Callable[[], int],
                 record: Callable[[Request, quadsim.Result], None], flush: Callable[[], None]):
        self.ghost_settle_s = ghost_settle_s
        self._lock, self._shown, self._closed, self._last_seq = lock, shown, closed, last_seq
        self._record, self._flush_client = record, flush
        # gestures: the first request of each recent one, and how they are timed
        self._gesture_seq = 1  # the first request of the current gesture
        self._gesture_starts: collections.deque[int] = collections.deque([1], maxlen=256)
        self._last_request_t = -math.inf
        self._input_t = -math.inf  # monotonic time the guard last let a value through, its widget,
        self._input_uuid: str | None = None  # the gestures it counted and the count at the last request
        self._input_gesture = self._request_gesture = 0
        self._input_count = self._request_input_count = 0
        self._new_gesture = False  # the next request begins a gesture whatever its timing (after a restore)
        # committed runs
        self.uncommitted: Request | None = None  # the request of the drawn run, not yet committed
        self._committed_seq = 0
        self.committed_good: quadsim.Result | None = None  # the newest committed run that did not diverge
        self._timer: threading.Timer | None = None

    # ---- gestures --------------------------------------------------------------------------------

    def on_input(self, uuid: str) -> None:
        """The guard lets a value of widget `uuid` through (on the event loop: no locks). A value of
        another widget, or one after the control was still for ghost_settle_s, begins a gesture."""
        now = time.monotonic()
        if uuid != self._input_uuid or now - self._input_t >= self.ghost_settle_s:
            self._input_gesture += 1
        self._input_uuid, self._input_t = uuid, now
        self._input_count += 1

    def begin_request(self, restore: bool) -> None:
        """Does this request begin a gesture (submit lock held)? A restore always does, and so does
        the request after it. A request that follows values from the browser begins one when the
        guard counted a new gesture among them; one that follows none (a change made on the server
        or in the 3D view) when the last request is ghost_settle_s old."""
        now = time.monotonic()
        if restore or self._new_gesture:
            new = True
        elif self._input_count != self._request_input_count:
            new = self._input_gesture != self._request_gesture
        else:
            new = now - self._last_request_t >= self.ghost_settle_s
        if new:
            self._gesture_seq = self._last_seq() + 1
            self._gesture_starts.append(self._gesture_seq)
        self._new_gesture = restore
        self._request_gesture, self._request_input_count = self._input_gesture, self._input_count
        self._last_request_t = now

    # ---- committed runs --------------------------------------------------------------------------

    def drawn(self, request: Request | None) -> None:
        """The run of `request` is on screen (None: no run is; the lock held)."""
        self.uncommitted = request

    def try_commit(self) -> None:
        """Commit the drawn run if its gesture has ended (the lock held): a later gesture began, or
        it is the newest request and the controls have been still for ghost_settle_s (else a timer
        looks again then). A restore's run, and the tab's first, are committed at once."""
        request, shown = self.uncommitted, self._shown()
        if request is None or shown is None or self._closed():
            return
        if (request.seq + 1) not in self._gesture_starts:
            if request.seq != self._last_seq():
                return  # a newer request of the same gesture is on its way: it decides
            # a restore, or the tab's first run (no gesture made it), is committed at once
            at_once = request.seq == 1 or isinstance(request.meta, RunMeta) and request.meta.restoring is not None
            wait = max(self._input_t, self._last_request_t) + self.ghost_settle_s - time.monotonic()
            if wait > 0 and not at_once:
                self._schedule(wait)
                return
        self._commit(request, shown)

    def flush(self) -> None:
        """A history action ends the gesture on screen: commit its run now if nothing newer is on
        its way (the lock held)."""
        request, shown = self.uncommitted, self._shown()
        if request is not None and shown is not None and request.seq == self._last_seq():
            self._commit(request, shown)

    def close(self) -> None:
        timer = self._timer
        if timer is not None:
            timer.cancel()

    def _schedule(self, wait_s: float) -> None:
        if self._timer is not None:
            self._timer.cancel()
        timer = self._timer = threading.Timer(wait_s + 0.01, self._due)
        timer.daemon = True
        timer.start()

    def _due(self) -> None:
        with self._lock:
            if not self._closed():
                self.try_commit()
                self._flush_client()

    def _commit(self, request: Request, result: quadsim.Result) -> None:
        """The run ended its gesture: recorded once (a request committed before is not again)."""
        self.uncommitted = None
        if request.seq <= self._committed_seq:
            return
        self._committed_seq = request.seq
        if result.status != "diverged":
            self.committed_good = result
        self._record(request, result)
