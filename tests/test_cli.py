"""`quadsim` CLI and the gains TOML files, through a real subprocess where the contract is output."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

import quadsim as q
from quadsim import io
from quadsim.cli import main


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "quadsim", *args], capture_output=True, text=True, timeout=timeout)


def test_run_json_reproduces_the_report_diamond(tmp_path):
    out = tmp_path / "run.csv"
    p = cli("run", "--controller", "pd", "--trajectory", "diamond", "--start", "0,0,0", "--stop", "1,0,0",
            "--json", "--csv", str(out))
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["iterations"] == 180 and d["status"] == "reached_goal"
    assert d["mse_m2"] == pytest.approx(0.0126, rel=0.03)
    assert d["flight_time_s"] == pytest.approx(9.0)
    assert (d["controller"], d["trajectory"]) == ("pd", "diamond")
    rows = list(csv.reader(out.open()))
    assert rows[0][:7] == ["t", "x", "y", "z", "x_des", "y_des", "z_des"]
    data = np.array(rows[1:], dtype=float)
    assert data.shape[0] == 900
    mse = np.mean(np.sum((data[:, 1:4] - data[:, 4:7]) ** 2, axis=1))
    assert mse == pytest.approx(d["mse_m2"], rel=1e-12)


def test_gains_file_round_trip_and_use(tmp_path, capsys):
    for ctrl, preset in (("pd", "report"), ("lqr", "report"), ("lqr", "tuned")):
        g = q.default_gains(ctrl, preset)
        assert io.gains_from_toml(io.gains_to_toml(g)) == g
    path = tmp_path / "g.toml"
    assert main(["gains", "--controller", "lqr", "--preset", "tuned", "-o", str(path)]) == 0
    text = path.read_text().replace("feedforward = true", "feedforward = false")
    path.write_text(text)
    assert io.load_gains(path).feedforward is False
    capsys.readouterr()
    assert main(["run", "--gains", str(path), "--trajectory", "circle", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["controller"] == "lqr" and d["status"] == "reached_goal"
    ff = q.simulate(q.Scenario(trajectory=q.CircleHelix(), controller=q.LQRGains.preset("tuned")))
    assert d["mse_m2"] > ff.metrics.mse_m2  # the edit took effect: no feedforward tracks worse


BAD = [
    (["run", "--start", "0,nan,0"], "start[1]: must be finite"),
    (["run", "--start", "0,0"], "--start: expected X,Y,Z"),
    (["run", "--trajectory", "spiral"], "--trajectory: invalid choice"),
    (["run", "--controller", "mpc"], "--controller: invalid choice"),
    (["run", "--physics-rate", "0"], "config.physics_rate_hz: must be > 0"),
    (["run", "--inner-rate", "-10"], "config.inner_rate_hz: must be > 0"),
    (["run", "--traj-param", "radius_m=-2", "--trajectory", "circle"], "trajectory.radius_m: must be > 0"),
    (["run", "--gains", "/nonexistent/g.toml"], "gains: cannot read"),
]


@pytest.mark.parametrize("args,message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_exits_2_with_one_line(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err


@pytest.mark.parametrize("text,message", [
    ("controller = 'pd'\n[pd]\nkp_pos = [1, 2", "gains: malformed TOML"),
    ("controller = 'pd'\n[pd]\nkp_pos = [1, -2, 3]\n", "gains.pd.kp_pos[1]: must be >= 0"),
    ("controller = 'pd'\n[pd]\nkd_att = [1, nan, 3]\n", "gains.pd.kd_att[1]: must be finite"),
    ("controller = 'pd'\n[pd]\nkp = [1, 2, 3]\n", "gains.pd.kp: unknown field"),
    ("controller = 'lqr'\n[lqr]\nr_diag = [1, 0, 1, 1]\n", "gains.lqr.r_diag[1]: must be > 0"),
    ("controller = 'mpc'\n", "gains.controller: unknown 'mpc'"),
])
def test_bad_gains_files(tmp_path, capsys, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["run", "--gains", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_json_is_strict_when_a_run_diverges_at_once(capsys):
    assert main(["run", "--start", "20,0,0", "--json"]) == 0
    d = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert d["status"] == "diverged" and d["mse_m2"] is None and d["iterations"] == 0


def test_gains_file_sections_are_all_checked():
    text = io.gains_to_toml(q.PDGains()) + "\n[lqr]\nq_diag = [1.0]\n"
    with pytest.raises(ValueError, match=r"gains\.lqr\.q_diag: expected 12 numbers"):
        io.gains_from_toml(text)


def test_subprocess_bad_input_has_no_traceback():
    p = cli("run", "--stop", "1,inf,0", timeout=120)
    assert p.returncode == 2 and p.stderr.strip() == "quadsim: error: stop[1]: must be finite, got inf"


def test_table_command(capsys):
    assert main(["table", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    pd = [r for r in rows if r["controller"] == "pd"]
    assert [r["iterations"] for r in pd] == [180, 600, 157]


def test_export_writes_figures_json_and_csv(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["export", "--trajectory", "circle", "--out", str(out), "--dpi", "60"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["path3d.png", "xyz.png", "errors.png", "attitude.png", "rotors.png", "run.json", "run.csv"])
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    assert json.loads((out / "run.json").read_text())["iterations"] == 157
