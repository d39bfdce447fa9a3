"""Trajectories as the firmware's high-level commander flies them: crazyswarm2's piecewise-polynomial
CSV out and back in, evaluated as pptraj.c evaluates it."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import quadsim as q
from quadsim.files.pptraj import HEADER, load_pptraj, pptraj_csv, trajectory_from_pptraj_csv
from quadsim.model.pptraj import CRAZYFLIE_PIECES, PiecewisePolynomial, pieces_of


def _diff(a, b, t):
    fa, fb = a.evaluate(t), b.evaluate(t)
    return max(np.abs(fa.pos_m - fb.pos_m).max(), 0.0), np.abs(fa.vel_mps - fb.vel_mps).max()


@pytest.mark.parametrize("trajectory, tol", [
    (q.MinimumSnap(), 1e-12),  # polynomials already: rescaled coefficients, exact but for rounding
    (q.MinimumSnap(waypoints=((0, 0, 1), (1, 0, 1.5), (1, 1, 1), (0, 1, 0.5), (0, 0, 1)), speed_mps=0.6), 1e-12),
    (q.FigureEight(period_s=10.0), 1e-9),  # Hermite pieces of 0.1 s: error ~ h⁸
])
def test_export_load_evaluate_equals_the_source(trajectory, tol):
    back = trajectory_from_pptraj_csv(pptraj_csv(trajectory))
    t = np.linspace(-0.5, trajectory.duration_s + 1.0, 20001)
    dp, _ = _diff(trajectory, back, t)
    assert dp <= tol, dp
    assert back.duration_s == pytest.approx(trajectory.duration_s, abs=1e-12)
    assert back.end_m == pytest.approx(trajectory.end_m, abs=tol)


def test_the_evaluation_is_pptraj_cs():
    """piecewise_eval: the piece whose span holds t, a knot belonging to the piece before it; past
    the end the last point with zero derivatives."""
    a = (1.0, *(0.0,) * 32)
    a = list(a)
    a[1:9] = [1.0, 2.0, 3.0, 0, 0, 0, 0, 0]  # x = 1 + 2t + 3t² on [0, 1]
    b = [2.0, *(0.0,) * 32]
    b[1:9] = [6.0, -1.0, 0, 0, 0, 0, 0, 0.5]  # x = 6 − t + t⁷/2 on [0, 2]
    p = PiecewisePolynomial(pieces=(tuple(a), tuple(b)))
    f = p.evaluate([0.5, 1.0, 2.0, 3.0, 5.0])
    x, vx = f.pos_m[:, 0], f.vel_mps[:, 0]
    assert x[0] == 1 + 1 + 0.75 and vx[0] == 2 + 3.0
    assert x[1] == 6.0 and vx[1] == 2 + 6.0  # t = 1: the end of the first piece, not the start of the second
    assert x[2] == 6 - 1 + 0.5 and vx[2] == -1 + 3.5
    assert x[3] == 6 - 2 + 64.0 and vx[3] == -1 + 3.5 * 64  # the end itself is still the last piece's
    assert x[4] == x[3] and vx[4] == 0.0 and f.acc_mps2[4, 0] == 0.0  # then the end point, at rest


def test_a_flight_of_the_loaded_file_is_the_flight_of_its_source():
    src = q.FigureEight(period_s=10.0)
    vehicle = q.Vehicle.preset("cf2x_L250")
    gains = q.default_gains("mellinger", "firmware-cf2x_L250")
    cfg = q.SimConfig(outer_rate_hz=500.0, inner_rate_hz=500.0)
    a = q.simulate(q.Scenario(trajectory=src, gains=gains, vehicle=vehicle, config=cfg))
    b = q.simulate(q.Scenario(trajectory=trajectory_from_pptraj_csv(pptraj_csv(src)), gains=gains, vehicle=vehicle,
                              config=cfg))
    assert a.status == b.status == "reached_goal"
    assert np.abs(a.pos_m - b.pos_m).max() < 1e-8


def test_a_crazyswarm2_file_reads_with_or_without_header_and_trailing_commas(tmp_path):
    row = ",".join(["1.5", *["0"] * 16, "1", *["0"] * 15])
    for text in (",".join(HEADER) + "\n" + row + "\n", row + ",\n", "duration,x^0,\n" + row + ",\n"):
        (tmp_path / "t.csv").write_text(text)
        p = load_pptraj(tmp_path / "t.csv")
        assert p.duration_s == 1.5 and p.start_m == (0.0, 0.0, 1.0)


@pytest.mark.parametrize("text, where", [
    ("duration\n1.0,2.0\n", r"pptraj\[0\].*33 numbers"),
    (",".join(["1"] * 33) + "\n" + ",".join(["x"] * 33) + "\n", r"pptraj\[1\].*numbers"),
    (",".join(["-1"] * 33) + "\n", r"trajectory\.pieces\[0\].*duration"),
    (",".join(HEADER) + "\n", r"pptraj: no pieces"),
])
def test_a_bad_file_is_refused_naming_the_row(text, where):
    with pytest.raises(ValueError, match=where):
        trajectory_from_pptraj_csv(text)


def test_the_cli_writes_the_file_and_says_when_a_crazyflie_cannot_hold_it(tmp_path):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "quadsim", *args], capture_output=True, text=True, timeout=300,
                              cwd=tmp_path)

    p = cli("pptraj", "--trajectory", "figure8", "--traj-param", "period_s=10", "--out", "f8.csv")
    assert p.returncode == 0 and f"100 pieces (more than the {CRAZYFLIE_PIECES}" in p.stdout, p.stdout + p.stderr
    p = cli("pptraj", "--trajectory", "minsnap", "--out", "ms.csv")
    assert p.returncode == 0 and p.stdout.strip() == "wrote ms.csv: 3 pieces"
    assert len(pieces_of(load_pptraj(tmp_path / "ms.csv"))) == 3
    p = cli("run", "--pptraj", "f8.csv", "--controller", "mellinger", "--vehicle", "cf2x_L250", "--json")
    assert p.returncode == 0 and '"trajectory": "pptraj"' in p.stdout
    p = cli("run", "--pptraj", "nothing.csv")
    assert p.returncode == 2 and p.stderr.count("\n") == 1
    assert p.stderr.startswith("quadsim: error: pptraj: cannot read")
