"""Every trajectory's velocity and acceleration against finite differences of its position."""

import math

import numpy as np
import pytest

from quadsim.model.trajectories import (
    TRAJECTORIES,
    CircleHelix,
    DiamondHelix,
    FigureEight,
    Hover,
    MinimumSnap,
    Step,
    make_trajectory,
    parameters,
)

SMOOTH = [CircleHelix(), CircleHelix(radius_m=1.5, height_m=-0.3, duration_s=5.0, turns=2.0), DiamondHelix(),
          DiamondHelix(length_m=2.0, corner_m=0.5, duration_s=12.0, yaw_rad=0.3), Hover(), FigureEight(),
          FigureEight(size_m=2.0, laps=2.0, period_s=5.0), MinimumSnap(),
          MinimumSnap(waypoints=((0, 0, 1), (2, 0, 1), (2, 2, 2)), speed_mps=1.0, end_velocity_mps=(0.5, 0, 0))]


@pytest.mark.parametrize("traj", SMOOTH, ids=lambda t: t.name)
def test_derivatives_match_finite_differences(traj):
    h = 1e-5
    t = np.linspace(0.0, traj.duration_s + 1.0, 2001)
    t = t[np.all(np.abs(t[:, None] - np.arange(0, 40, traj.duration_s / 4)[None]) > 3 * h, axis=1)]  # off leg joints
    t = t[np.abs(t - traj.duration_s) > 3 * h]  # off the end, where a non-zero end velocity stops
    f0, fp, fm = traj.evaluate(t), traj.evaluate(t + h), traj.evaluate(t - h)
    scale = max(1.0, np.abs(f0.snap_mps4).max())
    np.testing.assert_allclose((fp.pos_m - fm.pos_m) / (2 * h), f0.vel_mps, atol=1e-7)
    np.testing.assert_allclose((fp.vel_mps - fm.vel_mps) / (2 * h), f0.acc_mps2, atol=1e-6)
    np.testing.assert_allclose((fp.acc_mps2 - fm.acc_mps2) / (2 * h), f0.jerk_mps3, atol=1e-5 * scale)
    np.testing.assert_allclose((fp.jerk_mps3 - fm.jerk_mps3) / (2 * h), f0.snap_mps4, atol=1e-4 * scale)
    # velocity and acceleration vanish at the start and after the end (rest to rest, unless given)
    ends = traj.evaluate(np.array([0.0, traj.duration_s + 5.0]))
    if getattr(traj, "start_velocity_mps", (0, 0, 0)) == (0, 0, 0):
        np.testing.assert_allclose(ends.vel_mps, 0.0, atol=1e-12)
    np.testing.assert_allclose(ends.acc_mps2, 0.0, atol=1e-12)


@pytest.mark.parametrize("traj", [CircleHelix(yaw_mode="velocity"), FigureEight(yaw_mode="velocity", yaw_rad=0.2),
                                  MinimumSnap(yaw_mode="velocity")], ids=lambda t: t.name)
def test_yaw_along_the_velocity(traj):
    """ψ = atan2(ẏ, ẋ) + yaw_rad while moving (faster than 5 cm/s sideways); ψ̇, ψ̈ match finite
    differences of the unwrapped ψ."""
    h = 1e-5
    t = np.linspace(0.2, traj.duration_s - 0.2, 301)
    v = traj.evaluate(t).vel_mps
    t = t[np.hypot(v[:, 0], v[:, 1]) > 0.06]
    f0, fp, fm = traj.evaluate(t), traj.evaluate(t + h), traj.evaluate(t - h)
    heading = np.arctan2(f0.vel_mps[:, 1], f0.vel_mps[:, 0]) + traj.yaw_rad
    np.testing.assert_allclose(np.cos(f0.yaw_rad - heading), 1.0, atol=1e-12)
    d = np.angle(np.exp(1j * (fp.yaw_rad - fm.yaw_rad)))
    np.testing.assert_allclose(d / (2 * h), f0.yaw_rate_radps, atol=1e-5)
    np.testing.assert_allclose((fp.yaw_rate_radps - fm.yaw_rate_radps) / (2 * h), f0.yaw_acc_radps2, atol=1e-4)


def test_minimum_snap_passes_every_waypoint_at_its_knot_time():
    pts = ((0, 0, 0), (1, 0, 0.5), (1, 1, 1), (0, 1, 0.5), (0, 0, 1))
    m = MinimumSnap(waypoints=pts, duration_s=10.0)
    np.testing.assert_allclose(m.evaluate(m.knot_times_s).pos_m, pts, atol=1e-12)
    d = np.linalg.norm(np.diff(np.asarray(pts, float), axis=0), axis=1)
    np.testing.assert_allclose(np.diff(m.knot_times_s), 10.0 * d / d.sum(), rtol=1e-12)  # time by distance
    assert m.start_m == (0.0, 0.0, 0.0) and m.end_m == (0.0, 0.0, 1.0) and m.goal_check_from_s == 10.0
    fast = MinimumSnap(waypoints=pts, speed_mps=2.0)
    assert fast.duration_s == pytest.approx(d.sum() / 2.0)
    with pytest.raises(ValueError, match="trajectory.waypoints"):
        MinimumSnap(waypoints=((0, 0, 0),))
    with pytest.raises(ValueError, match="trajectory.waypoints"):
        MinimumSnap(waypoints=((0, 0, 0), (0, 0, float("nan"))))


def test_figure_eight_geometry():
    f8 = FigureEight(size_m=1.5, height_m=2.0, period_s=4.0, laps=2.0)
    assert f8.duration_s == 8.0 and f8.start_m == (0.0, 0.0, 2.0) and f8.end_m == (0.0, 0.0, 2.0)
    p = f8.evaluate(np.linspace(0, 8, 4001)).pos_m
    np.testing.assert_allclose(p[:, 1] ** 2, p[:, 0] ** 2 * (1 - (p[:, 0] / 1.5) ** 2), atol=1e-12)  # Gerono
    assert p[:, 0].max() == pytest.approx(1.5, abs=1e-6) and p[:, 1].max() == pytest.approx(0.75, abs=1e-6)


def test_every_trajectory_declares_its_parameters():
    for name, cls in TRAJECTORIES.items():
        params = parameters(cls)
        assert params, name
        for f in params:
            assert "unit" in f.metadata and f.metadata["label"], (name, f.name)
        assert make_trajectory(name).name == name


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


def test_velocity_yaw_holds_the_last_moving_heading_when_slow():
    """Below 5 cm/s sideways (the start, a turn-around before a climb) the heading of the last
    moving instant is held: constant while slow, equal to where the motion left it; before any
    motion, the first moving heading."""
    m = MinimumSnap(waypoints=((0, 0, 1), (1, 0, 1), (1, 0, 2), (1, 0, 3), (2, 0, 3)), duration_s=8.0,
                    yaw_mode="velocity")
    t = np.linspace(0.0, 8.0, 8001)
    f = m.evaluate(t)
    slow = np.hypot(f.vel_mps[:, 0], f.vel_mps[:, 1]) <= 0.05
    assert slow[0] and slow.sum() > 100 and not slow.all()
    first_moving = np.argmax(~slow)
    np.testing.assert_allclose(f.yaw_rad[:first_moving], f.yaw_rad[first_moving], atol=0.01)
    for i in np.flatnonzero(slow[1:] & ~slow[:-1]) + 1:  # each slow spell after motion
        j = i + np.argmax(~slow[i:]) if (~slow[i:]).any() else len(t)
        np.testing.assert_allclose(f.yaw_rad[i:j], f.yaw_rad[i - 1], atol=0.01)
        assert np.all(f.yaw_rate_radps[i:j] == 0.0)


def test_minimum_snap_refuses_more_waypoints_than_it_solves_quickly():
    pts = [(float(i), 0.0, 1.0) for i in range(101)]
    with pytest.raises(ValueError, match="trajectory.waypoints: at most 100"):
        MinimumSnap(waypoints=pts)
