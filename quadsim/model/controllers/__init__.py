"""Trajectory-tracking controllers: gains as frozen records, laws as pure compiled functions.

Every controller is one registry entry (`registry.ControllerSpec`): a gains record whose fields
carry units and ranges, with an integer id for the compiled dispatch (`quadsim.kernel.laws`), `packed()` (the
kernel's flat gain vector), `to_dict()` (the TOML gains format; `quadsim.files` reads it back,
checking every field) and its presets. Registered here: pd, lqr, se3, mellinger, pid.
"""

from quadsim.kernel.layout import CTRL_LQR, CTRL_MEL, CTRL_PD, CTRL_PID, CTRL_SE3, N_GAINS
from quadsim.model.controllers import firmware_pid, lqr, mellinger, pd, se3
from quadsim.model.controllers.firmware_pid import FirmwarePIDGains
from quadsim.model.controllers.lqr import LQRDesign, LQRGains, hover_linearization, lqr_gain
from quadsim.model.controllers.mellinger import MellingerGains
from quadsim.model.controllers.pd import PDGains
from quadsim.model.controllers.registry import (
    REGISTRY,
    Cascade,
    ControllerSpec,
    FirmwareCascade,
    GainsRecord,
    StateFeedback,
    gain_fields,
    gains_types,
    label_of,
    presets_of,
    register,
    spec_of,
    with_entries,
)
from quadsim.model.controllers.se3 import SE3Gains

register(ControllerSpec("pd", "Cascaded PD (report)", PDGains, tuple(pd.PRESETS), label="PD",
                        link=(("kp_att", (0, 1)), ("kd_att", (0, 1))), linearised=pd.linearised,
                        preset_titles=(("report", "report Table 1"),), reset_label="Reset to Table 1"))
register(ControllerSpec("lqr", "LQR at hover (report)", LQRGains, tuple(lqr.PRESETS), label="LQR",
                        linearised=lqr.linearised, preset_titles=(("report", "report (Table 2)"),)))
register(ControllerSpec("se3", "Geometric SE(3) (Lee 2010)", SE3Gains, tuple(se3.PRESETS),
                        link=(("kr", (0, 1)), ("kw", (0, 1))), tune_log=True, label="SE(3)",
                        linearised=se3.linearised))
# The Mellinger law's integrators, PWM clipping and thrust rescaling have no hover-linear form here
# (linearised None): quadsim.analysis refuses it, naming the controller.
register(ControllerSpec("mellinger", "Mellinger (Crazyflie firmware)", MellingerGains, tuple(mellinger.PRESETS),
                        link=(("kp", (0, 1)), ("kd", (0, 1)), ("ki", (0, 1)), ("kr", (0, 1)), ("kw", (0, 1))),
                        tune_log=True, label="Mellinger",
                        # the firmware runs the whole controller at ATTITUDE_RATE (controller_mellinger.c
                        # l. 135-139; stabilizer_types.h: RATE_500_HZ)
                        rates_hz=(500.0, 500.0)))
# The firmware's default controller: position and velocity loops at POSITION_RATE, attitude and rate loops
# at ATTITUDE_RATE (stabilizer_types.h: RATE_100_HZ, RATE_500_HZ); analysed as its discrete loops.
register(ControllerSpec("pid", "PID cascade (Crazyflie firmware default)", FirmwarePIDGains,
                        tuple(firmware_pid.PRESETS), label="Firmware PID", tune_log=True,
                        linearised=FirmwareCascade,
                        link=(("rate_kp", (0, 1)), ("rate_ki", (0, 1)), ("rate_kd", (0, 1)), ("att_kp", (0, 1)),
                              ("att_ki", (0, 1)), ("vel_kp", (0, 1)), ("vel_ki", (0, 1)), ("pos_kp", (0, 1))),
                        rates_hz=(100.0, 500.0)))


def default_gains(name: str, preset: str | None = None):
    """Gains record of controller `name` (REGISTRY) for `preset` (None: the controller's default).

    Parameters
    ----------
    name : str
        A registered controller: 'pd', 'lqr', 'se3', 'mellinger', 'pid'.
    preset : str or None, default None
        One of the controller's presets (None: its first, the default).

    Returns
    -------
    PDGains, LQRGains, SE3Gains, MellingerGains or FirmwarePIDGains
        The preset's gains record.

    Raises
    ------
    ValueError
        A `FieldError` naming controller or preset for a name that is not registered (listing
        the choices).

    Examples
    --------
    >>> from quadsim.model.controllers import default_gains
    >>> type(default_gains("lqr", "tuned")).__name__, default_gains("pd").kp_pos
    ('LQRGains', (6.19, 9.0, 18.5))
    >>> default_gains("pd", "fast")
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: preset: unknown 'fast' for pd; choose from report, tuned
    """
    return spec_of(name).preset(preset)


__all__ = [
    "CTRL_LQR", "CTRL_MEL", "CTRL_PD", "CTRL_PID", "CTRL_SE3", "Cascade", "ControllerSpec", "FirmwarePIDGains",
    "GainsRecord", "LQRDesign", "LQRGains",
    "MellingerGains", "N_GAINS", "PDGains", "REGISTRY", "SE3Gains", "StateFeedback", "default_gains", "gain_fields",
    "gains_types", "hover_linearization", "label_of", "lqr_gain", "presets_of", "register", "spec_of", "with_entries",
]
