"""Every trajectory's velocity and acceleration against finite differences of its position."""

import math

import numpy as np
import pytest

from quadsim.trajectories import CircleHelix, DiamondHelix, Hover, Step, make_trajectory

SMOOTH = [CircleHelix(), CircleHelix(radius_m=1.5, height_m=-0.3, duration_s=5.0, turns=2.0), DiamondHelix(),
          DiamondHelix(length_m=2.0, corner_m=0.5, duration_s=12.0, yaw_rad=0.3), Hover()]


@pytest.mark.parametrize("traj", SMOOTH, ids=lambda t: t.name)
def test_derivatives_match_finite_differences(traj):
    h = 1e-5
    t = np.linspace(0.0, traj.duration_s + 1.0, 2001)
    t = t[np.all(np.abs(t[:, None] - np.arange(0, 40, traj.duration_s / 4)[None]) > 3 * h, axis=1)]  # off leg joints
    f0, fp, fm = traj.evaluate(t), traj.evaluate(t + h), traj.evaluate(t - h)
    np.testing.assert_allclose((fp.pos_m - fm.pos_m) / (2 * h), f0.vel_mps, atol=1e-7)
    np.testing.assert_allclose((fp.vel_mps - fm.vel_mps) / (2 * h), f0.acc_mps2, atol=1e-6)
    # rest to rest: velocity and acceleration vanish at both ends and after the end
    ends = traj.evaluate(np.array([0.0, traj.duration_s, traj.duration_s + 5.0]))
    np.testing.assert_allclose(ends.vel_mps, 0.0, atol=1e-12)
    np.testing.assert_allclose(ends.acc_mps2, 0.0, atol=1e-12)


def test_circle_geometry():
    c = CircleHelix()
    assert c.start_m == (1.0, 0.0, 0.0) and c.end_m == (1.0, 0.0, 0.5)
    f = c.evaluate(np.linspace(0, 8, 801))
    np.testing.assert_allclose(np.hypot(f.pos_m[:, 0], f.pos_m[:, 1]), 1.0, atol=1e-12)
    assert np.all(np.diff(f.pos_m[:, 2]) >= -1e-15)
    # septic: jerk zero at both ends -> acceleration is O(t²) near t = 0
    assert np.linalg.norm(c.evaluate(1e-3).acc_mps2) < 1e-4


def test_diamond_corners():
    d = DiamondHelix()
    a = math.sqrt(2)
    f = d.evaluate(np.array([0.0, 2.0, 4.0, 6.0, 8.0]))
    np.testing.assert_allclose(f.pos_m[:, 1:], [[0, 0], [a, a], [0, 2 * a], [-a, a], [0, 0]], atol=1e-12)
    np.testing.assert_allclose(f.pos_m[[0, 2, 4], 0], [0.0, 0.5, 1.0], atol=1e-12)  # quintic: half way at T/2
    assert d.start_m == (0.0, 0.0, 0.0) and d.end_m == (1.0, 0.0, 0.0)


def test_step_and_unknown():
    s = Step(from_m=(0, 0, 0), to_m=(1, 2, 3), step_time_s=1.0)
    np.testing.assert_allclose(s.evaluate(np.array([0.5, 1.5])).pos_m, [[0, 0, 0], [1, 2, 3]])
    with pytest.raises(ValueError, match="trajectory: unknown 'spiral'"):
        make_trajectory("spiral")
    with pytest.raises(ValueError, match="trajectory.radius_m"):
        make_trajectory("circle", radius_m=-1.0)
    with pytest.raises(ValueError, match="trajectory.duration_s"):
        make_trajectory("diamond", duration_s=float("nan"))
