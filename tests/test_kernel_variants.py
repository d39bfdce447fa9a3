"""The kernel's compiled variants (quadsim/kernel/loop.py): one template per loop, specialised at
compile time per feature set. Each variant must fly the plain-Python path of the same source to
1e-12 m, hold only its own paths, compile on first use, and choose itself from the arguments."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import quadsim as q
from quadsim.kernel import loop
from quadsim.kernel.jit import specialise
from quadsim.kernel.layout import CTRL_LQR, CTRL_PD, N_ACC, N_STATE, no_recorder
from quadsim.simulation.batch import simulate_batch
from quadsim.simulation.packing import kernel_args, sample_reference, world_of

GAINS = {"pd": "q.PDGains()", "lqr": "q.LQRGains.preset('tuned')", "se3": "q.SE3Gains()"}
# a world that takes every disturbed path: constant wind, a gust, turbulence, sensor noise, latency
STORMY = ("q.Disturbance.preset('indoor').with_(wind_mps=(0.3, -0.2, 0.0), gust=q.Gust(amplitude_mps=(0.5, 0.0, 0.1),"
          " start_s=0.2, length_s=0.5), turbulence=q.Turbulence('light'), seed=5)")
WORLDS = {"calm": "q.Disturbance()", "disturbed": STORMY}
VEHICLES = {"ideal": "q.Vehicle()", "lag": "q.Vehicle(motor_lag_per_s=25.0)", "rotors": "q.Vehicle.preset('cf2x_T350')"}
CASES = [(c, w, m) for c in GAINS for w in WORLDS for m in VEHICLES]
QUICK = {("pd", "calm", "ideal"), ("pd", "disturbed", "ideal"), ("lqr", "calm", "ideal"), ("se3", "calm", "rotors")}

FLIGHTS = """
import json, quadsim as q
cases = {cases}
out = {{}}
for key, (gains, world, vehicle) in cases.items():
    sc = q.Scenario(gains=eval(gains), disturbance=eval(world), vehicle=eval(vehicle), trajectory=q.DiamondHelix(),
                    config=q.SimConfig(max_time_s=1.5))
    r = q.simulate(sc)
    out[key] = {{'pos': r.pos_m.tolist(), 'rpm': r.rotor_speed_rpm.tolist(), 'mse': r.metrics.mse_m2,
                 'effort': r.metrics.control_effort_N2s, 'n': r.metrics.n_samples}}
print(json.dumps(out))
"""


def _fly(cases: dict, plain: bool) -> dict:
    env = dict(os.environ, QUADSIM_NO_JIT="1" if plain else "0")
    out = subprocess.run([sys.executable, "-c", FLIGHTS.format(cases=cases)], env=env, capture_output=True,
                         text=True, timeout=900, check=True)
    return json.loads(out.stdout)


def _matrix(selected):
    cases = {"-".join(k): (GAINS[k[0]], WORLDS[k[1]], VEHICLES[k[2]]) for k in selected}
    plain, compiled = _fly(cases, plain=True), _fly(cases, plain=False)
    for key in cases:
        p, c = plain[key], compiled[key]
        assert p["n"] == c["n"] == 150, key
        np.testing.assert_allclose(np.array(c["pos"]), np.array(p["pos"]), rtol=0, atol=1e-12, err_msg=key)
        np.testing.assert_allclose(np.array(c["rpm"]), np.array(p["rpm"]), rtol=1e-12, atol=1e-9, err_msg=key)
        assert c["mse"] == pytest.approx(p["mse"], rel=1e-12), key
        assert c["effort"] == pytest.approx(p["effort"], rel=1e-12), key


def test_quick_variants_match_the_plain_python_path():
    _matrix(sorted(QUICK))


@pytest.mark.slow
def test_every_variant_matches_the_plain_python_path():
    """Each controller × calm/disturbed world × ideal motors/motor dynamics, recording: the
    compiled variant and the plain-Python run of the same template agree to 1e-12 m."""
    _matrix([k for k in CASES if k not in QUICK])


def _args(sc: q.Scenario):
    return kernel_args(sc), sc.initial_state()


def _fly_variant(v: loop.Variant, kargs: dict, x0: np.ndarray, **parts):
    x, acc = x0.copy(), np.zeros(N_ACC)
    loop.one_run(v, **parts)(x, **kargs, rec=no_recorder(), acc=acc)
    return x, acc


def test_a_variant_holds_only_its_own_paths():
    """What a variant leaves out is not in its compiled loop: the ideal-motor variant given a
    vehicle with motor dynamics flies as with ideal motors, the PD variant given LQR's id still runs
    PD's law, the pricing variant without the world's paths given a stormy world flies as in calm
    air."""
    sc = q.Scenario(trajectory=q.DiamondHelix(), config=q.SimConfig(max_time_s=1.0))
    kargs, x0 = _args(sc)
    v = loop.features(kargs["ctrl_id"], kargs["veh"])
    assert v == loop.Variant(CTRL_PD, lag=False) and v.name == "pd_ideal"
    x_calm, acc_calm = _fly_variant(v, kargs, x0)

    stormy = world_of(sc.with_(disturbance=eval(STORMY)))
    x, acc = _fly_variant(v, dict(kargs, world=stormy), x0, world=False)
    assert np.array_equal(x, x_calm) and np.array_equal(acc, acc_calm)
    x, acc = _fly_variant(v, dict(kargs, world=stormy), x0)
    assert not np.array_equal(x, x_calm)  # every real variant feels the storm

    lag_veh = q.Vehicle(motor_lag_per_s=10.0).packed()
    x, acc = _fly_variant(v, dict(kargs, veh=lag_veh, veh_model=lag_veh), x0)
    assert np.array_equal(x, x_calm) and np.array_equal(acc, acc_calm)
    x, acc = _fly_variant(v._replace(lag=True), dict(kargs, veh=lag_veh, veh_model=lag_veh), x0)
    assert not np.array_equal(x, x_calm)

    x, acc = _fly_variant(v, dict(kargs, ctrl_id=CTRL_LQR), x0)
    assert np.array_equal(x, x_calm)


def test_a_calm_world_flies_the_same_bits_with_or_without_the_world_s_paths():
    """The world's paths are tested at run time in every variant: in calm air they change no bit
    (against the pricing variant that leaves them out), recorded and in a batch."""
    sc = q.Scenario(trajectory=q.CircleHelix(), gains=q.SE3Gains(), config=q.SimConfig(max_time_s=2.0))
    kargs, x0 = _args(sc)
    v = loop.features(kargs["ctrl_id"], kargs["veh"])
    a = _fly_variant(v, kargs, x0)
    b = _fly_variant(v, kargs, x0, world=False)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    r = q.simulate(sc)
    batch = simulate_batch(sc, starts=[sc.start, sc.start])
    assert batch.metrics[0] == batch.metrics[1] == r.metrics
    assert np.array_equal(batch.final_state[0], r.final_state)


def test_features_choose_the_variant_and_bad_ids_are_refused():
    sc = q.Scenario()
    kargs = kernel_args(sc)
    assert loop.features(2, kargs["veh"]).name == "se3_ideal"
    veh = q.Vehicle(motor_lag_per_s=20.0).packed()
    assert loop.features(1, veh).name == "lqr_lag"
    assert loop.features(3, q.Vehicle.preset("cf2x_L250").packed()).name == "mellinger_rotors"
    with pytest.raises(ValueError, match="ctrl_id: unknown controller id 7"):
        loop.features(7, kargs["veh"])
    with pytest.raises(ValueError, match="veh_model: the controller's model and the plant"):
        loop.features(0, kargs["veh"], q.Vehicle.preset("cf2x_L250").packed())
    x = np.zeros((1, N_STATE))
    batch_args = {k: kargs[k] for k in ("veh", "veh_model", "ctrl_id", "ref", "loop", "world")}
    with pytest.raises(ValueError, match="rec: a batch records nothing"):
        loop.run_batch(x, **batch_args, gains_rows=kargs["gains"][None], stops=kargs["stop"][None],
                       streams=kargs["stream"][None], rec=no_recorder()._replace(store=True), x_final=x.copy(),
                       accs=np.zeros((1, N_ACC)))
    with pytest.raises(ValueError, match=r"constants: \['NOT_A_GLOBAL'\] are not globals"):
        specialise(loop._run_one, "x", NOT_A_GLOBAL=1)


LAZY = """
import json, os, quadsim
from quadsim.kernel import jit, loop
quadsim.simulate(quadsim.Scenario(config=quadsim.SimConfig(max_time_s=0.1)))
n1, b1 = loop.one_run.cache_info().currsize, loop.batch_run.cache_info().currsize
from quadsim.simulation.batch import simulate_batch
simulate_batch(quadsim.Scenario(config=quadsim.SimConfig(max_time_s=0.1)), starts=[(0, 0, 0), (0.1, 0, 0)])
n2, b2 = loop.one_run.cache_info().currsize, loop.batch_run.cache_info().currsize
quadsim.simulate(quadsim.Scenario(gains=quadsim.LQRGains(), config=quadsim.SimConfig(max_time_s=0.1)))
n3 = loop.one_run.cache_info().currsize
files = sorted(f for _, _, fs in os.walk(jit.cache_dir()) for f in fs if f.endswith('.nbi'))
print(json.dumps({'n': [n1, n2, n3], 'b': [b1, b2], 'files': files}))
"""


def test_variants_compile_on_first_use_and_are_cached_under_their_names():
    """A process that flies the default scenario builds one variant (no batch loop), a batch of the
    same scenario adds its batch loop around that variant (no second variant), a second controller
    adds one; each has its own entry in the disk cache, named after it."""
    out = subprocess.run([sys.executable, "-c", LAZY], capture_output=True, text=True, timeout=900, check=True)
    r = json.loads(out.stdout)
    assert (r["n"], r["b"]) == ([1, 1, 2], [0, 1])
    names = " ".join(r["files"])
    assert "_run_one__pd_ideal-" in names and "_run_one__lqr_ideal-" in names and "_run_batch__pd_ideal-" in names


@pytest.mark.parametrize("trajectory", [q.CircleHelix(), q.DiamondHelix(), q.FigureEight(), q.Hover(duration_s=2.0),
                                        q.Step(), q.MinimumSnap()], ids=lambda t: type(t).__name__)
def test_the_cached_sample_reference_is_the_evaluation_at_the_run_s_own_sample_times(trajectory):
    """simulate takes a Result's ref from one evaluation at every sample time of the longest
    run: bit for bit what evaluating at the run's own n sample times gives, for any n."""
    cfg = q.SimConfig(max_time_s=12.0)
    full = sample_reference(trajectory, cfg)
    for n in (1, 7, 333, 1024, len(full.t_s)):
        own = trajectory.evaluate(np.arange(n) * cfg.sample_s)
        for f in dataclasses.fields(own):
            assert np.array_equal(getattr(own, f.name), getattr(full, f.name)[:n]), (n, f.name)
    assert not full.pos_m.flags.writeable


READY = """
import json, quadsim
from quadsim.simulation.packing import kernel_ready
sc = quadsim.Scenario(gains=quadsim.SE3Gains(), config=quadsim.SimConfig(max_time_s=0.1))
before = kernel_ready(sc)
quadsim.simulate(sc)
print(json.dumps({'before': before, 'after': kernel_ready(sc),
                  'disturbed': kernel_ready(sc.with_(disturbance=quadsim.Disturbance(latency_s=0.002))),
                  'other': kernel_ready(sc.with_(vehicle=quadsim.Vehicle(motor_lag_per_s=20.0)))}))
"""


def test_kernel_ready_says_whether_the_next_run_starts_at_once():
    out = subprocess.run([sys.executable, "-c", READY], capture_output=True, text=True, timeout=900, check=True)
    assert json.loads(out.stdout) == {"before": False, "after": True, "disturbed": True, "other": False}


def test_warm_up_parts_share_out_every_variant_once_and_the_cli_runs_them_side_by_side(capsys):
    from quadsim.cli import main
    from quadsim.simulation.warmup import _todo

    whole = _todo(True, (0, 1))
    assert len(whole) == 11 and whole[0] == ("pd", "ideal")  # the default scenario's first
    parts = [_todo(True, (i, 3)) for i in range(3)]
    assert sorted(x for p in parts for x in p) == sorted(whole) and sum(map(len, parts)) == 11  # each once
    with pytest.raises(ValueError, match="part"):
        _todo(True, (2, 2))
    assert main(["warmup", "--jobs", "2"]) == 0  # the common variants, already built here: loaded
    assert "in 2 processes" in capsys.readouterr().out
    assert main(["warmup", "--part", "2/2"]) == 2 and "--part" in capsys.readouterr().err
