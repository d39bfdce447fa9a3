"""Trajectory-tracking controllers: gains as frozen records, laws as pure compiled functions.

Every controller has an integer id used by the compiled loop, a gains record with `packed()`
(the kernel's flat gain vector) and `to_dict()` (the TOML gains format; `quadsim.io` reads it
back, checking every field).
"""

from quadsim.controllers.base import CTRL_LQR, CTRL_PD, N_GAINS, controller_inner, controller_outer
from quadsim.controllers.lqr import LQRDesign, LQRGains, hover_linearization, lqr_gain
from quadsim.controllers.pd import PDGains

CONTROLLERS = {"pd": PDGains, "lqr": LQRGains}


def default_gains(name: str, preset: str = "report"):
    """Gains record of controller `name` ('pd', 'lqr') for preset 'report' or 'tuned'."""
    try:
        cls = CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"controller: unknown {name!r}; choose from {', '.join(CONTROLLERS)}") from None
    return cls.preset(preset)


__all__ = [
    "CONTROLLERS", "CTRL_LQR", "CTRL_PD", "LQRDesign", "LQRGains", "N_GAINS", "PDGains",
    "controller_inner", "controller_outer", "default_gains", "hover_linearization",
    "lqr_gain",
]
