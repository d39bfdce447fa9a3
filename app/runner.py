"""Latest-wins simulation worker: one per session (docs/architecture.md §4.2).

GUI callbacks call `submit()` with the scenario they read (or the error reading it raised) and
return at once. The runner keeps only the newest pending job: a job that is still waiting when a
newer one arrives is dropped, never simulated. One worker thread simulates (the numba kernel
releases the GIL) and hands each outcome to `apply(job, result, error)`; nothing a run raises
reaches the server (ValueError: its text; anything else: "internal error: …", logged).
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
class Job:
    """One request: a scenario to simulate, or an error to show instead. t_event: time.time() of
    the GUI event that caused it (for latency measurement)."""

    seq: int
    scenario: quadsim.Scenario | None
    error: str | None
    t_event: float


class Runner:
    def __init__(self, apply: Callable[[Job, quadsim.Result | None, str | None], None], *,
                 simulate: Callable[[quadsim.Scenario], quadsim.Result] = quadsim.simulate,
                 name: str = "quadsim-runner"):
        self._apply = apply
        self._simulate = simulate
        self._cond = threading.Condition()
        self._pending: Job | None = None
        self._busy = False
        self._closed = False
        self._seq = 0
        self.n_submitted = 0
        self.n_simulated = 0
        self.n_dropped = 0
        self.last_applied_seq = 0
        self._thread = threading.Thread(target=self._work, name=name, daemon=True)
        self._thread.start()

    def submit(self, scenario: quadsim.Scenario | None = None, *, error: str | None = None,
               t_event: float | None = None) -> int:
        """Queue a scenario (or an error to display); replaces any job still waiting. Returns its seq."""
        with self._cond:
            if self._closed:
                return -1
            self._seq += 1
            self.n_submitted += 1
            if self._pending is not None:
                self.n_dropped += 1
            self._pending = Job(self._seq, scenario, error, time.time() if t_event is None else t_event)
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
            self._cond.notify_all()
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    @property
    def last_submitted_seq(self) -> int:
        """The seq of the newest submitted job (0: none yet)."""
        with self._cond:
            return self._seq

    @property
    def closed(self) -> bool:
        return self._closed

    def _work(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                job, self._pending, self._busy = self._pending, None, True
            result, error = None, job.error
            if error is None:
                try:
                    result = self._simulate(job.scenario)
                    self.n_simulated += 1
                except ValueError as exc:
                    error = str(exc)
                except Exception as exc:  # never let a run take the worker (or the server) down
                    log.exception("simulation failed")
                    error = f"internal error: {type(exc).__name__}: {exc}"
            try:
                if not self._closed:
                    self._apply(job, result, error)
            except Exception:
                log.exception("applying a result failed")
            finally:
                with self._cond:
                    self.last_applied_seq = job.seq
                    self._busy = False
                    self._cond.notify_all()
