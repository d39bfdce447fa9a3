"""One background job (`Job`) and what it runs on: its states, the interactive gate it waits
behind between chunks (`InteractiveGate`), its batches in chunks and its lanes (`Job.batch`,
`Job.map`), and a sweep-style backend over them (`JobBackend`); the scheduler that queues and runs
jobs is app/jobs.py (the module docstring there tells the rules)."""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable, Sequence
from typing import Protocol

from quadsim.simulation.batch import batch_ready, simulate_batch
from quadsim.simulation.metrics import Metrics

log = logging.getLogger(__name__)

NEW, QUEUED, RUNNING, DONE, CANCELLED, FAILED = "new", "queued", "running", "done", "cancelled", "failed"
FINISHED = (DONE, CANCELLED, FAILED)
CHUNK_S = 0.1  # the wall time a batch chunk aims at: how long a pending interactive run may wait for a core
FIRST_CHUNK = 4  # runs in a job's first chunk, before it has measured how long one run takes
MAX_CHUNK = 500
BUILD_NOTE_EVERY_S = 1.0  # while a chunk compiles the batch kernel, the job's note (elapsed time) is renewed this often


def ordinal(n: int) -> str:
    """1st, 2nd, 3rd, 4th, …, 11th, 12th, 13th, …, 21st."""
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


class JobHost(Protocol):
    """What a job asks of the scheduler that runs it (app/jobs.py's `Scheduler`)."""

    interactive: InteractiveGate

    def _cancelled(self, job: Job) -> None: ...

    def _notify(self, job: Job) -> None: ...

    def _core_wanted(self) -> bool: ...

    def _borrow(self) -> int: ...

    def _give_back(self, n: int) -> None: ...


class InteractiveGate:
    """How many tabs have an interactive run pending or in flight; batch work waits for none."""

    def __init__(self):
        self._cond = threading.Condition()
        self._held = 0

    def enter(self) -> None:
        with self._cond:
            self._held += 1

    def leave(self) -> None:
        with self._cond:
            self._held -= 1
            if self._held <= 0:
                self._held = 0
                self._cond.notify_all()

    def __enter__(self) -> InteractiveGate:
        self.enter()
        return self

    def __exit__(self, *exc) -> None:
        self.leave()

    @property
    def held(self) -> int:
        with self._cond:
            return self._held

    def wait_clear(self, stop: threading.Event | None = None, timeout: float | None = None) -> bool:
        """Block until no interactive run is pending (True), `stop` is set or the timeout passes (False)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while self._held:
                if stop is not None and stop.is_set():
                    return False
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._cond.wait(0.05 if left is None else min(left, 0.05))  # a cancel wakes us within 50 ms
            return True


class Job:
    """One background job: `work(job)` returns its result. Its folder makes it, hands it to the
    scheduler and reads its state in the handlers: on_update(job) after each change of place, start
    or progress, on_done(job) once it has finished (done, cancelled or failed)."""

    def __init__(self, work: Callable[[Job], object], *, name: str = "job",
                 on_update: Callable[[Job], None] | None = None, on_done: Callable[[Job], None] | None = None):
        self.work = work
        self.name = name
        self.on_update = on_update
        self.on_done = on_done
        self.owner = None
        self.state = NEW
        self.place = 0  # 1-based place in the queue while queued, else 0
        self.progress = 0.0  # 0 … 1, as the work reports it
        self.note = ""  # what the work is doing besides progressing (e.g. compiling the batch kernel), for the folder
        self.result = None
        self.error: str | None = None
        self._scheduler: JobHost | None = None
        self._cancel = threading.Event()
        self._reported = threading.Event()  # set once on_done has been delivered

    def __repr__(self) -> str:
        return f"<Job {self.name} {self.state}{f' {self.place}' if self.place else ''}>"

    # ---- the folder's side -------------------------------------------------------------------------

    def cancel(self) -> None:
        """Stop the job: a queued one leaves the queue, a running one stops at its next chunk."""
        self._cancel.set()
        if self._scheduler is not None:
            self._scheduler._cancelled(self)

    @property
    def cancelled(self) -> bool:
        """Cancel was asked for (the job may still be finishing its chunk)."""
        return self._cancel.is_set()

    @property
    def finished(self) -> bool:
        return self.state in FINISHED

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the job has finished and its on_done has run (True) or the timeout passes."""
        return self._reported.wait(timeout)

    def queue_text(self) -> str:
        """"queued: 3rd" while it waits, else ""."""
        return f"queued: {ordinal(self.place)}" if self.state == QUEUED and self.place else ""

    # ---- the work's side ---------------------------------------------------------------------------

    def proceed(self) -> bool:
        """Between two chunks of work: wait while any tab's interactive run is pending or in
        flight; False once the job is cancelled (the work should return then)."""
        if self._scheduler is not None:
            self._scheduler.interactive.wait_clear(self._cancel)
        return not self._cancel.is_set()

    def report(self, fraction: float | None = None, *, note: str | None = None) -> None:
        """The work's progress, 0 … 1, and/or its note (delivered to on_update)."""
        if fraction is not None:
            self.progress = min(1.0, max(0.0, float(fraction)))
        if note is not None:
            self.note = note
        if self._scheduler is not None:
            self._scheduler._notify(self)

    @contextlib.contextmanager
    def _building(self, scenario):
        """While the batch kernel variant of `scenario` is not loaded in this process, the chunk in
        this block first compiles it (or loads it from the disk cache): the job's note says so,
        with the elapsed time, renewed every BUILD_NOTE_EVERY_S. Yields whether it was not loaded."""
        if batch_ready(scenario):
            yield False
            return
        t0 = time.monotonic()
        done = threading.Event()

        def tick() -> None:
            while True:
                s = time.monotonic() - t0
                self.report(note=f"compiling the batch simulator for this controller and world: {s:.0f} s "
                                 "(first use on this machine only; minutes on a busy 2-core machine; "
                                 "then loaded from the disk cache in about a second)")
                if done.wait(BUILD_NOTE_EVERY_S):
                    return

        ticker = threading.Thread(target=tick, name=f"quadsim-{self.name}-build", daemon=True)
        ticker.start()
        try:
            yield True
        finally:
            done.set()
            ticker.join()
            self.report(note="")

    def batch(self, scenario, *, run_indices: Sequence[int], gains: Sequence | None = None,
              on_chunk: Callable[[int], None] | None = None, stop_on_cancel: bool = True) -> list[Metrics]:
        """`simulate_batch(scenario, gains=…, run_indices=…)` in chunks of about CHUNK_S each (the
        first FIRST_CHUNK runs measure how long a run takes), each on the cores it may use, with
        `proceed()` before each chunk; on_chunk(runs done) after each. A chunk that must first
        build the batch kernel variant (`batch_ready`) sets the job's `note` meanwhile (elapsed
        time) and stays FIRST_CHUNK runs long, so progress is reported soon after the build. Cancelled: the runs done so
        far (or, with stop_on_cancel=False, all of them: e.g. a tuner's generation it must finish)."""
        indices = list(run_indices)
        all_gains = None if gains is None else list(gains)
        out: list[Metrics] = []
        size = FIRST_CHUNK
        while len(out) < len(indices):
            if not self.proceed() and stop_on_cancel:
                break
            a = len(out)
            b = min(len(indices), a + size)
            with self._building(scenario) as building:
                # the compile is single-threaded: a chunk that builds the kernel borrows no cores
                with contextlib.nullcontext(1) if building else self._cores() as threads:
                    t0 = time.perf_counter()
                    res = simulate_batch(scenario, gains=None if all_gains is None else all_gains[a:b],
                                         run_indices=indices[a:b], threads=threads)
                    per_run = threads * (time.perf_counter() - t0) / (b - a)  # core-seconds: the share may change
            out.extend(res.metrics)
            if not building:  # a chunk that compiled the kernel says nothing about how long a run takes
                size = max(1, min(MAX_CHUNK, int(CHUNK_S / max(per_run, 1e-6))))
            if on_chunk is not None:
                on_chunk(len(out))
        return out

    def map(self, fn: Callable, items) -> list | None:
        """[fn(item) for item in items] (e.g. full-path simulations) on lanes, one per core the job
        may use: its own and the free ones it borrows, each given back as soon as a queued job
        waits for a core; `proceed()` before each item. None once the job is cancelled."""
        items = list(items)
        out: list = [None] * len(items)
        order = iter(range(len(items)))
        lock = threading.Lock()
        stop = threading.Event()
        errors: list[BaseException] = []

        def lane(borrowed: bool) -> None:
            try:
                while not stop.is_set():
                    if borrowed and self._scheduler._core_wanted():
                        return
                    with lock:
                        i = next(order, None)
                    if i is None:
                        return
                    if not self.proceed():
                        stop.set()
                        return
                    out[i] = fn(items[i])
            except BaseException as exc:  # raised again on the job's thread
                errors.append(exc)
                stop.set()
            finally:
                if borrowed:
                    self._scheduler._give_back(1)

        extra = self._scheduler._borrow() if self._scheduler is not None else 0
        lanes = [threading.Thread(target=lane, args=(True,), name=f"quadsim-{self.name}-{k}", daemon=True)
                 for k in range(extra)]
        for t in lanes:
            t.start()
        lane(False)
        for t in lanes:
            t.join()
        if errors:
            raise errors[0]
        return None if stop.is_set() else out

    @contextlib.contextmanager
    def _cores(self):
        """The numba threads of one chunk: the job's own core and those it may borrow."""
        if self._scheduler is None:
            yield 1
            return
        extra = self._scheduler._borrow()
        try:
            yield 1 + extra
        finally:
            self._scheduler._give_back(extra)


class JobBackend:
    """A `quadsim.studies.sweep`-style backend that flies a job's batches in its chunks (for
    `quadsim.studies.tune`: each generation pauses for interactive runs between chunks and is
    flown whole even after a cancel, which the tuner sees before its next generation)."""

    def __init__(self, job: Job):
        self.job = job

    def metrics(self, scenario, gains: Sequence, run_indices: Sequence[int]) -> list[Metrics]:
        return self.job.batch(scenario, gains=gains, run_indices=run_indices, stop_on_cancel=False)

    def close(self) -> None:
        pass
