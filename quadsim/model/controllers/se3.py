"""Geometric SE(3) tracking controller (Lee, Leok & McClamroch 2010): the gains record; the law is
`controllers.se3_law`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from quadsim.kernel.layout import CTRL_SE3, G_DRAG, G_FF, G_KR, G_KV, G_KW, G_KX, N_GAINS
from quadsim.model import _validate as v
from quadsim.model._validate import FieldError
from quadsim.model.controllers.registry import Cascade, gain, presets_of

_XYZ, _RPY = ("x", "y", "z"), ("roll", "pitch", "yaw")
_FIELDS = ("kx", "kv", "kr", "kw")
# "crazyflie": chosen by a batch sweep on the report's diamond and circle with the report's
# Crazyflie (README "SE(3) preset"): rotors off their limits, attitude loop well inside the
# 1 kHz control rate.


@dataclass(frozen=True)
class SE3Gains:
    """Gains of the geometric SE(3) tracking controller (Lee, Leok & McClamroch 2010).

    The position gains are normalised by the mass (F = m(−kx∘e_x − kv∘e_v + g e3 + ẍ_d)), the
    attitude gains by the inertia (M = J∘(−kr∘e_R − kw∘e_Ω) + …).

    Attributes
    ----------
    kx : (3,) float, default (16.0, 16.0, 16.0)
        Position gains per world axis x, y, z [1/s²].
    kv : (3,) float, default (8.0, 8.0, 8.0)
        Velocity gains per world axis x, y, z [1/s].
    kr : (3,) float, default (400.0, 400.0, 100.0)
        Attitude gains per body axis roll, pitch, yaw [1/s²].
    kw : (3,) float, default (40.0, 40.0, 20.0)
        Body-rate gains per body axis roll, pitch, yaw [1/s].
    feedforward : bool, default True
        Desired body rates and angular accelerations (Ω_d, Ω̇_d) from the reference's jerk and snap.
    drag_compensation : bool, default True
        Cancel the model's body drag at the reference velocity (se3_law).

    Raises
    ------
    ValueError
        A `FieldError` naming gains.se3.<field>: a vector that is not 3 finite numbers ≥ 0, a
        flag that is not a bool.

    Examples
    --------
    >>> from quadsim.model.controllers import SE3Gains
    >>> SE3Gains.preset().kr, SE3Gains().feedforward
    ((400.0, 400.0, 100.0), True)
    >>> SE3Gains(feedforward=1)
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: gains.se3.feedforward: expected true or false, got 1
    """

    kx: tuple = gain((16.0, 16.0, 16.0), unit="1/s²", lo=0.0, hi=60.0, labels=_XYZ)
    kv: tuple = gain((8.0, 8.0, 8.0), unit="1/s", lo=0.0, hi=30.0, labels=_XYZ)
    kr: tuple = gain((400.0, 400.0, 100.0), unit="1/s²", lo=0.0, hi=2000.0, labels=_RPY)
    kw: tuple = gain((40.0, 40.0, 20.0), unit="1/s", lo=0.0, hi=150.0, labels=_RPY)
    feedforward: bool = gain(True, unit="", help="Ω_d, Ω̇_d from jerk and snap")
    drag_compensation: bool = gain(True, unit="", help="cancel the model's body drag at the reference velocity")

    name: ClassVar[str] = "se3"
    ctrl_id: ClassVar[int] = CTRL_SE3

    def __post_init__(self):
        for f in _FIELDS:
            object.__setattr__(self, f, v.vector(f"gains.se3.{f}", getattr(self, f), 3, sign="nonnegative"))
        for f in ("feedforward", "drag_compensation"):
            if not isinstance(getattr(self, f), (bool, np.bool_)):
                raise FieldError(f"gains.se3.{f}", f"expected true or false, got {getattr(self, f)!r}")

    @classmethod
    def preset(cls, name: str = "crazyflie") -> SE3Gains:
        """A preset by name (PRESETS: 'crazyflie').

        Parameters
        ----------
        name : {'crazyflie'}, default 'crazyflie'
            The preset's name.

        Returns
        -------
        SE3Gains
            The preset's gains.

        Raises
        ------
        ValueError
            For a name other than 'crazyflie' (the message lists the presets).

        Examples
        --------
        >>> from quadsim.model.controllers import SE3Gains
        >>> SE3Gains.preset("crazyflie") == SE3Gains()
        True
        """
        return PRESETS.entry(name)

    def packed(self, vehicle=None, *, design_yaw_rad: float = 0.0) -> np.ndarray:
        """(N_GAINS,) kernel gain vector."""
        g = np.zeros(N_GAINS)
        g[G_KX:G_KX + 3], g[G_KV:G_KV + 3] = self.kx, self.kv
        g[G_KR:G_KR + 3], g[G_KW:G_KW + 3] = self.kr, self.kw
        g[G_FF] = 1.0 if self.feedforward else 0.0
        g[G_DRAG] = 1.0 if self.drag_compensation else 0.0
        return g

    def to_dict(self) -> dict:
        return {"kx": list(self.kx), "kv": list(self.kv), "kr": list(self.kr), "kw": list(self.kw),
                "feedforward": bool(self.feedforward), "drag_compensation": bool(self.drag_compensation)}


def linearised(g: SE3Gains) -> Cascade:
    """The SE(3) law linearised at hover is the cascaded PD with kp_pos = kx, kd_pos = kv,
    kp_att = kr, kd_att = kw: F = m(−kx∘e_x − kv∘e_v + g e3) tilts b3d by the PD's (φ_des, θ_des);
    e_R → (φ − φ_d, θ − θ_d, ψ − ψ_d) and e_Ω → ω_b (Ω_d = 0 at hover); f = F·R e3 → F_z. The
    drag compensation acts on the reference velocity only (no feedback). The whole law runs at the
    inner rate, so the position path is held by the inner loop's period."""
    return Cascade(g.kx, g.kv, g.kr, g.kw, outer_at_inner_rate=True)


PRESETS = presets_of("se3")
PRESETS.register("crazyflie", SE3Gains(kx=(16.0, 16.0, 16.0), kv=(8.0, 8.0, 8.0), kr=(400.0, 400.0, 100.0),
                                       kw=(40.0, 40.0, 20.0)))
