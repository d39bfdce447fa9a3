"""The vehicle: rigid-body and rotor parameters as an immutable record, with the `crazyflie` preset.

Frames: world W is z-up; body b has b1 forward (rotor 1), b2 left (rotor 2), b3 up.
Rotors in "+" layout: 1 on +b1, 2 on +b2, 3 on -b1, 4 on -b2; 1 and 3 give +kM·ω² yaw moment,
2 and 4 give -kM·ω² (report eqs. 1-2; docs/architecture.md §1.4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim.kernel.layout import (  # the packed vehicle vector's slots
    N_VEHICLE,
    P_DX,
    P_DY,
    P_DZ,
    P_FMAX,
    P_FMIN,
    P_G,
    P_GAMMA,
    P_INV_2L,
    P_INV_4GAMMA,
    P_INV_G,
    P_INV_IXX,
    P_INV_IYY,
    P_INV_IZZ,
    P_INV_MASS,
    P_IXX,
    P_IYY,
    P_IZZ,
    P_KF,
    P_KM,
    P_L,
    P_MASS,
    P_MOTOR_K,
    P_YAW_ROTORS,
)
from quadsim.model import _validate as v
from quadsim.model._validate import FieldError
from quadsim.model.fields import spec


@dataclass(frozen=True)
class Vehicle:
    """Rigid-body quadrotor: the plant's mass, inertia, rotors, limits, drag and motors.

    Immutable and hashable; every field is checked on construction. The defaults are the course
    simulator's Crazyflie 2.0 (`crazyflie`).

    Attributes
    ----------
    mass_kg : float, default 0.030
        Total mass m [kg].
    gravity_mps2 : float, default 9.81
        Gravity g [m/s²].
    inertia_kgm2 : (3,) float, default (1.43e-5, 1.43e-5, 2.89e-5)
        Principal inertia diag(Ixx, Iyy, Izz) about the body axes [kg·m²].
    arm_length_m : float, default 0.046
        L, centre of mass to each rotor axis [m].
    k_f : float, default 6.11e-8
        Thrust coefficient kF [N/rpm²]: F_i = kF·ω_i².
    k_m : float, default 1.5e-9
        Yaw-moment coefficient kM [N·m/rpm²]: M_i = ±kM·ω_i².
    thrust_min_frac, thrust_max_frac : float, default 0.05 and 2.5
        Per-rotor thrust limits as fractions of m·g/4 (course simulator: 0.05 and 2.5).
    drag_Nspm : (3,) float, default (0.05, 0.05, 0.0)
        Linear drag coefficients along b1, b2, b3 [N·s/m]; force f_w = -R·D·Rᵀ·v_w.
    motor_lag_per_s : float or None, default None
        First-order motor lag gain k [1/s] in ω̇ = k(ω_des - ω); None = ideal motors.
    yaw_through_rotors : bool, default True
        True (default) = all four inputs are allocated to the rotors and limited by their thrust
        bounds; False = the course simulator's shortcut, where the yaw moment M3 is passed through
        unclamped. Both give identical PD runs of the report (no rotor saturates); the report's
        LQR (yaw gain ~1e4 N·m/rad) diverges within 5 ms under the shortcut at any practical
        fixed rate, hence the default (README, "Departures").

    Raises
    ------
    ValueError
        A `FieldError` naming the field (vehicle.<field>): a non-finite or non-positive mass,
        inertia, arm length, kF or kM or motor lag, a negative gravity, thrust fraction or drag,
        a vector that is not 3 numbers, or thrust_max_frac not above thrust_min_frac.

    Examples
    --------
    >>> from quadsim.model.vehicle import Vehicle
    >>> Vehicle().hover_thrust_N
    0.2943
    >>> Vehicle(mass_kg=0.032).mass_kg, Vehicle().yaw_through_rotors
    (0.032, True)
    >>> Vehicle(thrust_min_frac=3.0)
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: vehicle.thrust_max_frac: must exceed vehicle.thrust_min_frac
    """

    mass_kg: float = spec(0.030, unit="kg", doc="total mass m")
    gravity_mps2: float = spec(9.81, unit="m/s²", doc="gravity g")
    inertia_kgm2: tuple[float, float, float] = spec((1.43e-5, 1.43e-5, 2.89e-5), unit="kg·m²", kind="vec3",
                                                    doc="principal inertia (Ixx, Iyy, Izz) about the body axes")
    arm_length_m: float = spec(0.046, unit="m", doc="L, centre of mass to each rotor axis")
    k_f: float = spec(6.11e-8, unit="N/rpm²", doc="thrust coefficient kF: F_i = kF·ω_i²")
    k_m: float = spec(1.5e-9, unit="N·m/rpm²", doc="yaw-moment coefficient kM: M_i = ±kM·ω_i²")
    thrust_min_frac: float = spec(0.05, doc="lowest thrust of one rotor, as a fraction of m·g/4")
    thrust_max_frac: float = spec(2.5, doc="highest thrust of one rotor, as a fraction of m·g/4")
    drag_Nspm: tuple[float, float, float] = spec((0.05, 0.05, 0.0), unit="N·s/m", kind="vec3",
                                                 doc="linear drag along b1, b2, b3: f_w = -R·D·Rᵀ·v_w")
    motor_lag_per_s: float | None = spec(None, unit="1/s", kind="optional",
                                         doc="first-order motor lag k in ω̇ = k(ω_des - ω); none: ideal motors")
    yaw_through_rotors: bool = spec(True, doc="the yaw moment is allocated to and limited by the rotors "
                                              "(false: passed through unclamped, as the course simulator)")

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "mass_kg", v.positive("vehicle.mass_kg", self.mass_kg))
        set_(self, "gravity_mps2", v.nonnegative("vehicle.gravity_mps2", self.gravity_mps2))
        set_(self, "inertia_kgm2", v.vector("vehicle.inertia_kgm2", self.inertia_kgm2, 3, sign="positive"))
        set_(self, "arm_length_m", v.positive("vehicle.arm_length_m", self.arm_length_m))
        set_(self, "k_f", v.positive("vehicle.k_f", self.k_f))
        set_(self, "k_m", v.positive("vehicle.k_m", self.k_m))
        set_(self, "thrust_min_frac", v.nonnegative("vehicle.thrust_min_frac", self.thrust_min_frac))
        set_(self, "thrust_max_frac", v.positive("vehicle.thrust_max_frac", self.thrust_max_frac))
        if self.thrust_max_frac <= self.thrust_min_frac:
            raise FieldError("vehicle.thrust_max_frac", "must exceed {0}", related=("vehicle.thrust_min_frac",))
        set_(self, "drag_Nspm", v.vector("vehicle.drag_Nspm", self.drag_Nspm, 3, sign="nonnegative"))
        if self.motor_lag_per_s is not None:
            set_(self, "motor_lag_per_s", v.positive("vehicle.motor_lag_per_s", self.motor_lag_per_s))
        set_(self, "yaw_through_rotors", bool(self.yaw_through_rotors))

    def with_errors(self, *, mass_pct: float = 0.0, inertia_pct: float = 0.0, k_f_pct: float = 0.0,
                    arm_pct: float = 0.0) -> Vehicle:
        """This vehicle with relative parameter errors [%].

        Mass (1 + mass_pct/100)·m, and likewise each inertia, kF (kM scales with it: the rotors'
        kM/kF stays) and the arm length. Used as the plant of a scenario whose model is this
        vehicle (`--mass-error PCT`, ...).

        Parameters
        ----------
        mass_pct : float, default 0.0
            Relative error of the mass m [%].
        inertia_pct : float, default 0.0
            Relative error of each principal inertia Ixx, Iyy, Izz [%].
        k_f_pct : float, default 0.0
            Relative error of kF, and of kM with it [%].
        arm_pct : float, default 0.0
            Relative error of the arm length L [%].

        Returns
        -------
        Vehicle
            A new vehicle; the other fields are this one's.

        Raises
        ------
        ValueError
            A `FieldError` naming errors.<name> for a non-finite error or one of -100 % or less.

        Examples
        --------
        >>> from quadsim.model.vehicle import Vehicle
        >>> plant = Vehicle().with_errors(mass_pct=10, k_f_pct=-5)
        >>> round(plant.mass_kg, 4), round(plant.k_m / plant.k_f, 5) == round(Vehicle().k_m / Vehicle().k_f, 5)
        (0.033, True)
        >>> Vehicle().with_errors(mass_pct=-100)
        Traceback (most recent call last):
        ...
        quadsim.model._validate.FieldError: errors.mass_pct: must be > -100 %, got -100
        """
        from dataclasses import replace

        scale = {}
        for name, pct in (("mass_pct", mass_pct), ("inertia_pct", inertia_pct), ("k_f_pct", k_f_pct),
                          ("arm_pct", arm_pct)):
            f = 1.0 + v.finite(f"errors.{name}", pct) / 100.0
            if not f > 0.0:
                raise FieldError(f"errors.{name}", f"must be > -100 %, got {pct:g}")
            scale[name] = f
        return replace(self, mass_kg=self.mass_kg * scale["mass_pct"],
                       inertia_kgm2=(self.inertia_kgm2[0] * scale["inertia_pct"],
                                     self.inertia_kgm2[1] * scale["inertia_pct"],
                                     self.inertia_kgm2[2] * scale["inertia_pct"]),
                       k_f=self.k_f * scale["k_f_pct"], k_m=self.k_m * scale["k_f_pct"],
                       arm_length_m=self.arm_length_m * scale["arm_pct"])

    @property
    def hover_thrust_N(self) -> float:
        """Total thrust m·g [N] that holds hover.

        Returns
        -------
        float
            m·g [N].

        Examples
        --------
        >>> from quadsim.model.vehicle import Vehicle
        >>> Vehicle().hover_thrust_N
        0.2943
        """
        return self.mass_kg * self.gravity_mps2

    @property
    def rotor_thrust_limits_N(self) -> tuple[float, float]:
        """(min, max) thrust of one rotor [N].

        Returns
        -------
        tuple of float
            (thrust_min_frac, thrust_max_frac) times m·g/4 [N].

        Examples
        --------
        >>> from quadsim.model.vehicle import Vehicle
        >>> round(Vehicle().rotor_thrust_limits_N[1], 4)
        0.1839
        """
        quarter = self.hover_thrust_N / 4.0
        return self.thrust_min_frac * quarter, self.thrust_max_frac * quarter

    def rotor_speed_rpm(self, thrust_N: np.ndarray) -> np.ndarray:
        """Rotor speed ω [rpm] that produces thrust_N (any shape) [N]: ω = sqrt(F/kF)."""
        return np.sqrt(np.maximum(np.asarray(thrust_N, dtype=float), 0.0) / self.k_f)

    def packed(self) -> np.ndarray:
        """(N_VEHICLE,) float64 vector in the kernel's layout (see P_* indices)."""
        p = np.zeros(N_VEHICLE)
        p[P_MASS], p[P_G] = self.mass_kg, self.gravity_mps2
        p[P_IXX], p[P_IYY], p[P_IZZ] = self.inertia_kgm2
        p[P_L], p[P_KF], p[P_KM] = self.arm_length_m, self.k_f, self.k_m
        p[P_FMIN], p[P_FMAX] = self.rotor_thrust_limits_N
        p[P_DX], p[P_DY], p[P_DZ] = self.drag_Nspm
        p[P_MOTOR_K] = 0.0 if self.motor_lag_per_s is None else self.motor_lag_per_s
        p[P_YAW_ROTORS] = 1.0 if self.yaw_through_rotors else 0.0
        p[P_INV_MASS] = 1.0 / self.mass_kg
        p[P_INV_IXX], p[P_INV_IYY], p[P_INV_IZZ] = (1.0 / i for i in self.inertia_kgm2)
        p[P_GAMMA] = self.k_m / self.k_f
        p[P_INV_2L] = 0.5 / self.arm_length_m
        p[P_INV_4GAMMA] = 0.25 / p[P_GAMMA]
        p[P_INV_G] = 1.0 / self.gravity_mps2 if self.gravity_mps2 > 0.0 else np.inf
        return p


def crazyflie(**overrides) -> Vehicle:
    """The course simulator's Crazyflie 2.0 model (docs/architecture.md §1.1); keyword overrides allowed.

    Parameters
    ----------
    **overrides
        Any `Vehicle` field, e.g. mass_kg=0.032 [kg].

    Returns
    -------
    Vehicle
        `Vehicle()` with the overrides.

    Raises
    ------
    ValueError
        A `FieldError` naming a refused field (see `Vehicle`).

    Examples
    --------
    >>> from quadsim.model.vehicle import Vehicle, crazyflie
    >>> crazyflie() == Vehicle(), crazyflie(mass_kg=0.032).mass_kg
    (True, 0.032)
    """
    return Vehicle(**overrides)
