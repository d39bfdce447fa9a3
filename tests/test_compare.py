"""quadsim.studies.compare: one scenario, several controllers, nothing else different."""

import numpy as np
import pytest

import quadsim as q
from quadsim.studies.compare import compare, scenarios


def test_each_controller_flies_the_same_scenario():
    base = q.Scenario(trajectory=q.CircleHelix(), disturbance=q.Disturbance(wind_mps=(0.5, 0.0, 0.0)),
                      start_m=(1.1, 0.0, 0.0))
    scs = scenarios(base)
    assert list(scs) == ["pd", "lqr", "se3"]
    for name, sc in scs.items():
        assert sc.gains.name == name and sc.with_(gains=base.gains) == base
    assert scs["pd"].gains == base.gains  # the scenario's own gains for its controller
    assert scs["lqr"].gains == q.LQRGains.preset("tuned")  # the best tuned preset for the others
    c = compare(base, controllers=["se3", "pd"])
    assert list(c.results) == ["se3", "pd"]
    np.testing.assert_array_equal(c.results["pd"].pos_m, q.simulate(base).pos_m)
    rows = {r["controller"]: r for r in c.rows()}
    assert rows["se3"]["mse_m2"] < rows["pd"]["mse_m2"]
    assert "| SE(3) |" in c.markdown() and "| PD |" in c.markdown()


def test_bad_requests_name_the_field():
    with pytest.raises(ValueError, match="controller: unknown 'mpc'"):
        scenarios(q.Scenario(), ["mpc"])
    with pytest.raises(ValueError, match="controllers: 'pd' is given twice"):
        scenarios(q.Scenario(), ["pd", "pd"])
    with pytest.raises(ValueError, match="gains.lqr: expected LQRGains"):
        scenarios(q.Scenario(), ["lqr"], gains={"lqr": q.PDGains()})
    with pytest.raises(ValueError, match="controllers: give at least one"):
        scenarios(q.Scenario(), [])
