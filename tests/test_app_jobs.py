"""The server-wide job scheduler (app/jobs.py, app/job.py): a tab's interactive run goes ahead of every job,
a queued job knows (and its folder shows) its place, cancel works queued and running, the pool
never runs more jobs than it has workers nor asks for more numba threads than there are cores,
and closing a tab cancels its jobs. The checks are of order and state, never of speed."""

from __future__ import annotations

import os
import threading
import time

import pytest
from apphelpers import new_session, wait_for
from headless import HeadlessClient

import quadsim_app.job as job_module
from quadsim_app.job import CANCELLED, DONE, FAILED, QUEUED, RUNNING, InteractiveGate, Job, ordinal
from quadsim_app.jobs import Scheduler
from quadsim_app.worker import Worker


@pytest.fixture
def scheduler():
    made = []

    def make(workers: int | None = None) -> Scheduler:
        made.append(Scheduler(workers))
        return made[-1]

    yield make
    for s in made:
        s.close()


def blocking_job(release: threading.Event, started: threading.Event | None = None, name: str = "blocker") -> Job:
    def work(job):
        if started is not None:
            started.set()
        assert release.wait(30)
        return name

    return Job(work, name=name)


def test_ordinals():
    assert [ordinal(n) for n in (1, 2, 3, 4, 11, 12, 13, 21, 22, 101, 111)] == [
        "1st", "2nd", "3rd", "4th", "11th", "12th", "13th", "21st", "22nd", "101st", "111th"]


def test_an_interactive_run_goes_ahead_of_every_job(scheduler):
    sched = scheduler(1)
    events: list[tuple] = []  # in the order they happened (list.append is atomic)
    first_chunk = threading.Event()

    def batch(job):
        for i in range(400):
            if not job.proceed():
                return i
            events.append(("chunk", job.name, sched.interactive.held))
            first_chunk.set()
            time.sleep(0.002)
        return 400

    running = sched.submit(Job(batch, name="running"))
    queued = sched.submit(Job(batch, name="queued"))
    assert first_chunk.wait(10)
    release, in_flight = threading.Event(), threading.Event()

    def compute(scenario):
        in_flight.set()
        assert release.wait(10)
        return f"run of {scenario}"

    def apply(request, result, error):
        events.append(("applied", result, running.state, queued.state))

    worker = Worker(apply, compute=compute, gate=sched.interactive, name="test-worker")
    try:
        worker.submit("the slider's scenario")
        assert in_flight.wait(10)
        time.sleep(0.2)  # room for a hundred chunks, if the gate did not hold them
        assert running.state == RUNNING and queued.state == QUEUED and queued.place == 1
        release.set()
        assert worker.wait_idle(10)
        assert sched.interactive.held == 0  # idle: the worker let go of the gate
        assert running.wait(30) and queued.wait(30)
    finally:
        release.set()
        worker.close()
    applied = [e for e in events if e[0] == "applied"]
    assert applied == [("applied", "run of the slider's scenario", RUNNING, QUEUED)]
    # while the interactive run was pending, computed and drawn no chunk started (but at most the
    # one already past its proceed() when the run was asked for), and the queued job had not started
    assert sum(1 for e in events if e[0] == "chunk" and e[2]) <= 1
    k = events.index(applied[0])
    assert all(e[1] == "running" for e in events[:k] if e[0] == "chunk")
    assert running.state == queued.state == DONE and running.result == queued.result == 400


def test_a_queued_job_knows_its_place_and_is_told_when_it_moves(scheduler):
    sched = scheduler(1)
    release, started = threading.Event(), threading.Event()
    places: dict[str, list] = {"b": [], "c": [], "d": []}
    try:
        sched.submit(blocking_job(release, started))
        assert started.wait(10)
        queued = {n: sched.submit(Job(lambda job, n=n: n, name=n,
                                      on_update=lambda job, n=n: places[n].append((job.state, job.place))))
                  for n in "bcd"}
        assert [queued[n].place for n in "bcd"] == [1, 2, 3]
        assert queued["c"].queue_text() == "queued: 2nd"
        queued["b"].cancel()
        assert queued["b"].state == CANCELLED and queued["b"].place == 0 and queued["b"].queue_text() == ""
        assert (queued["c"].place, queued["d"].place) == (1, 2)
        assert sched.queued == [queued["c"], queued["d"]]
        # told of each move (a handler reads the job's state as it is when the notice arrives)
        wait_for(lambda: len(places["d"]) >= 2 and places["d"][-1] == (QUEUED, 2), 10, "d told it moved up")
        assert len(places["c"]) >= 2 and places["c"][-1] == (QUEUED, 1)
        release.set()
        assert queued["c"].wait(10) and queued["d"].wait(10)
        assert queued["c"].result == "c" and queued["d"].result == "d"
        assert places["d"][-1][0] != QUEUED  # told of its start too
    finally:
        release.set()


def test_cancel_a_queued_and_a_running_job(scheduler):
    sched = scheduler(1)
    ran, done = [], []
    chunk = threading.Event()

    def loop(job):
        ran.append(job.name)
        while job.proceed():
            chunk.set()
            time.sleep(0.002)
        return "stopped"

    running = sched.submit(Job(loop, name="running", on_done=lambda job: done.append((job.name, job.state))))
    queued = sched.submit(Job(loop, name="queued", on_done=lambda job: done.append((job.name, job.state))))
    assert chunk.wait(10)
    queued.cancel()
    assert queued.state == CANCELLED and queued.wait(10)
    running.cancel()
    assert running.wait(10)
    assert running.state == CANCELLED and running.result == "stopped"
    assert ran == ["running"]  # the queued job never ran
    assert done == [("queued", CANCELLED), ("running", CANCELLED)]  # each told once
    # a job cancelled while it waits for the interactive gate stops waiting
    with sched.interactive:
        waiting = sched.submit(Job(loop, name="waiting"))
        waiting.cancel()
        assert waiting.wait(10) and waiting.state == CANCELLED
    assert ran == ["running"]


def test_a_replaced_job_leaves_its_place_to_the_new_one(scheduler):
    sched = scheduler(1)
    release, started = threading.Event(), threading.Event()
    try:
        sched.submit(blocking_job(release, started))
        assert started.wait(10)
        a = sched.submit(Job(lambda job: "a", name="a"))
        old = sched.submit(Job(lambda job: "old", name="old"))
        c = sched.submit(Job(lambda job: "c", name="c"))
        new = sched.submit(Job(lambda job: "new", name="new"), replace=old)
        assert old.state == CANCELLED and sched.queued == [a, new, c] and new.place == 2
        release.set()
        assert new.wait(10) and new.result == "new" and old.result is None
    finally:
        release.set()


def test_a_failing_job_is_failed_and_the_pool_goes_on(scheduler):
    sched = scheduler(1)

    def bad(job):
        raise ValueError("runs: expected 2 … 200, got 1")

    def worse(job):
        raise RuntimeError("boom")

    a, b, c = sched.submit(Job(bad)), sched.submit(Job(worse)), sched.submit(Job(lambda job: 42))
    assert a.wait(10) and b.wait(10) and c.wait(10)
    assert (a.state, a.error) == (FAILED, "runs: expected 2 … 200, got 1")
    assert (b.state, b.error) == (FAILED, "RuntimeError: boom")
    assert (c.state, c.result) == (DONE, 42)


def test_the_pool_runs_at_most_its_workers_and_never_more_threads_than_cores(scheduler, monkeypatch):
    cores = os.cpu_count() or 1
    sched = scheduler(2)
    assert sched.workers == min(2, cores) and sched.cores == cores
    lock = threading.Lock()
    active = {"jobs": 0, "threads": 0}
    seen = {"jobs": 0, "threads": 0}

    class Batch:
        def __init__(self, n):
            self.metrics = (None,) * n

    def fake_batch(scenario, *, gains=None, run_indices, threads):
        with lock:
            active["threads"] += threads
            seen["threads"] = max(seen["threads"], active["threads"])
        time.sleep(0.003)
        with lock:
            active["threads"] -= threads
        return Batch(len(run_indices))

    monkeypatch.setattr(job_module, "simulate_batch", fake_batch)
    monkeypatch.setattr(job_module, "batch_ready", lambda scenario: True)  # the fake needs no compiled kernel

    def work(job):
        with lock:
            active["jobs"] += 1
            seen["jobs"] = max(seen["jobs"], active["jobs"])
        try:
            return len(job.batch(None, run_indices=range(60)))
        finally:
            with lock:
                active["jobs"] -= 1

    submitted = [sched.submit(Job(work, name=f"j{i}")) for i in range(8)]
    assert all(j.wait(60) for j in submitted)
    assert [j.result for j in submitted] == [60] * 8
    assert seen["jobs"] <= sched.workers and sched.max_running <= sched.workers
    assert seen["threads"] <= cores  # a job alone borrows the free cores, never more
    seen["threads"] = 0
    alone = sched.submit(Job(lambda job: len(job.batch(None, run_indices=range(20))), name="alone"))
    assert alone.wait(30) and alone.result == 20
    assert seen["threads"] == cores  # a job alone: every core


def test_map_keeps_the_order_uses_the_jobs_cores_and_stops_on_cancel(scheduler):
    sched = scheduler()
    lock = threading.Lock()
    active, seen = [0], [0]

    def square(i):
        with lock:
            active[0] += 1
            seen[0] = max(seen[0], active[0])
        time.sleep(0.002)
        with lock:
            active[0] -= 1
        return i * i

    squares = sched.submit(Job(lambda job: job.map(square, range(40))))
    assert squares.wait(30) and squares.result == [i * i for i in range(40)]
    assert seen[0] <= sched.cores
    started = threading.Event()

    def slow(i):
        started.set()
        time.sleep(0.005)
        return i

    endless = sched.submit(Job(lambda job: job.map(slow, range(100_000))))
    assert started.wait(10)
    endless.cancel()
    assert endless.wait(30) and endless.state == CANCELLED and endless.result is None

    def bad(i):
        if i == 3:
            raise ValueError("item 3: no run")
        return i

    failing = sched.submit(Job(lambda job: job.map(bad, range(10))))
    assert failing.wait(30) and (failing.state, failing.error) == (FAILED, "item 3: no run")


def test_a_worker_holds_the_gate_from_submit_until_idle():
    gate = InteractiveGate()
    release = threading.Event()
    worker = Worker(lambda *_: None, compute=lambda sc: release.wait(10), gate=gate, name="gated")
    try:
        assert gate.held == 0
        worker.submit("a")
        worker.submit("b")  # a second pending request: still one tab holding the gate
        assert gate.held == 1
        release.set()
        assert worker.wait_idle(10) and gate.held == 0
        release.clear()
        worker.submit("c")
        assert gate.held == 1
    finally:
        worker.close()
    assert gate.held == 0  # closing lets go too
    release.set()


def test_close_never_hangs_on_a_stuck_job(scheduler):
    sched = scheduler(1)
    started = threading.Event()
    stuck = sched.submit(blocking_job(threading.Event(), started, "stuck"))
    assert started.wait(10)
    closer = threading.Thread(target=sched.close, kwargs={"timeout": 0.2})
    closer.start()
    closer.join(10)
    assert not closer.is_alive() and stuck.cancelled
    assert all(t.daemon for t in threading.enumerate() if t.name.startswith("quadsim-jobs"))
    late = sched.submit(Job(lambda job: 1))
    assert late.state == CANCELLED  # a closed scheduler takes no more work


# ---- in the app: the folders show their place; a closed tab's jobs are cancelled ----------------


def fill_pool(app, leave_free: int = 0) -> threading.Event:
    """Occupy all but `leave_free` workers of the server's pool with jobs that wait for the returned event."""
    release = threading.Event()
    for i in range(app.scheduler.workers - leave_free):
        started = threading.Event()
        app.scheduler.submit(blocking_job(release, started, f"blocker-{i}"))
        assert started.wait(30)
    return release


def open_tab(app, clients: list):
    before = set(app.sessions)
    clients.append(HeadlessClient(app.port))
    return new_session(app, before)


def test_run_1000_shows_its_place_in_the_queue_and_moves_up(app):
    clients: list = []
    release = threading.Event()
    try:
        s1, s2 = open_tab(app, clients), open_tab(app, clients)
        release = fill_pool(app)
        s1.montecarlo.big_button.value = True
        s2.montecarlo.big_button.value = True
        j1, j2 = s1.montecarlo.big_job, s2.montecarlo.big_job
        assert (j1.state, j1.place, j2.state, j2.place) == (QUEUED, 1, QUEUED, 2)
        wait_for(lambda: s2.montecarlo.big_md.content == "1000 runs: queued: 2nd", 10, "the 2nd place shown")
        wait_for(lambda: s1.montecarlo.big_md.content == "1000 runs: queued: 1st", 10, "the 1st place shown")
        assert s1.montecarlo.big_progress.visible and s1.montecarlo.big_cancel.visible
        s1.montecarlo.big_cancel.value = True  # the first leaves the queue: the second moves up
        wait_for(lambda: s1.montecarlo.big_job is None, 10, "the cancelled job's folder")
        assert "cancelled" in s1.montecarlo.big_md.content and not s1.montecarlo.big_progress.visible
        assert j1.state == CANCELLED and j2.place == 1
        wait_for(lambda: s2.montecarlo.big_md.content == "1000 runs: queued: 1st", 10, "the new place shown")
        release.set()
        wait_for(lambda: s2.montecarlo.big_job is None, 120, "the 1000 runs")
        mc = s2.montecarlo.big_result
        assert j2.state == DONE and mc is not None and len(mc.metrics) == 1000
        assert "1000 runs" in s2.montecarlo.big_md.content
    finally:
        release.set()
        for c in clients:
            c.close()


def test_closing_a_tab_cancels_its_queued_and_running_jobs(app):
    clients: list = []
    release = threading.Event()
    try:
        s = open_tab(app, clients)
        release = fill_pool(app, leave_free=1)  # the tab's first job runs, the next one waits
        s.montecarlo.big_button.value = True
        big = s.montecarlo.big_job
        wait_for(lambda: big.state == RUNNING, 30, "the 1000 runs to start")
        assert s.compare.fly_all() > 0
        compare = s.compare.job
        assert compare.state == QUEUED and set(app.scheduler.jobs(s)) == {big, compare}
        clients[0].close()
        wait_for(lambda: compare.state == CANCELLED, 20, "the queued job to be cancelled")
        assert s.closed and s.client.client_id not in app.sessions
        assert big.wait(30) and big.state == CANCELLED and big.result is None  # running: stopped between chunks
        assert app.scheduler.jobs(s) == []
    finally:
        release.set()
        for c in clients:
            c.close()


# ---- Run 1000: progress from the first chunk, a build said, a cancelled run's leftovers labelled ----


class _Batch:
    def __init__(self, n):
        self.metrics = [object()] * n


def test_a_chunk_that_builds_the_batch_kernel_says_so_and_the_first_chunk_stays_short(scheduler, monkeypatch):
    sched = scheduler(1)
    built = threading.Event()
    sizes: list[int] = []
    notes: list[str] = []

    def fake_batch(scenario, *, gains=None, run_indices, threads):
        if not built.is_set():  # the first chunk "compiles" until its note has been delivered twice
            wait_for(lambda: len([n for n in notes if "compiling" in n]) >= 2, 20, "the build note")
            built.set()
        sizes.append(len(run_indices))
        return _Batch(len(run_indices))

    monkeypatch.setattr(job_module, "simulate_batch", fake_batch)
    monkeypatch.setattr(job_module, "batch_ready", lambda sc: built.is_set())
    monkeypatch.setattr(job_module, "BUILD_NOTE_EVERY_S", 0.05)
    chunks: list[int] = []

    def work(job):
        return job.batch("scenario", run_indices=range(100), on_chunk=lambda n: (chunks.append(n), job.report(n / 100)))

    job = sched.submit(Job(work, on_update=lambda j: notes.append(j.note)))
    assert job.wait(30) and job.state == DONE and len(job.result) == 100
    building = [n for n in notes if n]
    assert building and all(n.startswith("compiling the batch simulator") for n in building)
    assert job.note == ""  # said only while it built
    assert sizes[0] == job_module.FIRST_CHUNK  # a build is not a measurement: the first chunk stays short
    assert chunks[0] == job_module.FIRST_CHUNK and chunks[-1] == 100 and job.progress == 1.0  # from the first chunk on


def test_run_1000_progress_moves_before_the_job_ends_and_a_cancel_labels_the_histogram(app):
    from quadsim_app.montecarlo import BIG_RUNS, histogram_display

    clients: list = []
    try:
        s = open_tab(app, clients)
        mc = s.montecarlo
        seen: list[tuple[str, float]] = []
        original = mc._big_update

        pause = threading.Event()  # set: hold the jobs at their next chunk once this one has progressed

        def record(job):
            original(job)
            seen.append((job.state, mc.big_progress.value))
            if pause.is_set() and job.progress > 0 and not gate_held.is_set():
                app.scheduler.interactive.enter()  # as a tab's pending run does: the job waits at its next chunk
                gate_held.set()

        gate_held = threading.Event()

        mc._big_update = record  # start_big hands the folder's handler to the job
        mc.big_button.value = True
        job = mc.big_job
        wait_for(lambda: mc.big_job is None, 300, "the 1000 runs")
        assert job.state == DONE and len(mc.big_result.metrics) == BIG_RUNS
        running = [p for state, p in seen if state == RUNNING]
        first_chunk = 100.0 * job_module.FIRST_CHUNK / BIG_RUNS
        assert first_chunk in running  # the bar moves with the first chunk
        assert any(0.0 < p < 100.0 for p in running) and running == sorted(running)
        assert mc.histogram.visible and "Run 1000 of the drawn scenario (finished" in mc.histogram.title
        first = mc.big_result

        pause.set()
        mc.big_button.value = True  # a second Run 1000, cancelled once it has started
        assert gate_held.wait(120), "the second run never progressed"
        try:
            wait_for(lambda: "previous 1000 runs of this scenario" in mc.big_md.content, 10, "the label while it flies")
            mc.big_cancel.value = True
            wait_for(lambda: mc.big_job is None, 60, "the cancelled job's folder")
        finally:
            app.scheduler.interactive.leave()
        text = mc.big_md.content
        assert "cancelled after" in text and "not kept" in text
        assert "The histogram shows the previous 1000 runs of this scenario (finished" in text
        assert mc.big_result is first and mc.histogram.visible and "(finished" in mc.histogram.title
        x, y, _ = histogram_display(first.mse_m2)
        assert (mc.histogram.data[0] == x).all() and (mc.histogram.data[1] == y).all()
    finally:
        for c in clients:
            c.close()
