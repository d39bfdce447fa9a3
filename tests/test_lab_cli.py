"""The second stage's CLI and files: SE(3), free-form trajectories, the initial state, compare,
analyze and step metrics, through the real `quadsim` entry point (in process where the contract is
output and exit code; a subprocess for one end-to-end run)."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import quadsim as q
from quadsim import files
from quadsim.cli import main
from quadsim.model.trajectories import MinimumSnap


def run_json(capsys, *args):
    assert main(["run", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_waypoints_and_traj_params_fly_the_library_min_snap(capsys):
    d = run_json(capsys, "--controller", "se3", "--waypoints", "0,0,1;1,0,1.5;1,1,1", "--traj-param", "duration_s=5",
                 "--traj-param", "yaw_mode=velocity")
    traj = MinimumSnap(waypoints=((0, 0, 1), (1, 0, 1.5), (1, 1, 1)), duration_s=5.0, yaw_mode="velocity")
    r = q.simulate(q.Scenario(trajectory=traj, gains=q.default_gains("se3")))
    assert d["trajectory"] == "minsnap" and d["mse_m2"] == r.metrics.mse_m2 and d["status"] == "reached_goal"
    assert files.scenario_from_dict(d["scenario"]) == r.scenario


def test_bad_trajectory_input_exits_2_with_the_field(capsys):
    assert main(["run", "--waypoints", "0,0,0;0,0,0"]) == 2
    assert "trajectory.waypoints" in capsys.readouterr().err
    assert main(["run", "--trajectory", "circle", "--waypoints", "0,0,0;1,0,0"]) == 2
    assert "--waypoints" in capsys.readouterr().err
    assert main(["run", "--waypoints", "0,0;1,0,0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--waypoints" in err
    assert main(["run", "--trajectory", "figure8", "--traj-param", "size_m=-1"]) == 2
    assert "trajectory.size_m" in capsys.readouterr().err


def test_initial_state_options(capsys):
    d = run_json(capsys, "--controller", "se3", "--trajectory", "hover", "--initial-euler-deg", "170,0,0",
                 "--initial-velocity", "0.5,0,0", "--max-time", "10")
    assert d["status"] == "reached_goal"
    assert d["scenario"]["initial_euler_rad"] == pytest.approx([math.radians(170), 0, 0])
    assert d["scenario"]["initial_velocity_mps"] == [0.5, 0.0, 0.0]
    sc = files.scenario_from_dict(d["scenario"])
    np.testing.assert_allclose(sc.initial_state()[3:6], (0.5, 0, 0))


def test_gains_file_with_a_trajectory_table(tmp_path, capsys):
    traj = MinimumSnap(waypoints=((0, 0, 1), (1, 1, 1), (2, 0, 1)), speed_mps=0.8)
    text = files.gains_to_toml(q.default_gains("se3"), trajectory=traj)
    assert "[trajectory]" in text and 'name = "minsnap"' in text
    f = tmp_path / "g.toml"
    f.write_text(text)
    back = files.load_gains_file(f)
    assert back.gains == q.default_gains("se3") and back.trajectory == traj and back.disturbance is None
    d = run_json(capsys, "--gains", str(f))
    assert d["trajectory"] == "minsnap" and d["controller"] == "se3"
    f.write_text(text.replace("speed_mps = 0.8", "speed_mps = -1.0"))
    with pytest.raises(files.FileErrors, match="trajectory.speed_mps"):
        files.load_gains_file(f)


def test_compare_prints_the_table_and_writes_the_figure(tmp_path, capsys):
    assert main(["compare", "--trajectory", "diamond", "--controllers", "pd,se3", "--out", str(tmp_path),
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    rows = {r["controller"]: r for r in d["rows"]}
    assert list(rows) == ["pd", "se3"]
    assert rows["pd"]["mse_m2"] == q.simulate(q.Scenario()).metrics.mse_m2
    assert rows["se3"]["mse_m2"] < rows["pd"]["mse_m2"] / 5
    png = (tmp_path / "comparison.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000
    assert json.loads((tmp_path / "comparison.json").read_text())["rows"] == d["rows"]
    assert main(["compare", "--controllers", "pd,mpc"]) == 2
    assert "mpc" in capsys.readouterr().err


def test_analyze_prints_margins_and_lqr_gain(capsys):
    assert main(["analyze", "--controller", "pd", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    z = d["loops"]["z"]
    assert set(("gm_db", "pm_deg", "dm_s", "wc_rps")) <= set(z)
    assert z["wc_rps"] == pytest.approx(22.0, abs=0.05)
    assert main(["analyze", "--controller", "lqr", "--preset", "tuned", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert np.shape(d["K"]) == (4, 12) and len(d["poles"]) == 12
    assert main(["analyze", "--controller", "se3"]) == 0
    assert "roll" in capsys.readouterr().out


def test_step_run_reports_step_metrics_end_to_end():
    p = subprocess.run([sys.executable, "-m", "quadsim", "run", "--controller", "se3", "--trajectory", "step",
                        "--traj-param", "from_m=0,0,1", "--traj-param", "to_m=0,0,1.2", "--traj-param",
                        "duration_s=4", "--json"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    st = json.loads(p.stdout)["step"]
    assert st["axis"] == "z" and st["size"] == pytest.approx(0.2)
    # SE(3) z loop s² + kv s + kx = s² + 8 s + 16: critically damped, no overshoot, 10-90 % in 0.84 s
    assert st["overshoot_pct"] < 0.5 and st["rise_time_s"] == pytest.approx(3.357 / 4.0, rel=0.05)
    assert abs(st["steady_state_error"]) < 0.004


def test_a_yaw_step_beyond_half_a_turn_is_measured_the_short_way(capsys):
    """The laws wrap the yaw error: a 4 rad step turns −2.28 rad; the metrics measure that step."""
    from quadsim.simulation.metrics import step_response

    r = q.simulate(q.Scenario(trajectory=q.Step.along("yaw", 4.0), gains=q.default_gains("se3")))
    st = step_response(r)
    assert st["axis"] == "yaw" and math.isfinite(st["rise_time_s"]) and math.isfinite(st["settling_time_s"])
    assert abs(st["steady_state_error"]) < 1e-3
