"""The measurement's two sources (quadsim.model.disturbance): the IMU's attitude and rates delayed
by latency_s, the position source's position and velocity by position_latency_s and held between
its updates at position_rate_hz; a world written with the old fields flies as it always did."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numerics
import numpy as np
import pytest
from old_meanings import MONTECARLO as OLD_MONTECARLO
from old_meanings import PATH as OLD_PATH
from old_meanings import compute as old_compute
from old_meanings import flight_cases as old_flight_cases
from old_meanings import montecarlo_metrics as old_montecarlo
from pinned import flight_record

import quadsim as q
from quadsim.kernel.rotation import euler_zxy_from_quat
from quadsim.model.disturbance import Disturbance
from quadsim.model.scenario import scenario_rule_errors
from quadsim.simulation.packing import world_of

SHORT = q.SimConfig(max_time_s=1.0)


def _fly(d: Disturbance, config: q.SimConfig = SHORT) -> q.Result:
    return q.simulate(q.Scenario(config=config, disturbance=d))


def _view(r) -> np.ndarray:
    """The true state of every sample as the measured series holds it (p, v, Z-X-Y angles, rates)."""
    return np.column_stack([r.pos_m, r.vel_mps, np.array([euler_zxy_from_quat(*qq) for qq in r.quat_wb]), r.omega_b])


# ---- the old meaning, kept ------------------------------------------------------------------------

def test_worlds_written_with_the_old_fields_fly_bit_for_bit_as_before():
    """Bit for bit where the numerics fingerprint is the recorded one; elsewhere every metric within
    the tolerance measured from nudged re-runs (tests/numerics.py)."""
    recorded = json.loads(OLD_PATH.read_text(encoding="utf-8"))
    mode, differ = numerics.pin_mode(recorded["environment"])
    if mode == "bit-exact":
        today = old_compute()
        numerics.report("old-field worlds", mode, "3 flights and a Monte-Carlo, every bit")
        assert today["flights"] == recorded["flights"]
        assert today["montecarlo"] == recorded["montecarlo"]
        return
    bad, worst = [], 0.0
    cases = {**{name: (sc, flight_record) for name, sc in old_flight_cases().items()},
             "montecarlo": (OLD_MONTECARLO, lambda s: {"metrics": old_montecarlo(s)})}
    for name, (sc, fly) in cases.items():
        if name == "montecarlo":
            want = {"metrics": recorded["montecarlo"]}
        else:
            want = {k: recorded["flights"][name][k] for k in ("metrics", "reason", "failure")}
        got, spread = numerics.spread_of(lambda s, sc=sc, fly=fly: json.loads(json.dumps(fly(s or sc))),
                                         lambda rng, sc=sc: numerics.nudge_scenario(sc, rng))
        c = numerics.compare(got, want, spread, floor_rel=30000 * numerics.EPS)
        bad += [f"{name}{m}" for m in c.mismatches]
        worst = max(worst, c.worst)
    numerics.report("old-field worlds", mode, f"3 flights and a Monte-Carlo, metrics, worst |Δ|/tolerance {worst:.2g} "
                    f"(fingerprint differs in {', '.join(differ)})")
    assert not bad, "\n".join(bad[:40])


def test_unset_sources_mean_what_one_latency_meant():
    d = Disturbance(noise_pos_m=0.01, noise_att_rad=0.003, latency_s=0.01)
    same = (d.with_(position_latency_s=0.01), d.with_(position_rate_hz=SHORT.inner_rate_hz),
            d.with_(position_latency_s=0.01, position_rate_hz=SHORT.inner_rate_hz))
    base = _fly(d)
    for other in same:
        r = _fly(other)
        np.testing.assert_array_equal(r.pos_m, base.pos_m)
        np.testing.assert_array_equal(r.measured, base.measured)
    assert d.position_delay_s == 0.01 and d.with_(position_latency_s=0.0).position_delay_s == 0.0


# ---- latencies and the held position ----------------------------------------------------------------

@pytest.mark.parametrize("att_ms, pos_ms", [(10, 30), (20, 0)])
def test_each_source_is_delayed_by_its_own_latency(att_ms, pos_ms):
    r = _fly(Disturbance(latency_s=att_ms / 1000.0, position_latency_s=pos_ms / 1000.0))
    view = _view(r)
    na, np_ = att_ms // 10, pos_ms // 10  # in 0.01 s samples
    np.testing.assert_allclose(r.measured[np_:, 0:6], view[:len(view) - np_, 0:6], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.measured[na:, 6:12], view[:len(view) - na, 6:12], rtol=0, atol=1e-12)
    # before the first delayed state exists the ring holds the start
    np.testing.assert_allclose(r.measured[:max(np_, 1), 0:3], np.tile(r.pos_m[0], (max(np_, 1), 1)), atol=1e-12)


def test_the_position_source_is_held_between_its_updates():
    # 50 Hz: an update every 20 inner updates (every second 0.01 s sample); attitude fresh every update
    r = _fly(Disturbance(position_rate_hz=50.0))
    view = _view(r)
    np.testing.assert_array_equal(r.measured[0::2, 0:6], view[0::2, 0:6])
    np.testing.assert_array_equal(r.measured[1::2, 0:6], view[0:-1:2, 0:6])
    np.testing.assert_allclose(r.measured[:, 6:12], view[:, 6:12], rtol=0, atol=1e-12)
    # the noise belongs to the source's update: held with it, a fresh draw at the next update
    n = _fly(Disturbance(position_rate_hz=50.0, noise_pos_m=0.01, noise_att_rad=0.002))
    np.testing.assert_array_equal(n.measured[1::2, 0:6], n.measured[0:-1:2, 0:6])
    assert np.all(n.measured[2::2, 0] != n.measured[0:-2:2, 0])
    assert np.all(np.diff(n.measured[:, 6]) != 0.0)  # attitude noise drawn at every update
    assert np.std(n.measured[0::2, 0:3] - n.pos_m[0::2]) == pytest.approx(0.01, rel=0.25)


def test_a_latency_and_a_held_position_together():
    r = _fly(Disturbance(latency_s=0.01, position_latency_s=0.02, position_rate_hz=50.0))
    view = _view(r)
    # the source updates at samples 0, 2, 4, … with the state 2 samples before; held for one more sample
    np.testing.assert_allclose(r.measured[2::2, 0:6], view[0:-2:2, 0:6], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.measured[3::2, 0:6], view[0:-3:2, 0:6], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.measured[1:, 6:12], view[:-1, 6:12], rtol=0, atol=1e-12)


# ---- calm or not, fields, files, command line --------------------------------------------------------

def test_a_world_with_only_a_position_source_setting_is_not_calm():
    calm = _fly(Disturbance())
    for d in (Disturbance(position_latency_s=0.01), Disturbance(position_rate_hz=100.0)):
        assert not d.calm
        w = world_of(q.Scenario(config=SHORT, disturbance=d))
        assert w.latency_pos_steps > 0 or w.pos_every > 1
        assert not np.array_equal(_fly(d).measured, calm.measured)  # the kernel flies the source's setting
    assert Disturbance(position_latency_s=0.0).calm
    # the inner rate itself: every update, as unset, and the same bits
    at_inner = Disturbance(position_rate_hz=1000.0)
    assert world_of(q.Scenario(config=SHORT, disturbance=at_inner)).pos_every == 1
    assert np.array_equal(_fly(at_inner).pos_m, calm.pos_m)
    w = world_of(q.Scenario(config=SHORT, disturbance=Disturbance(latency_s=0.003, position_rate_hz=250.0)))
    assert (w.latency_steps, w.latency_pos_steps, w.pos_every) == (3, 3, 4)


def test_refused_values_name_the_field():
    for kwargs, words in (({"position_latency_s": -0.01}, "disturbance.position_latency_s: must be >= 0"),
                          ({"position_latency_s": 1.5}, "disturbance.position_latency_s: must be ≤ 1 s"),
                          ({"position_rate_hz": 0.0}, "disturbance.position_rate_hz: must be > 0"),
                          ({"position_rate_hz": float("nan")}, "disturbance.position_rate_hz")):
        with pytest.raises(ValueError, match=words):
            Disturbance(**kwargs)
    with pytest.raises(ValueError, match="disturbance.position_latency_s: must be a whole number of physics steps"):
        q.Scenario(disturbance=Disturbance(position_latency_s=0.0005))
    with pytest.raises(ValueError, match="disturbance.position_rate_hz: the inner-loop rate"):
        q.Scenario(disturbance=Disturbance(position_rate_hz=300.0))
    cfg = q.SimConfig(inner_rate_hz=500.0, outer_rate_hz=500.0)
    errors = scenario_rule_errors(q.DiamondHelix(), cfg, Disturbance(position_rate_hz=1000.0), None)
    assert [e.path for e in errors] == ["disturbance.position_rate_hz"]  # faster than the inner loop
    assert not scenario_rule_errors(q.DiamondHelix(), cfg, Disturbance(position_rate_hz=125.0), None)


def test_the_files_carry_the_sources_and_an_old_file_loads_to_the_same_world(tmp_path):
    from quadsim import files

    d = q.Disturbance.preset("outdoor-light").with_(seed=4)
    sc = q.Scenario(disturbance=d)
    back = files.scenario_from_dict(json.loads(json.dumps(files.scenario_to_dict(sc))))
    assert back.disturbance == d
    text = files.gains_to_toml(q.PDGains(), disturbance=d)
    assert "position_rate_hz = 100.0" in text and "position_latency_s = 0.02" in text
    path = tmp_path / "g.toml"
    path.write_text(text, encoding="utf-8")
    assert files.load_gains_file(path).disturbance == d
    # a file of the old fields only: the same Disturbance, one latency for the whole state
    old = {k: v for k, v in files.scenario_to_dict(sc).items()}
    old["disturbance"] = {"noise_pos_m": 0.02, "latency_s": 0.02, "seed": 1}
    loaded = files.scenario_from_dict(old).disturbance
    assert loaded == Disturbance(noise_pos_m=0.02, latency_s=0.02, seed=1)
    assert loaded.position_latency_s is None and loaded.position_rate_hz is None and loaded.position_delay_s == 0.02


def test_the_command_line_sets_the_position_source():
    from quadsim.cli.main import _build_parser, _disturbance

    ns = _build_parser().parse_args(["run", "--disturbance", "indoor", "--latency-ms", "2", "--position-latency-ms",
                                     "15", "--position-rate", "50"])
    d = _disturbance(ns, Disturbance())
    assert (d.latency_s, d.position_latency_s, d.position_rate_hz) == (0.002, 0.015, 50.0)
    assert d.noise_pos_m == Disturbance.preset("indoor").noise_pos_m
    ns = _build_parser().parse_args(["run", "--latency-ms", "5"])
    assert _disturbance(ns, Disturbance()) == Disturbance(latency_s=0.005)  # one latency: the whole state


# ---- compiled vs plain Python ---------------------------------------------------------------------

FLIGHT = """
import json, quadsim as q
d = q.Disturbance(wind_mps=(0.3, 0.0, 0.0), noise_pos_m=0.002, noise_vel_mps=0.01, noise_att_rad=0.003,
                  noise_rate_rps=0.005, latency_s=0.002, position_latency_s=0.013, position_rate_hz=125.0, seed=3)
r = q.simulate(q.Scenario(disturbance=d, trajectory=q.DiamondHelix(), config=q.SimConfig(max_time_s=1.5)))
print(json.dumps({'pos': r.pos_m.tolist(), 'meas': r.measured.tolist(), 'n': r.metrics.n_samples}))
"""


def test_the_compiled_variant_flies_both_sources_as_plain_python():
    out = {}
    for plain in (True, False):
        env = dict(os.environ, QUADSIM_NO_JIT="1" if plain else "0")
        p = subprocess.run([sys.executable, "-c", FLIGHT], env=env, capture_output=True, text=True, timeout=900,
                           check=True)
        out[plain] = json.loads(p.stdout)
    assert out[True]["n"] == out[False]["n"] == 150
    np.testing.assert_allclose(np.array(out[False]["pos"]), np.array(out[True]["pos"]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(out[False]["meas"]), np.array(out[True]["meas"]), rtol=0, atol=1e-12)
