"""Background jobs of every tab, on one server-wide scheduler (docs/internals.md §4.3).

A `Job` is work a control change must never wait for: the 1000-run Monte-Carlo, auto-tune, the
controller comparison, the Monte-Carlo bundle after each change, the margins over random plants.
The `Scheduler` (one per server, `app.server.App`) runs them on a bounded pool of worker threads,
one per core, first come first served; a job still waiting knows its place in the queue
(`Job.place`, shown by its folder as "queued: 3rd").

A tab's interactive run (the latest-wins worker that flies each control change, app/worker.py)
always goes ahead of every job. The worker holds the scheduler's `InteractiveGate` while a run is
pending or in flight; no queued job starts meanwhile, and a running job's work calls
`Job.proceed()` between chunks, which waits while the gate is held. Batch work runs in chunks short
enough (`CHUNK_S`) that a run asked for meanwhile waits for a core at most about that long.

The cores are counted: a running job holds one, and a batch chunk (`Job.batch`: numba threads,
`simulate_batch(threads=…)`) or a lane of `Job.map` borrows the free ones up to its share
(cores / running jobs), none while a queued job could start; so a job alone uses every core and
the jobs together never ask for more threads than there are cores.

Cancel works for a queued job (it leaves the queue) and a running one (its work sees
`proceed()` return False between chunks). Every notification of a job (`on_update`: its place,
its start, its progress; `on_done` once at the end) is delivered on one notifier thread, in the
order the changes happened, never under the scheduler's lock; a handler reads the job's current
state (`state`, `place`, `progress`, `result`, `error`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import threading
import time
from collections.abc import Callable, Sequence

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
        self._scheduler: Scheduler | None = None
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


class TabJobs:
    """One tab's view of the scheduler: its jobs are owned by the tab, so closing it cancels them."""

    def __init__(self, scheduler: Scheduler, owner):
        self.scheduler = scheduler
        self.owner = owner

    def submit(self, job: Job, *, replace: Job | None = None) -> Job:
        return self.scheduler.submit(job, owner=self.owner, replace=replace)

    def jobs(self) -> list[Job]:
        return self.scheduler.jobs(self.owner)

    def cancel_all(self) -> None:
        self.scheduler.cancel_owner(self.owner)


class Scheduler:
    """The server's job pool: `workers` threads (default one per core, at most one per core), a
    FIFO queue, the cores they share, the interactive gate every tab's worker holds, and one
    notifier thread for the jobs' handlers."""

    def __init__(self, workers: int | None = None, *, name: str = "quadsim-jobs"):
        self.cores = os.cpu_count() or 1
        self.workers = max(1, min(int(workers or self.cores), self.cores))
        self._free_cores = self.cores
        self.interactive = InteractiveGate()
        self.max_running = 0  # the most jobs that ever ran at once (never above `workers`)
        self._cond = threading.Condition()
        self._queue: list[Job] = []
        self._running: list[Job] = []
        self._closed = False
        self._notices: queue.SimpleQueue = queue.SimpleQueue()
        self._notifier = threading.Thread(target=self._deliver, name=f"{name}-notify", daemon=True)
        self._pool = [threading.Thread(target=self._serve, name=f"{name}-{i}", daemon=True)
                      for i in range(self.workers)]
        self._notifier.start()
        for t in self._pool:
            t.start()

    def tab(self, owner) -> TabJobs:
        return TabJobs(self, owner)

    # ---- submitting and cancelling -----------------------------------------------------------------

    def submit(self, job: Job, *, owner=None, replace: Job | None = None) -> Job:
        """Queue `job` (last in line). With `replace` (the same folder's previous job, superseded):
        that one is cancelled and, if it was still waiting, the new job takes its place."""
        with self._cond:
            if job.state != NEW:
                raise ValueError(f"{job!r} was submitted already")
            job._scheduler, job.owner = self, owner
            if self._closed:
                job._cancel.set()
                self._finish(job, CANCELLED)
                return job
            job.state = QUEUED
            if replace is not None and replace in self._queue:
                self._queue[self._queue.index(replace)] = job
                replace._cancel.set()
                self._finish(replace, CANCELLED)
                replace = None
            else:
                self._queue.append(job)
            self._renumber()
            self._cond.notify_all()
        if replace is not None:
            replace.cancel()
        return job

    def cancel_owner(self, owner) -> None:
        """Cancel every queued and running job of `owner` (a tab that closed)."""
        for job in self.jobs(owner):
            job.cancel()

    def jobs(self, owner=None) -> list[Job]:
        """The running, then the queued jobs (of `owner`, or all)."""
        with self._cond:
            return [j for j in (*self._running, *self._queue) if owner is None or j.owner is owner]

    @property
    def running(self) -> list[Job]:
        with self._cond:
            return list(self._running)

    @property
    def queued(self) -> list[Job]:
        with self._cond:
            return list(self._queue)

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Block until no job is queued or running and every notification is delivered."""
        deadline = time.monotonic() + timeout
        while True:
            jobs = self.jobs()
            if not jobs:
                delivered = threading.Event()
                self._notices.put((lambda _job, e=delivered: e.set(), None))
                return delivered.wait(max(0.0, deadline - time.monotonic()))
            if not jobs[0].wait(max(0.0, deadline - time.monotonic())):
                return False

    def close(self, timeout: float = 2.0) -> None:
        """Cancel every job and stop the threads (they are daemons: a job stuck in a long chunk
        never holds up the server's exit)."""
        with self._cond:
            self._closed = True
            jobs = [*self._running, *self._queue]
            self._cond.notify_all()
        for job in jobs:
            job.cancel()
        deadline = time.monotonic() + timeout
        for t in self._pool:
            if t is not threading.current_thread():
                t.join(max(0.0, deadline - time.monotonic()))
        self._notices.put(None)
        if self._notifier is not threading.current_thread():
            self._notifier.join(max(0.0, deadline - time.monotonic()))

    # ---- internals (the lock `_cond` is held where a docstring says so) --------------------------

    def _cancelled(self, job: Job) -> None:
        with self._cond:
            if job in self._queue:
                self._queue.remove(job)
                self._finish(job, CANCELLED)
                self._renumber()

    def _renumber(self) -> None:
        """Every queued job's place (lock held); each one that moved is notified."""
        for i, job in enumerate(self._queue, start=1):
            if job.place != i:
                job.place = i
                self._notify(job)

    def _finish(self, job: Job, state: str) -> None:
        """Mark the job finished and deliver its on_done (lock held or not: it only posts)."""
        job.state, job.place = state, 0
        self._notices.put((self._report_done, job))

    def _borrow(self) -> int:
        """Free cores a running job's chunk may use beside its own: up to its share, none while a
        queued job could start (it needs a core of its own)."""
        with self._cond:
            if self._startable():
                return 0
            share = max(1, self.cores // max(1, len(self._running)))
            extra = min(self._free_cores, share - 1)
            self._free_cores -= extra
            return extra

    def _core_wanted(self) -> bool:
        """A queued job could start: a borrowed core should come back."""
        with self._cond:
            return self._startable()

    def _startable(self) -> bool:
        """A queued job waits and a worker is idle (lock held)."""
        return bool(self._queue) and len(self._running) < self.workers

    def _give_back(self, cores: int) -> None:
        with self._cond:
            self._free_cores += cores
            self._cond.notify_all()

    def _notify(self, job: Job) -> None:
        if job.on_update is not None:
            self._notices.put((job.on_update, job))

    @staticmethod
    def _report_done(job: Job) -> None:
        try:
            if job.on_done is not None:
                job.on_done(job)
        finally:
            job._reported.set()

    def _deliver(self) -> None:
        while True:
            item = self._notices.get()
            if item is None:
                return
            fn, job = item
            try:
                fn(job)
            except Exception:
                log.exception("a job's handler failed (%r)", job)

    def _serve(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
            # A queued job keeps its place while interactive runs are pending: it starts after them.
            self.interactive.wait_clear()
            with self._cond:
                while not self._closed and self._queue and self._free_cores < 1:
                    self._cond.wait()  # a core lent to another job's chunk comes back within CHUNK_S
                if self._closed:
                    return
                if not self._queue:
                    continue
                job = self._queue.pop(0)
                job.state, job.place = RUNNING, 0
                self._free_cores -= 1
                self._running.append(job)
                self.max_running = max(self.max_running, len(self._running))
                self._renumber()
            self._notify(job)
            self._run(job)

    def _run(self, job: Job) -> None:
        state = DONE
        try:
            job.result = job.work(job)
        except ValueError as exc:
            job.error, state = str(exc), FAILED
        except Exception as exc:  # nothing a job raises may take a worker (or the server) down
            log.exception("job %s failed", job.name)
            job.error, state = f"{type(exc).__name__}: {exc}", FAILED
        if state == DONE and job.cancelled:
            state = CANCELLED
        with self._cond:
            self._running.remove(job)
            self._free_cores += 1
            self._finish(job, state)
            self._cond.notify_all()
