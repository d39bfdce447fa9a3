"""The Crazyflie firmware's Mellinger controller (controller_mellinger.c): the gains record; the law
is `quadsim.kernel.mellinger_law`.

The gains are the firmware's, in its units: the position gains act on the desired force in
newtons; the attitude gains produce the torque command in PWM units (the firmware's legacy
power distribution adds it to the motors' PWM); massThrust [PWM/N] maps the thrust to PWM.

Presets: the firmware's defaults (bitcraze/crazyflie-firmware, commit 2a18fc29 of Aug 2026,
src/modules/src/controller/controller_mellinger.c l. 50-90; the torque limit ±32000 of l. 315-317)
with the mass `CF_MASS` of each vehicle's platform (src/platform/interface/platform_defaults_cf2.h
l. 48-55: 0.029 kg, 0.0325 kg with CONFIG_CRAZYFLIE_THRUST_UPGRADE_KIT;
platform_defaults_cf21bl.h l. 49-53: 0.0393 kg). drone-controllers' params.toml (v0.1.0) holds
the same gains except kd_z: 0.5 there, 0.4 in the firmware since the controller was added.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from quadsim.kernel.layout import (
    CTRL_MEL,
    G_MEL_I_RANGE,
    G_MEL_I_RANGE_M,
    G_MEL_KD,
    G_MEL_KD_OMEGA,
    G_MEL_KI,
    G_MEL_KI_M,
    G_MEL_KP,
    G_MEL_KR,
    G_MEL_KW,
    G_MEL_MASS,
    G_MEL_MASS_THRUST,
    G_MEL_TORQUE_PWM_MAX,
    N_GAINS,
)
from quadsim.model import _validate as v
from quadsim.model.controllers.registry import gain, presets_of, require_crazyflie

_XYZ, _RPY = ("x", "y", "z"), ("roll", "pitch", "yaw")
_VECTORS = ("kp", "kd", "ki", "i_range", "kr", "kw", "ki_m", "kd_omega", "i_range_m", "torque_pwm_max")
_SLOTS = {"kp": G_MEL_KP, "kd": G_MEL_KD, "ki": G_MEL_KI, "i_range": G_MEL_I_RANGE, "kr": G_MEL_KR,
          "kw": G_MEL_KW, "ki_m": G_MEL_KI_M, "kd_omega": G_MEL_KD_OMEGA, "i_range_m": G_MEL_I_RANGE_M,
          "torque_pwm_max": G_MEL_TORQUE_PWM_MAX}
# The firmware's platform masses (CF_MASS) of the identified vehicles [kg]
FIRMWARE_MASS = {"cf2x_L250": 0.029, "cf2x_P250": 0.029, "cf2x_T350": 0.0325, "cf21B_500": 0.0393}


@dataclass(frozen=True)
class MellingerGains:
    """Gains of the Crazyflie firmware's Mellinger controller; defaults: the firmware's
    (controller_mellinger.c l. 50-90) for the Crazyflie 2.x (CF_MASS 0.029 kg).

    The firmware shares one gain between x and y (kp_xy, …) and between roll and pitch (kR_xy,
    …); here each is a 3-vector, and `quadsim.files.firmware` refuses to export a record whose x
    and y (roll and pitch) entries differ.

    Attributes
    ----------
    kp, kd, ki : (3,) float
        Position [N/m], velocity [N·s/m] and position-integral [N/(m·s)] gains, x, y, z (the
        firmware's kp_xy, kp_z, …). Default (0.4, 0.4, 1.25), (0.2, 0.2, 0.4), (0.05, 0.05, 0.05).
    i_range : (3,) float, default (2.0, 2.0, 0.4)
        Bound of the position integral ∫(p_d − p)dt [m·s] (i_range_xy, i_range_z).
    kr : (3,) float, default (70000.0, 70000.0, 60000.0)
        Attitude gains [PWM] on e_R = vee(R_dᵀR − RᵀR_d), roll, pitch, yaw (kR_xy, kR_z).
    kw : (3,) float, default (20000.0, 20000.0, 12000.0)
        Body-rate gains [PWM·s/rad] (kw_xy, kw_z).
    ki_m : (3,) float, default (0.0, 0.0, 500.0)
        Attitude-integral gains [PWM/s] (ki_m_xy, ki_m_z).
    kd_omega : (3,) float, default (200.0, 200.0, 0.0)
        Gains on the body rate's change per update [PWM·s²/rad] (kd_omega_rp; the firmware has
        none for yaw: the third entry must be 0).
    i_range_m : (3,) float, default (1.0, 1.0, 1500.0)
        Bound of the attitude integral −∫e_R dt [s] (i_range_m_xy, i_range_m_z).
    mass : float, default 0.029
        The controller's mass [kg] (the firmware's ctrlMel.mass, CF_MASS by default).
    mass_thrust : float, default 132000.0
        Thrust to PWM [PWM/N] (massThrust).
    torque_pwm_max : (3,) float, default (32000.0, 32000.0, 32000.0)
        The torque command's bound [PWM] (fixed in the firmware: not a parameter).

    Raises
    ------
    ValueError
        A `FieldError` naming gains.mellinger.<field>: a vector that is not 3 finite numbers ≥ 0,
        a mass or mass_thrust that is not a finite number > 0.

    Examples
    --------
    >>> from quadsim.model.controllers import MellingerGains
    >>> MellingerGains().kp, MellingerGains.preset("firmware-cf2x_T350").mass
    ((0.4, 0.4, 1.25), 0.0325)
    >>> MellingerGains(mass=0)
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: gains.mellinger.mass: must be > 0, got 0.0
    """

    kp: tuple = gain((0.4, 0.4, 1.25), unit="N/m", hi=5.0, labels=_XYZ)
    kd: tuple = gain((0.2, 0.2, 0.4), unit="N·s/m", hi=2.0, labels=_XYZ)
    ki: tuple = gain((0.05, 0.05, 0.05), unit="N/(m·s)", hi=1.0, labels=_XYZ)
    i_range: tuple = gain((2.0, 2.0, 0.4), unit="m·s", hi=5.0, labels=_XYZ)
    kr: tuple = gain((70000.0, 70000.0, 60000.0), unit="PWM", hi=300000.0, labels=_RPY)
    kw: tuple = gain((20000.0, 20000.0, 12000.0), unit="PWM·s/rad", hi=80000.0, labels=_RPY)
    ki_m: tuple = gain((0.0, 0.0, 500.0), unit="PWM/s", hi=5000.0, labels=_RPY)
    kd_omega: tuple = gain((200.0, 200.0, 0.0), unit="PWM·s²/rad", hi=1000.0, labels=_RPY)
    i_range_m: tuple = gain((1.0, 1.0, 1500.0), unit="s", hi=3000.0, labels=_RPY)
    mass: float = gain(0.029, unit="kg", lo=0.001, hi=0.2, help="the controller's mass (ctrlMel.mass)")
    mass_thrust: float = gain(132000.0, unit="PWM/N", lo=1000.0, hi=500000.0, help="thrust to PWM (massThrust)")
    torque_pwm_max: tuple = gain((32000.0, 32000.0, 32000.0), unit="PWM", hi=65535.0, labels=_RPY)

    name: ClassVar[str] = "mellinger"
    ctrl_id: ClassVar[int] = CTRL_MEL

    def __post_init__(self):
        for f in _VECTORS:
            object.__setattr__(self, f, v.vector(f"gains.mellinger.{f}", getattr(self, f), 3, sign="nonnegative"))
        for f in ("mass", "mass_thrust"):
            val = getattr(self, f)
            if isinstance(val, bool | np.bool_):
                raise v.FieldError(f"gains.mellinger.{f}", f"expected a number, got {val!r}")
            object.__setattr__(self, f, v.positive(f"gains.mellinger.{f}", val))

    @classmethod
    def preset(cls, name: str = "firmware-cf2x_L250") -> MellingerGains:
        """A preset by name: 'firmware-<vehicle>' for the identified vehicles cf2x_L250,
        cf2x_P250, cf2x_T350, cf21B_500 (the firmware's defaults with the platform's CF_MASS).

        Parameters
        ----------
        name : str, default 'firmware-cf2x_L250'
            The preset's name.

        Returns
        -------
        MellingerGains
            The preset's gains.

        Raises
        ------
        ValueError
            For a name that is not firmware-<an identified vehicle> (the message lists them).

        Examples
        --------
        >>> from quadsim.model.controllers import MellingerGains
        >>> MellingerGains.preset() == MellingerGains()
        True
        """
        return PRESETS.entry(name)

    @staticmethod
    def check_vehicle(vehicle) -> None:
        """Refuse a vehicle the law cannot fly: it needs identified rotors and the firmware's PWM
        range (its torque command is in PWM units), i.e. a Crazyflie of the catalogue.

        Raises
        ------
        ValueError
            A FieldError naming `vehicle`.
        """
        require_crazyflie(vehicle, "the Mellinger controller")

    def packed(self, vehicle=None, *, design_yaw_rad: float = 0.0) -> np.ndarray:
        """(N_GAINS,) kernel gain vector (the vehicle is not read: the controller's mass is a gain)."""
        g = np.zeros(N_GAINS)
        for f, slot in _SLOTS.items():
            g[slot:slot + 3] = getattr(self, f)
        g[G_MEL_MASS], g[G_MEL_MASS_THRUST] = self.mass, self.mass_thrust
        return g

    def to_dict(self) -> dict:
        out: dict = {}
        for f in ("kp", "kd", "ki", "i_range", "kr", "kw", "ki_m", "kd_omega", "i_range_m"):
            out[f] = list(getattr(self, f))
        out["mass"], out["mass_thrust"] = float(self.mass), float(self.mass_thrust)
        out["torque_pwm_max"] = list(self.torque_pwm_max)
        return out


PRESETS = presets_of("mellinger")
for _vehicle, _mass in FIRMWARE_MASS.items():
    PRESETS.register(f"firmware-{_vehicle}", MellingerGains(mass=_mass))
