"""Cascaded PD controller on differential flatness (report §2.1, eqs. 6-11, Table 1)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import ClassVar

import numpy as np

from quadsim.kernel.layout import CTRL_PD, G_KD_ATT, G_KD_POS, G_KP_ATT, G_KP_POS, N_GAINS
from quadsim.model import _validate as v
from quadsim.model.controllers.registry import Cascade, gain, presets_of

_FIELDS = ("kp_pos", "kd_pos", "kp_att", "kd_att")
_XYZ, _RPY = ("x", "y", "z"), ("roll", "pitch", "yaw")


@dataclass(frozen=True)
class PDGains:
    """Gains of the cascaded PD controller (report §2.1); defaults: report Table 1.

    The attitude law multiplies the attitude gains by the inertia I.

    Attributes
    ----------
    kp_pos : (3,) float, default (6.19, 9.0, 18.5)
        Position gains for x, y, z (world) [1/s²].
    kd_pos : (3,) float, default (6.9, 7.0, 22.0)
        Velocity gains for x, y, z (world) [1/s].
    kp_att : (3,) float, default (1000.0, 1000.0, 300.0)
        Attitude gains for roll, pitch, yaw [1/s²] (times I).
    kd_att : (3,) float, default (80.0, 80.0, 60.0)
        Body-rate gains for roll, pitch, yaw [1/s] (times I).

    Raises
    ------
    ValueError
        A `FieldError` naming gains.pd.<field> for a vector that is not 3 finite numbers ≥ 0.

    Examples
    --------
    >>> from quadsim.model.controllers import PDGains
    >>> PDGains().kp_pos, PDGains.preset("tuned") == PDGains()
    ((6.19, 9.0, 18.5), True)
    >>> PDGains(kp_pos=(1, 2))
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: gains.pd.kp_pos: expected 3 numbers, got 2
    """

    kp_pos: tuple = gain((6.19, 9.0, 18.5), unit="1/s²", hi=60.0, labels=_XYZ)
    kd_pos: tuple = gain((6.9, 7.0, 22.0), unit="1/s", hi=40.0, labels=_XYZ)
    kp_att: tuple = gain((1000.0, 1000.0, 300.0), unit="1/s²", hi=5000.0, labels=_RPY,
                         note="roll, pitch, yaw [1/s²] (times I)")
    kd_att: tuple = gain((80.0, 80.0, 60.0), unit="1/s", hi=400.0, labels=_RPY, note="roll, pitch, yaw [1/s] (times I)")

    name: ClassVar[str] = "pd"
    ctrl_id: ClassVar[int] = CTRL_PD

    def __post_init__(self):
        for f in _FIELDS:
            object.__setattr__(self, f, v.vector(f"gains.pd.{f}", getattr(self, f), 3, sign="nonnegative"))

    @classmethod
    def preset(cls, name: str = "report") -> PDGains:
        """A preset by name (PRESETS: 'report', Table 1; 'tuned', the same: Table 1 is already the
        report's tuned set).

        Parameters
        ----------
        name : {'report', 'tuned'}, default 'report'
            The preset's name (both name Table 1).

        Returns
        -------
        PDGains
            The preset's gains.

        Raises
        ------
        ValueError
            For a name other than 'report' and 'tuned' (the message lists the presets).

        Examples
        --------
        >>> from quadsim.model.controllers import PDGains
        >>> PDGains.preset().kd_att
        (80.0, 80.0, 60.0)
        """
        return PRESETS.entry(name)

    def packed(self, vehicle=None, *, design_yaw_rad: float = 0.0) -> np.ndarray:
        """(N_GAINS,) kernel gain vector."""
        g = np.zeros(N_GAINS)
        g[G_KP_POS:G_KP_POS + 3] = self.kp_pos
        g[G_KD_POS:G_KD_POS + 3] = self.kd_pos
        g[G_KP_ATT:G_KP_ATT + 3] = self.kp_att
        g[G_KD_ATT:G_KD_ATT + 3] = self.kd_att
        return g

    def to_dict(self) -> dict:
        return {k: list(val) for k, val in asdict(self).items()}


def linearised(g: PDGains) -> Cascade:
    """The law at hover is the cascade itself."""
    return Cascade(g.kp_pos, g.kd_pos, g.kp_att, g.kd_att)


PRESETS = presets_of("pd")
PRESETS.register("report", PDGains())
PRESETS.register("tuned", PDGains())
