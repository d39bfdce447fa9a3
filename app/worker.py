"""A tab's latest-wins worker (docs/internals.md §4.2): the run of each control change.

GUI callbacks call `submit()` with the scenario they read (or the error reading it raised) and
return at once. The worker keeps only the newest pending request: one still waiting when a newer
one arrives is dropped, never computed. One thread computes (`compute`, default
`quadsim.simulate`; the numba kernel releases the GIL) and hands each outcome to
`apply(request, result, error)`; nothing a computation raises reaches the server (ValueError: its
text; anything else: "internal error: …", logged).

With a `gate` (the scheduler's `InteractiveGate`) the worker holds it from the submit that finds
it idle until it is idle again, so every background job waits while this tab's run is pending,
computed or drawn.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import quadsim

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Request:
    """One request: a scenario to compute, or an error to show instead. t_event: time.time() of
    the GUI event that caused it (for latency measurement). meta: what the submitter attached
    (the tab: the snapshot of the controls), handed back with the outcome."""

    seq: int
    scenario: quadsim.Scenario | None
    error: str | None
    t_event: float
    meta: object = None


class Worker:
    def __init__(self, apply: Callable[[Request, object, str | None], None], *,
                 compute: Callable[[quadsim.Scenario], object] = quadsim.simulate,
                 name: str = "quadsim-worker", gate=None):
        self._apply = apply
        self.compute = compute
        self._gate = gate
        self._holding = False  # the gate is held by this worker
        self._cond = threading.Condition()
        self._pending: Request | None = None
        self._busy = False
        self._closed = False
        self._seq = 0
        self.n_submitted = 0
        self.n_computed = 0
        self.n_dropped = 0
        self.last_applied_seq = 0
        self._thread = threading.Thread(target=self._work, name=name, daemon=True)
        self._thread.start()

    def submit(self, scenario: quadsim.Scenario | None = None, *, error: str | None = None,
               t_event: float | None = None, meta: object = None) -> int:
        """Queue a scenario (or an error to display); replaces any request still waiting. Returns its seq."""
        with self._cond:
            if self._closed:
                return -1
            self._seq += 1
            self.n_submitted += 1
            if self._pending is not None:
                self.n_dropped += 1
            if self._gate is not None and not self._holding:
                self._gate.enter()
                self._holding = True
            self._pending = Request(self._seq, scenario, error, time.time() if t_event is None else t_event, meta)
            self._cond.notify_all()
            return self._seq

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Block until nothing is pending or running (True) or the timeout passes (False)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._pending is not None or self._busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def close(self, timeout: float = 2.0) -> None:
        with self._cond:
            self._closed = True
            self._pending = None
            self._release_gate()
            self._cond.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    @property
    def last_submitted_seq(self) -> int:
        """The seq of the newest submitted request (0: none yet)."""
        with self._cond:
            return self._seq

    @property
    def closed(self) -> bool:
        return self._closed

    def _release_gate(self) -> None:
        """Idle or closed (lock held): background jobs may go on."""
        if self._holding:
            self._holding = False
            self._gate.leave()

    def _work(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                request, self._pending, self._busy = self._pending, None, True
            result, error = None, request.error
            if error is None:
                try:
                    result = self.compute(request.scenario)
                    self.n_computed += 1
                except ValueError as exc:
                    error = str(exc)
                except Exception as exc:  # never let a computation take the worker (or the server) down
                    log.exception("computing %s failed", self._thread.name)
                    error = f"internal error: {type(exc).__name__}: {exc}"
            try:
                if not self._closed:
                    self._apply(request, result, error)
            except Exception:
                log.exception("applying a result failed")
            finally:
                with self._cond:
                    self.last_applied_seq = request.seq
                    self._busy = False
                    if self._pending is None:
                        self._release_gate()
                    self._cond.notify_all()
