"""Measurements of the app (docs/internals.md §4.4; printed, never asserted):

    python benchmarks/bench_app.py [--startup N] [--tabs 5] [--no-browser] [--busy-tabs 12] [--changes 10]
    python benchmarks/bench_app.py --only-busy [--busy-tabs 12]

- startup: process start of `python -m quadsim_app --port 0` → first HTTP 200 of the page (median of N);
- latency: slider event → result pushed (server side; `Session.latencies_s`), median and p95, for a
  PD and an LQR drag at the browser's 20 Hz update rate and for a tight burst;
- busy: --busy-tabs headless tabs each start "Run 1000", then another tab's slider changes: the
  round trip (event → result drawn, `Session.latencies_s`) median and max over --changes changes,
  with the same tab's idle round trip before them (the goal with 12 busy tabs: ≤ 0.5 s);
- memory: RSS of a server process with --tabs headless-Chromium pages open (Playwright, software
  WebGL), and its CPU use while they play back.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the headless client lives with the tests
from headless import start_app_process  # noqa: E402

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-gpu-sandbox", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--disable-quic"]


def _stop(proc: subprocess.Popen) -> None:
    import signal

    proc.send_signal(signal.SIGINT)
    try:
        proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, max(0, math.ceil(q * len(xs)) - 1))]


def bench_startup(n: int) -> None:
    times = []
    with tempfile.TemporaryDirectory() as d:
        for _ in range(n):
            proc, _, t = start_app_process(d)
            times.append(t)
            _stop(proc)
    print(f"startup: process start -> first HTTP 200: median {statistics.median(times):.2f} s, "
          f"max {max(times):.2f} s over {n} starts")


def bench_latency() -> None:
    from headless import HeadlessClient

    import quadsim
    from quadsim_app.server import create_app

    with tempfile.TemporaryDirectory() as d:
        app = create_app("127.0.0.1", 0, exports_dir=d)
        try:
            if app.warmup_thread is not None:
                app.warmup_thread.join(300)  # measure the steady state, not the first seconds of warm-up
            client = HeadlessClient(app.port)
            (s,) = app.wait_for_sessions(1, 120)
            s.worker.wait_idle(180)

            def drag(slider, values, spacing_s):
                s.latencies_s.clear()
                n0 = s.worker.n_computed
                for v in values:
                    slider.value = v
                    if spacing_s:
                        time.sleep(spacing_s)
                s.worker.wait_idle(30)
                lat = [1e3 * x for x in s.latencies_s]
                return lat, s.worker.n_computed - n0

            pd = s.panel.controller["pd"].sliders[("kp_pos", 1)]
            lat, ran = drag(pd, [round(7.0 + 0.05 * i, 2) for i in range(60)], 0.05)
            print(f"latency PD diamond, 60 events at 20 Hz: median {statistics.median(lat):.1f} ms, "
                  f"p95 {_pct(lat, 0.95):.1f} ms ({ran} runs)")
            lat, ran = drag(pd, [round(9.0 + 0.05 * i, 2) for i in range(60)], 0.0)
            print(f"latency PD diamond, burst of 60 events: median {statistics.median(lat):.1f} ms, "
                  f"p95 {_pct(lat, 0.95):.1f} ms ({ran} runs for 60 events: latest wins)")
            s.panel.controller.set_gains(quadsim.LQRGains.preset("tuned"))
            s.worker.wait_idle(30)
            q = s.panel.controller["lqr"].handles("q_diag")[0]
            lat, ran = drag(q, [round(3.0 + 0.01 * i, 2) for i in range(60)], 0.05)
            print(f"latency LQR tuned diamond (re-design + run), 60 events at 20 Hz: median "
                  f"{statistics.median(lat):.1f} ms, p95 {_pct(lat, 0.95):.1f} ms ({ran} runs)")
            # a disturbed world: the nominal result must not wait for the 50-run Monte-Carlo bundle
            s.panel.controller.set_gains(quadsim.PDGains())
            for turbulence, what in (("none", "indoor noise (runs reach the goal, ~9 s)"),
                                     ("light", "light turbulence + indoor noise (runs time out, 30 s)")):
                s.panel.world.preset.value = "indoor"
                s.panel.world.turbulence.value = turbulence
                s.worker.wait_idle(30)
                s.montecarlo.wait_idle(60)
                s.montecarlo.latencies_s.clear()
                lat, ran = drag(pd, [round(7.0 + 0.05 * i, 2) for i in range(20)], 0.5)  # a change every 0.5 s
                s.montecarlo.wait_idle(60)
                mc = [1e3 * x for x in s.montecarlo.latencies_s]
                print(f"latency PD diamond, {what}, 20 events at 2 Hz: nominal median "
                      f"{statistics.median(lat):.1f} ms, p95 {_pct(lat, 0.95):.1f} ms; 50-run bundle drawn "
                      f"median {statistics.median(mc):.0f} ms, p95 {_pct(mc, 0.95):.0f} ms after the event "
                      f"({len(mc)} bundles)")
            client.close()
        finally:
            app.stop()


def bench_busy(tabs: int, changes: int) -> None:
    """Round trips of one tab's slider changes, idle and while `tabs` other tabs fly Run 1000."""
    from headless import HeadlessClient

    from quadsim_app.montecarlo import BIG_RUNS
    from quadsim_app.server import create_app

    with tempfile.TemporaryDirectory() as d:
        app = create_app("127.0.0.1", 0, exports_dir=d)
        clients = []
        try:
            if app.warmup_thread is not None:
                app.warmup_thread.join(300)
            clients.append(HeadlessClient(app.port))
            (probe,) = app.wait_for_sessions(1, 120)
            probe.worker.wait_idle(180)
            slider = probe.panel.controller["pd"].sliders[("kp_pos", 1)]

            def round_trips(first: float) -> list[float]:
                out = []
                for i in range(changes):
                    slider.value = round(first + 0.05 * i, 2)  # one change, as a browser event would
                    probe.worker.wait_idle(120)
                    out.append(probe.latencies_s[-1])
                    time.sleep(0.3)  # separate changes, not a drag
                return out

            probe.montecarlo.big_button.value = True  # the batch kernel loaded before the measurement
            while probe.montecarlo.big_job is not None:
                time.sleep(0.05)
            idle = round_trips(7.0)
            busy = []
            for _ in range(tabs):
                clients.append(HeadlessClient(app.port))
                busy = app.wait_for_sessions(len(clients), 120)
            busy = [s for s in busy if s is not probe]
            for s in busy:
                s.worker.wait_idle(180)
            for s in busy:
                s.montecarlo.big_button.value = True
            t0 = time.monotonic()
            loaded = round_trips(8.0)
            running, queued = len(app.scheduler.running), len(app.scheduler.queued)
            window = time.monotonic() - t0
            print(f"busy: {tabs} tabs each flying Run {BIG_RUNS} ({app.scheduler.workers} job workers, "
                  f"{app.scheduler.cores} cores; after the {changes} changes ({window:.1f} s) still {running} "
                  f"running, {queued} queued); another tab's slider change, event → result drawn: "
                  f"median {statistics.median(loaded):.3f} s, max {max(loaded):.3f} s; the same tab idle: "
                  f"median {statistics.median(idle):.3f} s, max {max(idle):.3f} s")
            for s in busy:
                s.montecarlo.cancel_big()
        finally:
            for c in clients:
                c.close()
            app.stop()


def _rss_mb(pid: int) -> tuple[float, float]:
    status = Path(f"/proc/{pid}/status").read_text()
    rss = int(re.search(r"VmRSS:\s+(\d+)", status).group(1)) / 1024
    hwm = int(re.search(r"VmHWM:\s+(\d+)", status).group(1)) / 1024
    return rss, hwm


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench_memory(tabs: int) -> None:
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        print(f"memory: skipped ({CHROMIUM} missing)")
        return
    exports = tempfile.mkdtemp()
    user_data = tempfile.mkdtemp()
    proc, url, _ = start_app_process(exports)
    try:
        time.sleep(3.0)  # background warm-up done
        print(f"memory: server RSS with no tab: {_rss_mb(proc.pid)[0]:.0f} MB")
        with sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(user_data, executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                                       headless=True, viewport={"width": 1280, "height": 800})
            pages = []
            for k in range(tabs):
                page = ctx.new_page()
                page.goto(url, timeout=120000)
                page.get_by_text(re.compile(r"MSE \S+ m²")).first.wait_for(timeout=120000)
                pages.append(page)
                if k == 0:
                    time.sleep(2.0)
                    print(f"memory: server RSS with 1 tab: {_rss_mb(proc.pid)[0]:.0f} MB")
            time.sleep(3.0)
            rss, hwm = _rss_mb(proc.pid)
            c0, t0 = _cpu_s(proc.pid), time.monotonic()
            time.sleep(5.0)
            cpu = (_cpu_s(proc.pid) - c0) / (time.monotonic() - t0)
            print(f"memory: server RSS with {tabs} tabs: {rss:.0f} MB (peak {hwm:.0f} MB); "
                  f"server CPU while {tabs} tabs play back: {100 * cpu:.0f} % of one core")
            ctx.close()
    finally:
        _stop(proc)
        shutil.rmtree(exports, ignore_errors=True)
        shutil.rmtree(user_data, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks/bench_app.py", description=__doc__.splitlines()[0])
    ap.add_argument("--startup", type=int, default=5, metavar="N", help="server starts to time (0: skip)")
    ap.add_argument("--tabs", type=int, default=5, help="browser tabs for the memory measurement (0: skip)")
    ap.add_argument("--no-browser", action="store_true", help="skip the Playwright memory measurement")
    ap.add_argument("--busy-tabs", type=int, default=12, metavar="N",
                    help="tabs flying Run 1000 while another tab's slider changes are timed (0: skip)")
    ap.add_argument("--changes", type=int, default=10, help="slider changes timed, idle and busy")
    ap.add_argument("--only-busy", action="store_true", help="only the busy-tabs measurement")
    ns = ap.parse_args(argv)
    if ns.only_busy:
        bench_busy(ns.busy_tabs, ns.changes)
        return 0
    if ns.startup:
        bench_startup(ns.startup)
    bench_latency()
    if ns.busy_tabs:
        bench_busy(ns.busy_tabs, ns.changes)
    if ns.tabs and not ns.no_browser:
        bench_memory(ns.tabs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
