"""Realism: the plant the physics flies vs the model the controller believes in, checked against
closed forms and the independent reference integrator."""

from __future__ import annotations

import numpy as np
import pytest

import quadsim as q
from quadsim.reference import simulate_reference

HOVER = q.Hover(position_m=(0.0, 0.0, 1.0), duration_s=20.0)
LONG = q.SimConfig(max_time_s=20.0)


def hover(**kw) -> q.Result:
    return q.simulate(q.Scenario(trajectory=HOVER, config=LONG, **kw))


def test_heavier_plant_settles_below_the_reference_by_the_closed_form():
    """PD hover, plant 10 % heavier than the model: m_model(g + kp·e) = m_plant·g, so the vehicle
    settles e = (m_plant/m_model − 1)·g/kp_z below the reference: 0.0530 m for Table 1."""
    nominal = q.Vehicle()
    r = hover(vehicle=nominal.with_errors(mass_pct=10.0), model=nominal)
    expected = 0.1 * nominal.gravity_mps2 / q.PDGains().kp_pos[2]
    assert expected == pytest.approx(0.0530, abs=1e-4)
    assert 1.0 - r.pos_m[-1, 2] == pytest.approx(expected, rel=0.02)
    assert np.abs(r.pos_m[-1, :2]).max() < 1e-9 and np.abs(r.vel_mps[-1]).max() < 1e-6


def test_weaker_rotors_settle_by_the_thrust_ratio():
    """kF of the plant 10 % low: the delivered thrust is 0.9 × the commanded one, so
    0.9·m(g + kp·e) = m·g and e = (1/0.9 − 1)·g/kp_z."""
    nominal = q.Vehicle()
    r = hover(vehicle=nominal.with_errors(k_f_pct=-10.0), model=nominal)
    assert 1.0 - r.pos_m[-1, 2] == pytest.approx((1 / 0.9 - 1) * nominal.gravity_mps2 / 18.5, rel=0.02)


def test_a_perfect_model_is_the_plant_itself():
    nominal = q.Vehicle()
    a = q.simulate(q.Scenario())
    b = q.simulate(q.Scenario(model=q.Vehicle()))
    np.testing.assert_array_equal(a.pos_m, b.pos_m)
    assert q.Scenario(model=nominal).controller_vehicle is nominal
    assert q.Scenario().controller_vehicle == nominal


def test_plant_model_mismatch_agrees_with_the_reference_integrator():
    nominal = q.Vehicle()
    plant = nominal.with_errors(mass_pct=8.0, inertia_pct=-15.0, k_f_pct=5.0, arm_pct=4.0)
    sc = q.Scenario(vehicle=plant, model=nominal)
    r = q.simulate(sc)
    ref = simulate_reference(sc)
    assert ref.status == r.status and ref.iterations == r.metrics.iterations
    assert np.linalg.norm(ref.pos_m - r.pos_m, axis=1).max() < 2e-4
    assert r.metrics.mse_m2 != q.simulate(q.Scenario()).metrics.mse_m2


def test_the_lqr_is_designed_on_the_model():
    nominal = q.Vehicle()
    heavy = nominal.with_errors(mass_pct=20.0)
    g = q.LQRGains.preset("tuned")
    sc = q.Scenario(controller=g, vehicle=heavy, model=nominal)
    from quadsim.simulate import kernel_args

    np.testing.assert_array_equal(kernel_args(sc)["gains"], g.packed(nominal))
    assert not np.array_equal(kernel_args(sc)["gains"], g.packed(heavy))


@pytest.mark.parametrize("field", ["mass_pct", "inertia_pct", "k_f_pct", "arm_pct"])
def test_relative_errors_are_checked(field):
    with pytest.raises(ValueError, match=f"errors.{field}: must be > -100"):
        q.Vehicle().with_errors(**{field: -100.0})
    with pytest.raises(ValueError, match=f"errors.{field}"):
        q.Vehicle().with_errors(**{field: float("nan")})
