"""The Crazyflie firmware's default controller, the PID cascade (controller_pid.c,
`stabilizer.controller` 1): the gains record; the law is `quadsim.kernel.pid_law`.

The gains are the firmware's, in its units and under its parameter names (`pid_rate.*`,
`pid_attitude.*`, `velCtlPid.*`, `posCtlPid.*`; `quadsim.files.firmware` writes them): the rate loop
maps deg/s to the PWM-unit torque command, the attitude loop degrees to deg/s, the velocity loop
m/s to degrees of roll and pitch (x, y) and to thrust in thousands of PWM units (z), the position
loop metres to m/s.

Presets: the firmware's defaults (bitcraze/crazyflie-firmware, commit 2a18fc29 of Dec 2026):
`platform_defaults_cf2.h` for the Crazyflie 2.x vehicles, `platform_defaults_cf21bl.h` for the
2.1 Brushless (rate roll and pitch kp 200, ki 400; thrust base 30000); the D filters of
`platform_defaults.h` (position and velocity loops 20 Hz; attitude and rate loops unfiltered);
`pid.c`'s default integral limit 5000 where the firmware sets none (position and velocity loops).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from quadsim.kernel.layout import (
    CTRL_PID,
    G_PID,
    G_PID_BATTERY_V,
    G_PID_RP_LIMIT,
    G_PID_THRUST_BASE,
    G_PID_THRUST_MIN,
    G_PID_VEL_MAX,
    G_PID_VMOTOR,
    N_GAINS,
    N_PID_GAINS,
)
from quadsim.model import _validate as v
from quadsim.model._validate import FieldError
from quadsim.model.controllers.registry import gain, presets_of, require_crazyflie

_RPY, _XYZ = ("roll", "pitch", "yaw"), ("x", "y", "z")
LOOPS = ("rate", "att", "vel", "pos")
"""The cascade's loops, inner first (the order of the kernel's PIDs: roll, pitch, yaw or x, y, z each)."""
TERMS = ("kp", "ki", "kd", "kff", "i_limit", "filter_hz")
"""A PID's entries, in the kernel's slot order."""
# The firmware's default integral limit where a loop sets none (pid.c: DEFAULT_PID_INTEGRATION_LIMIT)
_I_LIMIT_DEFAULT = 5000.0


# The motors' voltage-to-thrust fit per platform (platform_defaults_cf2.h and _cf21bl.h, commit 2a18fc29:
# VMOTOR2THRUST0..3, thrust [N] per motor = c0 + c1·v + c2·v² + c3·v³ of the motor voltage v [V]): the
# legacy propellers (L250), the 2.1+ propellers (P250), the thrust upgrade kit (T350), the 2.1 Brushless
VMOTOR2THRUST = {
    "cf2x_L250": (-0.014830744918356092, 0.04724465241828281, -0.01847364358025878, 0.005960923942142),
    "cf2x_P250": (-0.02476537915958403, 0.06523793527519485, -0.026792504967750107, 0.006776789303971145),
    "cf2x_T350": (0.006728127583707208, 0.01011557616217668, 0.010263198062061085, 0.0028358638322392503),
    "cf21B_500": (-0.014058926705279723, 0.04265273261724981, 0.0018327760144017432, 0.0020576974784587178),
}
"""A vehicle's motor voltage-to-thrust cubic (c0..c3), as the firmware's platform defaults fit it."""
BATTERY_V = (2.0, 4.35)
"""The supply voltages [V] an uncompensated build may fly on (the firmware's sanity bound 2 V; a 1S
high-voltage LiPo's 4.35 V)."""

_GROUPS = {"rate": "Rate loop, 500 Hz (pid_rate)", "att": "Attitude loop, 500 Hz (pid_attitude)",
           "vel": "Velocity loop, 100 Hz (velCtlPid)", "pos": "Position loop, 100 Hz (posCtlPid)"}
_LIMITS = "Thrust and limits (posCtlPid)"


def _g(default, unit, hi, labels, help="", group=""):
    return gain(default, unit=unit, hi=hi, labels=labels, help=help, group=group)


def _loop(loop, default, unit, hi, help=""):
    """A gain of one of the cascade's loops: its axes' labels and its group (the app's folder)."""
    return _g(default, unit, hi, _RPY if loop in ("rate", "att") else _XYZ, help, _GROUPS[loop])


@dataclass(frozen=True)
class FirmwarePIDGains:
    """Gains of the Crazyflie firmware's PID cascade; defaults: the firmware's for the Crazyflie 2.x
    (platform_defaults_cf2.h).

    Each loop has one PID per axis with the firmware's five numbers (kp, ki, kd, kff, iLimit) and
    the cutoff of the low-pass filter on its D term (0: unfiltered). Fields are named
    `<loop>_<term>`, loop one of rate, att (roll, pitch, yaw), vel, pos (x, y, z).

    Attributes
    ----------
    rate_kp, rate_ki, rate_kd, rate_kff : (3,) float
        The rate loop [PWM/(deg/s)], roll, pitch, yaw (pid_rate.roll_kp, …). Default (250, 250,
        120), (500, 500, 16.7), (2.5, 2.5, 0), 0.
    rate_i_limit : (3,) float, default (33.3, 33.3, 166.7)
        Bound of the rate integral [deg] (0: none).
    rate_filter_hz : (3,) float, default 0
        The D filter's cutoff [Hz] (the firmware's ATTITUDE_RATE_LPF; disabled by default).
    att_kp, att_ki, att_kd, att_kff, att_i_limit, att_filter_hz : (3,) float
        The attitude loop [1/s …] (pid_attitude.*). Default kp 6, ki (3, 3, 1), kd (0, 0, 0.35),
        i_limit (20, 20, 360) [deg·s], unfiltered.
    vel_kp, vel_ki, vel_kd, vel_kff, vel_i_limit, vel_filter_hz : (3,) float
        The velocity loop (velCtlPid.*): x, y in deg/(m/s), z in (PWM/1000)/(m/s). Default kp 25,
        ki (1, 1, 15), kd 0, i_limit 5000, filters 20 Hz.
    pos_kp, pos_ki, pos_kd, pos_kff, pos_i_limit, pos_filter_hz : (3,) float
        The position loop [1/s …] (posCtlPid.*). Default kp 2, ki (0, 0, 0.5), kd 0, i_limit
        5000, filters 20 Hz.
    thrust_base : float, default 36000
        The thrust at hover the velocity loop adds its output to [PWM] (posCtlPid.thrustBase).
    thrust_min : float, default 20000
        The least thrust it commands [PWM] (posCtlPid.thrustMin).
    rp_limit : (2,) float, default (20, 20)
        Roll and pitch limits [deg] (posCtlPid.rLimit, pLimit).
    vel_max : (3,) float, default (1, 1, 1)
        The position loop's velocity limits [m/s] (posCtlPid.xVelMax, …; applied ×1.1, z at
        least 0.5 m/s).
    battery_v : float, default 0
        0: the motor commands are battery-compensated thrust (cf2_defconfig's
        CONFIG_ENABLE_THRUST_BAT_COMPENSATED): command/65535 of the maximum thrust. Else the
        supply voltage [V] of a build without it, in [2, 4.35]: a motor sees battery·command/65535
        volts and makes the platform's voltage-to-thrust cubic of it (`VMOTOR2THRUST`; a build
        option, no parameter: the firmware export refuses it).

    Raises
    ------
    ValueError
        A `FieldError` naming gains.pid.<field>: a vector that is not finite numbers ≥ 0, thrust
        base or minimum outside [0, 65535].

    Examples
    --------
    >>> from quadsim.model.controllers import FirmwarePIDGains
    >>> FirmwarePIDGains().rate_kp, FirmwarePIDGains.preset("firmware-cf21B_500").rate_kp
    ((250.0, 250.0, 120.0), (200.0, 200.0, 120.0))
    >>> FirmwarePIDGains(thrust_base=70000)
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: gains.pid.thrust_base: must be within [0, 65535], got 70000.0
    """

    rate_kp: tuple = _loop("rate", (250.0, 250.0, 120.0), "PWM/(deg/s)", 1000.0)
    rate_ki: tuple = _loop("rate", (500.0, 500.0, 16.7), "PWM/deg", 2000.0)
    rate_kd: tuple = _loop("rate", (2.5, 2.5, 0.0), "PWM/(deg/s²)", 10.0)
    rate_kff: tuple = _loop("rate", (0.0, 0.0, 0.0), "PWM/(deg/s)", 100.0)
    rate_i_limit: tuple = _loop("rate", (33.3, 33.3, 166.7), "deg", 500.0)
    rate_filter_hz: tuple = _loop("rate", (0.0, 0.0, 0.0), "Hz", 200.0, "the D filter's cutoff (0: none)")
    att_kp: tuple = _loop("att", (6.0, 6.0, 6.0), "1/s", 30.0)
    att_ki: tuple = _loop("att", (3.0, 3.0, 1.0), "1/s²", 20.0)
    att_kd: tuple = _loop("att", (0.0, 0.0, 0.35), "-", 2.0)
    att_kff: tuple = _loop("att", (0.0, 0.0, 0.0), "1/s", 10.0)
    att_i_limit: tuple = _loop("att", (20.0, 20.0, 360.0), "deg·s", 1000.0)
    att_filter_hz: tuple = _loop("att", (0.0, 0.0, 0.0), "Hz", 200.0, "the D filter's cutoff (0: none)")
    vel_kp: tuple = _loop("vel", (25.0, 25.0, 25.0), "deg/(m/s) · kPWM/(m/s)", 100.0)
    vel_ki: tuple = _loop("vel", (1.0, 1.0, 15.0), "deg/m · kPWM/m", 50.0)
    vel_kd: tuple = _loop("vel", (0.0, 0.0, 0.0), "deg/(m/s²) · kPWM/(m/s²)", 10.0)
    vel_kff: tuple = _loop("vel", (0.0, 0.0, 0.0), "deg/(m/s) · kPWM/(m/s)", 50.0)
    vel_i_limit: tuple = _loop("vel", (_I_LIMIT_DEFAULT,) * 3, "m", 10000.0)
    vel_filter_hz: tuple = _loop("vel", (20.0, 20.0, 20.0), "Hz", 50.0, "the D filter's cutoff (0: none)")
    pos_kp: tuple = _loop("pos", (2.0, 2.0, 2.0), "1/s", 10.0)
    pos_ki: tuple = _loop("pos", (0.0, 0.0, 0.5), "1/s²", 5.0)
    pos_kd: tuple = _loop("pos", (0.0, 0.0, 0.0), "-", 2.0)
    pos_kff: tuple = _loop("pos", (0.0, 0.0, 0.0), "1/s", 2.0)
    pos_i_limit: tuple = _loop("pos", (_I_LIMIT_DEFAULT,) * 3, "m·s", 10000.0)
    pos_filter_hz: tuple = _loop("pos", (20.0, 20.0, 20.0), "Hz", 50.0, "the D filter's cutoff (0: none)")
    thrust_base: float = gain(36000.0, unit="PWM", lo=0.0, hi=65535.0, help="thrust at hover (thrustBase)",
                              group=_LIMITS)
    thrust_min: float = gain(20000.0, unit="PWM", lo=0.0, hi=65535.0, help="least thrust (thrustMin)", group=_LIMITS)
    rp_limit: tuple = _g((20.0, 20.0), "deg", 60.0, ("roll", "pitch"), group=_LIMITS)
    vel_max: tuple = _g((1.0, 1.0, 1.0), "m/s", 5.0, _XYZ, group=_LIMITS)
    battery_v: float = gain(0.0, unit="V", lo=0.0, hi=BATTERY_V[1], group="Motors (motors.c)",
                            help="supply voltage of a build without battery compensation; 0: compensated")

    name: ClassVar[str] = "pid"
    ctrl_id: ClassVar[int] = CTRL_PID

    def __post_init__(self):
        for f in dataclasses.fields(self):
            val = getattr(self, f.name)
            where = f"gains.pid.{f.name}"
            if f.name in ("thrust_base", "thrust_min", "battery_v"):
                if isinstance(val, bool | np.bool_):
                    raise v.FieldError(where, f"expected a number, got {val!r}")
                x = v.finite(where, val)
                if f.name == "battery_v":
                    if x != 0.0 and not BATTERY_V[0] <= x <= BATTERY_V[1]:
                        raise FieldError(where, f"must be 0 (battery-compensated) or within [{BATTERY_V[0]:g}, "
                                                f"{BATTERY_V[1]:g}] V, got {x!r}")
                elif not 0.0 <= x <= 65535.0:
                    raise FieldError(where, f"must be within [0, 65535], got {x!r}")
                object.__setattr__(self, f.name, x)
            else:
                n = 2 if f.name == "rp_limit" else 3
                object.__setattr__(self, f.name, v.vector(where, val, n, sign="nonnegative"))
        for i, hz in enumerate(self.rate_filter_hz + self.att_filter_hz):
            if hz >= 250.0:  # the attitude and rate loops' Nyquist rate at the firmware's 500 Hz
                raise FieldError(f"gains.pid.{'rate' if i < 3 else 'att'}_filter_hz[{i % 3}]",
                                 f"must be below 250 Hz (half the 500 Hz loop), got {hz!r}")
        for i, hz in enumerate(self.vel_filter_hz + self.pos_filter_hz):
            if hz >= 50.0:
                raise FieldError(f"gains.pid.{'vel' if i < 3 else 'pos'}_filter_hz[{i % 3}]",
                                 f"must be below 50 Hz (half the 100 Hz loop), got {hz!r}")

    @classmethod
    def preset(cls, name: str = "firmware-cf2x_L250") -> FirmwarePIDGains:
        """A preset by name: 'firmware-<vehicle>' for the identified vehicles cf2x_L250, cf2x_P250,
        cf2x_T350 (platform_defaults_cf2.h) and cf21B_500 (platform_defaults_cf21bl.h).

        Raises
        ------
        ValueError
            For an unknown name, listing the choices.
        """
        return PRESETS.entry(name)

    @staticmethod
    def check_vehicle(vehicle) -> None:
        """Refuse a vehicle the law cannot fly: its mixer commands PWM, so it needs an identified
        Crazyflie with the firmware's PWM range.

        Raises
        ------
        ValueError
            A FieldError naming `vehicle`.
        """
        require_crazyflie(vehicle, "the firmware's PID cascade (Firmware PID)")

    def pid(self, loop: str, axis: int) -> tuple[float, ...]:
        """The six numbers of one PID (TERMS order) of loop ('rate', 'att', 'vel', 'pos') and axis 0-2."""
        return tuple(getattr(self, f"{loop}_{t}")[axis] for t in TERMS)

    def motor_cubic(self, vehicle) -> tuple[float, float, float, float]:
        """The voltage-to-thrust cubic the motors of `vehicle` fly with when `battery_v` is set
        (`VMOTOR2THRUST`); zeros when the thrust is battery-compensated.

        Raises
        ------
        ValueError
            A FieldError naming gains.pid.battery_v for a vehicle the firmware has no fit of.
        """
        if self.battery_v == 0.0:
            return (0.0, 0.0, 0.0, 0.0)
        from quadsim.model.vehicles import name_of

        name = None if vehicle is None else name_of(vehicle)
        if name not in VMOTOR2THRUST:
            raise FieldError("gains.pid.battery_v", "an uncompensated build needs the motors' voltage-to-thrust fit "
                             f"of a catalogue Crazyflie ({', '.join(VMOTOR2THRUST)}), got "
                             f"{name or 'another vehicle'}")
        return VMOTOR2THRUST[name]

    def packed(self, vehicle=None, *, design_yaw_rad: float = 0.0) -> np.ndarray:
        """(N_GAINS,) kernel gain vector (layout.G_PID_*; the vehicle gives the motors' cubic when
        `battery_v` is set)."""
        g = np.zeros(N_GAINS)
        for li, loop in enumerate(LOOPS):
            for axis in range(3):
                j = 3 * li + axis
                g[G_PID + N_PID_GAINS * j:G_PID + N_PID_GAINS * (j + 1)] = self.pid(loop, axis)
        g[G_PID_THRUST_BASE], g[G_PID_THRUST_MIN] = self.thrust_base, self.thrust_min
        g[G_PID_RP_LIMIT:G_PID_RP_LIMIT + 2] = self.rp_limit
        g[G_PID_VEL_MAX:G_PID_VEL_MAX + 3] = self.vel_max
        g[G_PID_BATTERY_V] = self.battery_v
        g[G_PID_VMOTOR:G_PID_VMOTOR + 4] = self.motor_cubic(vehicle)
        return g

    def to_dict(self) -> dict:
        out: dict = {}
        for f in dataclasses.fields(self):
            val = getattr(self, f.name)
            out[f.name] = float(val) if isinstance(val, float) else list(val)
        return out


PRESETS = presets_of("pid")
for _vehicle in ("cf2x_L250", "cf2x_P250", "cf2x_T350"):
    PRESETS.register(f"firmware-{_vehicle}", FirmwarePIDGains())
PRESETS.register("firmware-cf21B_500", FirmwarePIDGains(rate_kp=(200.0, 200.0, 120.0), rate_ki=(400.0, 400.0, 16.7),
                                                        thrust_base=30000.0))
