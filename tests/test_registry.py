"""A toy controller and a toy trajectory added through the public registry only (the recipe of
docs/extending.md): they fly, they are analysed, compared, saved and loaded, and the CLI offers
them, with no other change to quadsim."""

from __future__ import annotations

import contextlib
import io
import json
import math
from dataclasses import dataclass

import numpy as np
import pytest

import quadsim as q
from quadsim import analysis, files
from quadsim.cli import main
from quadsim.kernel.layout import CTRL_PD
from quadsim.model.controllers import REGISTRY, Cascade, ControllerSpec, PDGains, presets_of, register
from quadsim.model.controllers.registry import gain
from quadsim.model.trajectories import TRAJECTORIES, Trajectory, param
from quadsim.studies.compare import scenarios


@dataclass(frozen=True)
class CriticalGains:
    """A critically damped PD with one natural frequency per loop: w_pos [rad/s] for x, y, z and
    w_att [rad/s] for roll, pitch (yaw at half of it); the compiled PD law flies it."""

    w_pos: float = gain(3.0, unit="rad/s", lo=0.5, hi=8.0, help="position-loop natural frequency")
    w_att: float = gain(30.0, unit="rad/s", lo=5.0, hi=80.0, help="attitude-loop natural frequency")

    name = "critical"
    ctrl_id = CTRL_PD

    def __post_init__(self):
        for f in ("w_pos", "w_att"):
            if not getattr(self, f) > 0.0:
                raise q.FieldError(f"gains.critical.{f}", f"must be > 0, got {getattr(self, f)!r}")

    @classmethod
    def preset(cls, name: str = "soft") -> CriticalGains:
        return PRESETS.entry(name)

    def as_pd(self) -> PDGains:
        wp, wa = self.w_pos, self.w_att
        return PDGains(kp_pos=(wp * wp,) * 3, kd_pos=(2.0 * wp,) * 3, kp_att=(wa * wa, wa * wa, wa * wa / 4.0),
                       kd_att=(2.0 * wa, 2.0 * wa, wa))

    def packed(self, vehicle=None, *, design_yaw_rad: float = 0.0) -> np.ndarray:
        return self.as_pd().packed(vehicle, design_yaw_rad=design_yaw_rad)

    def to_dict(self) -> dict:
        return {"w_pos": self.w_pos, "w_att": self.w_att}


PRESETS = presets_of("critical")
PRESETS.register("soft", CriticalGains())
PRESETS.register("stiff", CriticalGains(w_pos=4.0, w_att=40.0))


def _linearised(g: CriticalGains) -> Cascade:
    pd = g.as_pd()
    return Cascade(pd.kp_pos, pd.kd_pos, pd.kp_att, pd.kd_att)


@dataclass(frozen=True)
class Line(Trajectory):
    """A straight line from from_m to to_m [m] in duration_s [s], a smoothstep in time (zero
    velocity and acceleration at both ends)."""

    from_m: tuple = param((0.0, 0.0, 0.0), unit="m", label="from", kind="vec3")
    to_m: tuple = param((1.0, 0.0, 0.5), unit="m", label="to", kind="vec3")
    duration_s: float = param(4.0, unit="s", lo=1.0, hi=20.0, label="duration", check="positive")
    yaw_rad: float = param(0.0, unit="rad", lo=-math.pi, hi=math.pi, label="yaw")
    yaw_mode = "constant"
    name = "line"
    title = "line"

    def __post_init__(self):
        self._check_params()

    def _flat(self, t):
        T = self.duration_s
        s = np.clip(t / T, 0.0, 1.0)[:, None]
        inside = ((t > 0.0) & (t < T))[:, None]
        d = np.asarray(self.to_m) - np.asarray(self.from_m)
        # s(t) = 3s² − 2s³ (smoothstep) and its derivatives
        pos = np.asarray(self.from_m) + d * (3 * s**2 - 2 * s**3)
        vel = np.where(inside, d * (6 * s - 6 * s**2) / T, 0.0)
        acc = np.where(inside, d * (6 - 12 * s) / T**2, 0.0)
        jerk = np.where(inside, d * (-12.0) / T**3 * np.ones_like(s), 0.0)
        return pos, vel, acc, jerk, np.zeros_like(pos)


@pytest.fixture
def toys():
    spec = register(ControllerSpec("critical", "Critically damped PD", CriticalGains, tuple(PRESETS),
                                   label="Critical", linearised=_linearised))
    TRAJECTORIES.register("line", Line)
    try:
        yield spec
    finally:
        REGISTRY.unregister("critical")
        TRAJECTORIES.unregister("line")


def test_a_toy_controller_and_trajectory_fly_through_the_registry_alone(toys, tmp_path):
    sc = q.Scenario(trajectory=q.make_trajectory("line", duration_s=3.0), gains=q.default_gains("critical", "stiff"))
    r = q.simulate(sc)
    # the same law as the PD it maps to, bit for bit
    same = q.simulate(sc.with_(gains=sc.gains.as_pd()))
    assert np.array_equal(r.pos_m, same.pos_m) and r.metrics.mse_m2 == same.metrics.mse_m2
    assert r.status == "reached_goal" and r.metrics.mse_m2 < 2e-3  # within ~3 cm of the line
    assert r.summary()["controller"] == "critical" and r.summary()["trajectory"] == "line"
    # the linear analysis reads its registered form at hover: the PD's margins
    a, b = analysis.analyze(sc), analysis.analyze(sc.with_(gains=sc.gains.as_pd()))
    assert a.controller == "critical" and a.loops["x"].pm_deg == b.loops["x"].pm_deg
    # compare flies every registered controller, the toy too
    assert "critical" in scenarios(sc)
    # files: gains TOML (the notes from the fields' metadata) and the scenario JSON, exact round trips
    text = files.gains_to_toml(sc.gains, trajectory=sc.trajectory)
    assert "w_pos = 4.0  # [rad/s]" in text and "[trajectory]" in text and 'name = "line"' in text
    gf = files.gains_file_from_toml(text)
    assert gf.gains == sc.gains and gf.trajectory == sc.trajectory
    assert files.load_scenario(files.save_scenario(tmp_path / "toy.json", sc)) == sc
    with pytest.raises(files.FileErrors, match=r"gains.critical.w_att: must be > 0"):
        files.gains_from_toml('controller = "critical"\n[critical]\nw_att = -1.0\n')
    # the CLI's choices come from the registry
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["run", "--controller", "critical", "--preset", "stiff", "--trajectory", "line",
                     "--traj-param", "duration_s=3", "--json"]) == 0
    doc = json.loads(out.getvalue())
    assert doc["mse_m2"] == r.metrics.mse_m2 and doc["controller"] == "critical"


def test_unknown_names_list_what_is_registered(toys):
    with pytest.raises(q.FieldError,
                       match="controller: unknown 'indi'; choose from pd, lqr, se3, mellinger, pid, critical") as e:
        q.default_gains("indi")
    assert e.value.path == "controller"  # a structured error, as the records' (the field the name goes to)
    with pytest.raises(q.FieldError, match="preset: unknown 'fast' for critical; choose from soft, stiff"):
        q.default_gains("critical", "fast")
    with pytest.raises(ValueError, match="trajectory: unknown 'arc'; choose from .*, step, pptraj, line"):
        q.make_trajectory("arc")
    with pytest.raises(ValueError, match="preset: unknown 'x' for critical; choose from soft, stiff"):
        CriticalGains.preset("x")
    with pytest.raises(ValueError, match="controller: 'critical' is already registered"):
        register(toys)
