"""Auto-tuning (quadsim.studies.tune, `quadsim tune`) and sweeps on dask (quadsim.studies.sweep, `quadsim sweep`):
seeded, reproducible, and identical wherever the runs go."""

import json
import math
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import quadsim as q
from quadsim import files
from quadsim.cli import main
from quadsim.simulation.batch import simulate_batch
from quadsim.studies.sweep import DaskBackend, LocalBackend, parse_vary, sweep
from quadsim.studies.tune import DIVERGED_COST, costs, robust_scenarios, run_cost, search_space, tune

SHORT = q.SimConfig(max_time_s=12.0)


def test_search_space_comes_from_the_gains_metadata():
    pd = search_space(q.PDGains())
    assert [d.name for d in pd[:3]] == ["kp_pos[0]", "kp_pos[1]", "kp_pos[2]"] and len(pd) == 12
    assert (pd[0].lo, pd[0].hi, pd[0].log) == (0.0, 60.0, False)
    lqr = search_space(q.LQRGains())
    assert len(lqr) == 16 and all(d.log for d in lqr) and lqr[0].lo == 1e-3 and lqr[-1].hi == 1e3
    se3 = search_space(q.SE3Gains())
    assert len(se3) == 12 and all(d.log and d.lo > 0 for d in se3)


def test_cost_penalises_divergence_and_saturation():
    good = q.simulate(q.Scenario()).metrics
    assert run_cost(good) == good.mse_m2
    lat = q.simulate(q.Scenario(disturbance=q.Disturbance(latency_s=0.02))).metrics  # saturating limit cycle
    assert run_cost(lat) == pytest.approx(lat.mse_m2 * (1 + 20 * lat.rotor_limit_fraction))
    bad = q.simulate(q.Scenario(gains=q.PDGains(kd_att=(0.0, 0.0, 60.0)), config=SHORT)).metrics  # undamped
    assert bad.status == "diverged" and run_cost(bad) == DIVERGED_COST


def test_tune_improves_is_seeded_and_reports_a_reproducible_mse():
    sc = q.Scenario(config=SHORT)
    a = tune(sc, budget=120, seed=3)
    b = tune(sc, budget=120, seed=3)
    assert a.best_gains == b.best_gains and a.history == b.history  # seeded: the same search
    assert 120 - 22 < a.evaluations <= 120 and a.best_cost < a.start_cost / 3  # whole generations of 22
    assert a.best_mse_m2 == q.simulate(sc.with_(gains=a.best_gains)).metrics.mse_m2
    assert [h[1] for h in a.history] == sorted((h[1] for h in a.history), reverse=True)  # best so far
    r = tune(sc, budget=60, method="random", seed=3)
    assert r.evaluations == 60 and r.method == "random"  # random search uses the budget to the last run


def test_robust_objective_uses_common_random_numbers_and_stops_on_request():
    sc = q.Scenario(config=SHORT, disturbance=q.Disturbance.preset("outdoor-light"))
    c = costs(sc, [q.PDGains(), q.PDGains()], objective="robust-mean", runs=4)
    assert c[0] == c[1]  # the same streams and plants for every candidate
    mses = [simulate_batch(s, run_indices=[r]).metrics[0] for r, s in enumerate(robust_scenarios(sc, 4))]
    assert c[0] == pytest.approx(np.mean([run_cost(m) for m in mses]), rel=1e-12)
    calls = []
    res = tune(sc, objective="robust-p95", budget=1000, runs=4, seed=0, should_stop=lambda: len(calls) >= 2,
               on_generation=calls.append)
    assert res.stopped and res.evaluations < 1000 and len(calls) == 2
    mse = [simulate_batch(s.with_(gains=res.best_gains), run_indices=[r]).mse_m2[0]
           for r, s in enumerate(robust_scenarios(sc, 4))]
    assert res.best_mse_m2 == pytest.approx(np.percentile(mse, 95), rel=1e-12)


def test_bad_tuning_requests_name_the_field():
    with pytest.raises(ValueError, match="objective"):
        tune(q.Scenario(), objective="fastest")
    with pytest.raises(ValueError, match="budget"):
        tune(q.Scenario(), budget=0)
    with pytest.raises(ValueError, match="method"):
        tune(q.Scenario(), method="grid")
    with pytest.raises(ValueError, match="sigma"):
        tune(q.Scenario(), sigma=0.0)
    with pytest.raises(ValueError, match="seed"):
        tune(q.Scenario(), seed=2**40)


def test_cli_tune_writes_a_file_that_run_and_montecarlo_reproduce(tmp_path, capsys):
    out = tmp_path / "tuned.toml"
    assert main(["tune", "--trajectory", "circle", "--max-time", "12", "--budget", "60", "--json", "-o",
                 str(out)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(("best_mse_m2", "evaluations", "wall_s", "objective", "gains")) <= set(d)
    assert main(["run", "--gains", str(out), "--max-time", "12", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mse_m2"] == d["best_mse_m2"]
    # options a gains file cannot carry (start, stop, plant errors): the scenario file beside it
    assert main(["tune", "--start", "0,0,0", "--stop", "1,0,0", "--mass-error", "10", "--max-time", "12",
                 "--budget", "30", "--json", "-o", str(out)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert main(["run", "--scenario", d["scenario_file"], "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mse_m2"] == d["best_mse_m2"]
    rob = tmp_path / "robust.toml"
    assert main(["tune", "--objective", "robust-mean", "--disturbance", "indoor", "--runs", "3", "--budget", "30",
                 "--max-time", "12", "--json", "-o", str(rob)]) == 0
    d = json.loads(capsys.readouterr().out)
    sc = files.load_scenario(d["scenario_file"])  # the robust cost: run r on the r-th drawn plant
    mse = [simulate_batch(s, run_indices=[r]).mse_m2[0] for r, s in enumerate(robust_scenarios(sc, 3))]
    assert np.mean(mse) == pytest.approx(d["best_mse_m2"], rel=1e-12)
    # a calm world's robust runs differ by their plants; the pre-stage's flights count
    assert main(["tune", "--objective", "robust-mean", "--runs", "2", "--budget", "4", "--warm-start", "21",
                 "--max-time", "12", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["warm_start_evaluations"] == 21 and d["runs_flown"] == 2 * d["evaluations"] + 21  # 1 + 20 (a generation)
    assert main(["tune", "--objective", "robust-mean", "--warm-start", "1"]) == 2
    assert "--warm-start" in capsys.readouterr().err


def test_sweep_grid_rows_and_files(tmp_path):
    sc = q.Scenario(config=SHORT)
    res = sweep(sc, [parse_vary("pd.kp_pos[0]=4:8:3"), parse_vary("kd_pos[0]=5:7:2")], seeds=2)
    assert res.runs == 12 and list(res.columns["seed"][:4]) == [0, 1, 0, 1]
    assert list(res.columns["pd.kp_pos[0]"][::4]) == [4.0, 6.0, 8.0]
    g = q.PDGains(kp_pos=(6.0, 9.0, 18.5), kd_pos=(7.0, 7.0, 22.0))
    i = 6  # kp 6, kd 7, seed 0
    assert res.columns["mse_m2"][i] == q.simulate(sc.with_(gains=g)).metrics.mse_m2
    res.write(tmp_path / "r.parquet")
    import pyarrow.parquet as pq

    t = pq.read_table(tmp_path / "r.parquet")
    assert t.num_rows == 12 and t.column("mse_m2").to_pylist() == list(res.columns["mse_m2"])
    res.write(tmp_path / "r.csv")
    assert (tmp_path / "r.csv").read_text().count("\n") == 13
    rnd = sweep(sc, [parse_vary("kp_pos[0]=1:10:1"), parse_vary("kd_pos[2]=1:100:1:log")], random=5)
    assert rnd.runs == 5 and np.all((rnd.columns["pd.kd_pos[2]"] >= 1) & (rnd.columns["pd.kd_pos[2]"] <= 100))
    for bad, match in (("pd.kp_pos[3]=1:2:2", "index 3"), ("lqr.q_diag[0]=1:2:2", "flies pd"),
                       ("pd.gain[0]=1:2:2", "no gain vector"), ("pd.kp_pos[0]=1:2", "LO:HI:N")):
        with pytest.raises(ValueError, match=match):
            sweep(sc, [parse_vary(bad)])
    huge = [parse_vary(f"kp_pos[{i}]=1:2:100000") for i in range(3)]  # refused before any grid is built
    with pytest.raises(ValueError, match="runs exceed the limit"):
        sweep(sc, huge)
    with pytest.raises(ValueError, match="runs exceed the limit"):
        sweep(sc, huge[:1], random=10**11)


@pytest.mark.cluster
def test_a_local_dask_cluster_gives_the_in_process_results():
    sc = q.Scenario(config=SHORT, disturbance=q.Disturbance.preset("indoor"))
    vary = [parse_vary("pd.kp_pos[1]=5:13:5"), parse_vary("pd.kd_pos[1]=4:10:4")]
    local = sweep(sc, vary, seeds=3, backend=LocalBackend())
    backend = DaskBackend(workers=2, chunk=7)
    try:
        assert len(backend.client.scheduler_info()["workers"]) == 2
        remote = sweep(sc, vary, seeds=3, backend=backend)
        mc = q.montecarlo(sc, runs=10, backend=backend)
    finally:
        backend.close()
    for k in local.columns:
        np.testing.assert_array_equal(local.columns[k], remote.columns[k])
    np.testing.assert_array_equal(mc.mse_m2, q.montecarlo(sc, runs=10).mse_m2)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.cluster
def test_sweep_through_a_separate_scheduler_and_worker(tmp_path):
    port = _free_port()
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    procs = [subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        addr = f"tcp://127.0.0.1:{port}"
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nthreads", "1",
                                       "--no-dashboard", "--host", "127.0.0.1"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        out = tmp_path / "s.csv"
        deadline = time.time() + 60
        while True:  # the scheduler takes a moment to listen
            p = subprocess.run([sys.executable, "-m", "quadsim", "sweep", "--vary", "pd.kp_pos[0]=5:9:3", "--seeds",
                                "2", "--disturbance", "indoor", "--max-time", "12", "--scheduler", addr, "--out",
                                str(out), "--json"], capture_output=True, text=True, timeout=600)
            if p.returncode == 0 or time.time() > deadline:
                break
            time.sleep(2)
        assert p.returncode == 0, p.stderr
        d = json.loads(p.stdout)
        assert d["runs"] == 6 and d["runs_per_s"] > 0
        rows = out.read_text().splitlines()
        head, row = rows[0].split(","), rows[4].split(",")  # kp 7, seed 1
        assert row[head.index("pd.kp_pos[0]")] == "7.0" and row[head.index("seed")] == "1"
        gains = tmp_path / "g.toml"
        gains.write_text(files.gains_to_toml(q.PDGains(kp_pos=(7.0, 9.0, 18.5))))
        p = subprocess.run([sys.executable, "-m", "quadsim", "run", "--gains", str(gains), "--disturbance", "indoor",
                            "--max-time", "12", "--run-index", "1", "--json"], capture_output=True, text=True,
                           timeout=300)
        assert p.returncode == 0, p.stderr
        assert json.loads(p.stdout)["mse_m2"] == float(row[head.index("mse_m2")])
        assert math.isfinite(float(row[head.index("mse_m2")]))
    finally:
        for pr in procs:
            pr.terminate()
        for pr in procs:
            pr.wait(timeout=30)
