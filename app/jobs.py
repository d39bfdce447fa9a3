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

import logging
import os
import queue
import threading
import time

from quadsim_app.job import CANCELLED, DONE, FAILED, NEW, QUEUED, RUNNING, InteractiveGate, Job

log = logging.getLogger(__name__)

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
