"""The vehicle: rigid-body and rotor parameters as an immutable record, with the `crazyflie` preset
(the catalogue of named vehicles is `quadsim.model.vehicles`).

Frames: world W is z-up; body b has b1 forward, b2 left, b3 up.

Two rotor models (`Vehicle.rotor_model`):
- "report" (the default): the course's rotors in "+" layout: 1 on +b1, 2 on +b2, 3 on -b1, 4 on -b2;
  thrust kF·ω², 1 and 3 give +kM·ω² yaw moment, 2 and 4 give -kM·ω² (report eqs. 1-2;
  docs/internals.md §1.4); instant motors, or a first-order lag.
- "identified": rotors as drone-models' first-principles model writes them: the sign matrix
  `mixing` (rows roll, pitch, yaw; "+" or "x" layout) with moments L·S₀·f, L·S₁·f and S₂·τ,
  thrust and drag torque polynomials in the rotor speed [rpm], rotor-speed dynamics with separate
  spin-up and spin-down terms, and the propellers' gyroscopic torque.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim.kernel.layout import (  # the packed vehicle vector's slots
    N_VEHICLE,
    P_A0,
    P_A1,
    P_A2,
    P_B0,
    P_B1,
    P_B2,
    P_DX,
    P_DY,
    P_DZ,
    P_FMAX,
    P_FMIN,
    P_G,
    P_GAMMA,
    P_IDENTIFIED,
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
    P_JPROP,
    P_KAPPA,
    P_KDN1,
    P_KDN2,
    P_KF,
    P_KM,
    P_KUP1,
    P_KUP2,
    P_L,
    P_MASS,
    P_MIX,
    P_MOTOR_K,
    P_PWM_MAX,
    P_PWM_MIN,
    P_YAW_ROTORS,
)
from quadsim.model import _validate as v
from quadsim.model._validate import FieldError
from quadsim.model.fields import declare
from quadsim.model.registry import Registry

PLUS_MIXING = ((0.0, 1.0, 0.0, -1.0), (-1.0, 0.0, 1.0, 0.0), (1.0, -1.0, 1.0, -1.0))  # the report's "+" rotors
# The named vehicles (`Vehicle.preset`): filled by quadsim.model.vehicles, which `import quadsim` loads
CATALOGUE: Registry = Registry("vehicle", scope="the catalogue")
ROTOR_MODELS = ("report", "identified")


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
    rotor_model : {"report", "identified"}, default "report"
        "report": the fields above describe the rotors (kF·ω², kM·ω², "+" layout, optional lag).
        "identified": the fields below do (the identified Crazyflies of `quadsim.model.vehicles`);
        k_f and k_m then hold the polynomials' quadratic terms, for the linear analysis.
    mixing : 3 rows of 4, default the "+" layout
        Sign matrix S (rows roll, pitch, yaw; one column per rotor): M1 = L·S₀·f, M2 = L·S₁·f,
        M3 = S₂·τ (identified rotors; the report's rotors are always "+").
    thrust_poly : (a0, a1, a2), default zeros
        Rotor thrust f = a0 + a1·ω + a2·ω² [N, N/rpm, N/rpm²], ω in rpm (identified rotors).
    torque_poly : (b0, b1, b2), default zeros
        Rotor drag torque τ = b0 + b1·ω + b2·ω² [N·m, N·m/rpm, N·m/rpm²] (identified rotors).
    rotor_dynamics : (k_up1, k_up2, k_dn1, k_dn2), default zeros
        ω̇ = k_up1·(u − ω) + k_up2·(u² − ω²) while the command u > ω, else the k_dn terms
        [1/s, 1/(rpm·s)] (identified rotors).
    prop_inertia_kgm2 : float, default 0.0
        One propeller's inertia about its axis [kg·m²]: its gyroscopic and spin-up torques.
    thrust_to_torque_m : float, default 0.0
        κ [m]: the mixer's yaw allocation τ = κ·f (identified rotors; the report's uses kM/kF).
    pwm_range : (pwm_min, pwm_max), default (0, 0)
        The firmware's motor PWM range, where its controller needs it (0, 0: none).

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

    mass_kg: float = declare(0.030, unit="kg", doc="total mass m")
    gravity_mps2: float = declare(9.81, unit="m/s²", doc="gravity g")
    inertia_kgm2: tuple[float, float, float] = declare((1.43e-5, 1.43e-5, 2.89e-5), unit="kg·m²", kind="vec3",
                                                    doc="principal inertia (Ixx, Iyy, Izz) about the body axes")
    arm_length_m: float = declare(0.046, unit="m", doc="L, centre of mass to each rotor axis")
    k_f: float = declare(6.11e-8, unit="N/rpm²", doc="thrust coefficient kF: F_i = kF·ω_i²")
    k_m: float = declare(1.5e-9, unit="N·m/rpm²", doc="yaw-moment coefficient kM: M_i = ±kM·ω_i²")
    thrust_min_frac: float = declare(0.05, doc="lowest thrust of one rotor, as a fraction of m·g/4")
    thrust_max_frac: float = declare(2.5, doc="highest thrust of one rotor, as a fraction of m·g/4")
    drag_Nspm: tuple[float, float, float] = declare((0.05, 0.05, 0.0), unit="N·s/m", kind="vec3",
                                                 doc="linear drag along b1, b2, b3: f_w = -R·D·Rᵀ·v_w")
    motor_lag_per_s: float | None = declare(None, unit="1/s", kind="optional",
                                         doc="first-order motor lag k in ω̇ = k(ω_des - ω); none: ideal motors")
    yaw_through_rotors: bool = declare(True, doc="the yaw moment is allocated to and limited by the rotors "
                                              "(false: passed through unclamped, as the course simulator)")
    rotor_model: str = declare("report", choices=ROTOR_MODELS,
                            doc="report: kF·ω² rotors in + layout; identified: the fields below")
    mixing: tuple = declare(PLUS_MIXING, kind="points",
                         doc="sign matrix S (rows roll, pitch, yaw; a column per rotor): M = (L·S₀·f, L·S₁·f, S₂·τ)")
    thrust_poly: tuple[float, float, float] = declare((0.0, 0.0, 0.0), unit="N, N/rpm, N/rpm²", kind="vector",
                                                   doc="rotor thrust f = a0 + a1·ω + a2·ω² (identified rotors)")
    torque_poly: tuple[float, float, float] = declare((0.0, 0.0, 0.0), unit="N·m, N·m/rpm, N·m/rpm²", kind="vector",
                                                   doc="rotor drag torque τ = b0 + b1·ω + b2·ω² (identified rotors)")
    rotor_dynamics: tuple[float, float, float, float] = declare(
        (0.0, 0.0, 0.0, 0.0), unit="1/s, 1/(rpm·s)", kind="vector",
        doc="ω̇ = k_up1(u − ω) + k_up2(u² − ω²) spinning up, k_dn1, k_dn2 spinning down (identified rotors)")
    prop_inertia_kgm2: float = declare(0.0, unit="kg·m²", doc="one propeller's inertia about its axis")
    thrust_to_torque_m: float = declare(0.0, unit="m", doc="κ: the mixer's yaw allocation τ = κ·f (identified rotors)")
    pwm_range: tuple[float, float] = declare((0.0, 0.0), kind="vector",
                                             doc="the firmware's motor PWM range (0, 0: none)")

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
        self._check_rotor_model()

    def _check_rotor_model(self) -> None:
        set_ = object.__setattr__
        if self.rotor_model not in ROTOR_MODELS:
            raise FieldError("vehicle.rotor_model",
                             f"expected one of {', '.join(ROTOR_MODELS)}, got {self.rotor_model!r}")
        rows = self.mixing
        if not (isinstance(rows, tuple | list) and len(rows) == 3
                and all(isinstance(r, tuple | list) and len(r) == 4 for r in rows)):
            raise FieldError("vehicle.mixing", f"expected 3 rows of 4 signs, got {rows!r}")
        mixing = tuple(tuple(float(x) for x in r) for r in rows)
        if any(x not in (-1.0, 0.0, 1.0) for r in mixing for x in r):
            raise FieldError("vehicle.mixing", f"expected signs -1, 0 or 1, got {rows!r}")
        set_(self, "mixing", mixing)
        set_(self, "thrust_poly", v.vector("vehicle.thrust_poly", self.thrust_poly, 3))
        set_(self, "torque_poly", v.vector("vehicle.torque_poly", self.torque_poly, 3))
        set_(self, "rotor_dynamics", v.vector("vehicle.rotor_dynamics", self.rotor_dynamics, 4, sign="nonnegative"))
        set_(self, "prop_inertia_kgm2", v.nonnegative("vehicle.prop_inertia_kgm2", self.prop_inertia_kgm2))
        set_(self, "thrust_to_torque_m", v.nonnegative("vehicle.thrust_to_torque_m", self.thrust_to_torque_m))
        set_(self, "pwm_range", v.vector("vehicle.pwm_range", self.pwm_range, 2, sign="nonnegative"))
        if self.pwm_range != (0.0, 0.0) and not self.pwm_range[1] > self.pwm_range[0]:
            raise FieldError("vehicle.pwm_range", f"pwm_max must exceed pwm_min, got {self.pwm_range!r}")
        if self.rotor_model == "report":
            if mixing != PLUS_MIXING:
                raise FieldError("vehicle.mixing", "the report's rotors are in + layout; set "
                                 "rotor_model = identified for another mixing", related=("vehicle.rotor_model",))
            return
        a0, a1, a2 = self.thrust_poly
        if not a2 > 0.0:
            raise FieldError("vehicle.thrust_poly", f"identified rotors need a quadratic term a2 > 0, got {a2!r}")
        if not self.thrust_to_torque_m > 0.0:
            raise FieldError("vehicle.thrust_to_torque_m", "identified rotors need κ > 0 for the mixer")
        k_up1, k_up2, k_dn1, k_dn2 = self.rotor_dynamics
        if not (k_up1 + k_up2 > 0.0 and k_dn1 + k_dn2 > 0.0):
            raise FieldError("vehicle.rotor_dynamics", "identified rotors need a spin-up and a spin-down term > 0")
        if self.motor_lag_per_s is not None:
            raise FieldError("vehicle.motor_lag_per_s", "identified rotors have their own dynamics "
                             "(vehicle.rotor_dynamics); leave the lag unset", related=("vehicle.rotor_model",))
        if not self.yaw_through_rotors:
            raise FieldError("vehicle.yaw_through_rotors", "identified rotors always carry the yaw")
        row_r, row_p, row_y = (np.array(r) for r in mixing)
        if not (row_r.sum() == 0 and row_p.sum() == 0 and row_y.sum() == 0 and row_r @ row_p == 0
                and row_r @ row_y == 0 and row_p @ row_y == 0 and abs(row_y).sum() == 4):
            raise FieldError("vehicle.mixing", "the rows must be balanced and orthogonal (a + or x "
                             f"quadrotor), got {rows!r}")

    @property
    def identified(self) -> bool:
        """True for identified rotors (`rotor_model` "identified")."""
        return self.rotor_model == "identified"

    @property
    def layout(self) -> str:
        """"+" (a rotor on each body axis: a zero in the roll row) or "x"."""
        return "+" if 0.0 in self.mixing[0] else "x"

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
        kf = scale["k_f_pct"]
        thrust_poly, torque_poly = self.thrust_poly, self.torque_poly
        if self.identified:  # the thrust and torque curves scale as kF and kM do
            a0, a1, a2 = self.thrust_poly
            b0, b1, b2 = self.torque_poly
            thrust_poly, torque_poly = (a0 * kf, a1 * kf, a2 * kf), (b0 * kf, b1 * kf, b2 * kf)
        return replace(self, thrust_poly=thrust_poly, torque_poly=torque_poly, mass_kg=self.mass_kg * scale["mass_pct"],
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

    def rotor_speed_rpm(self, thrust_N: float | np.ndarray) -> np.ndarray:
        """Rotor speed ω [rpm] that produces thrust_N (any shape) [N]: ω = sqrt(F/kF), or for
        identified rotors the thrust polynomial's positive root."""
        f = np.asarray(thrust_N, dtype=float)
        if self.identified:
            a0, a1, a2 = self.thrust_poly
            return (-a1 + np.sqrt(a1 * a1 - 4.0 * a2 * (a0 - f))) / (2.0 * a2)
        return np.sqrt(np.maximum(f, 0.0) / self.k_f)

    def rotor_thrust_N(self, speed_rpm: float | np.ndarray) -> np.ndarray:
        """Rotor thrust [N] at rotor speed speed_rpm (any shape) [rpm]: kF·ω², or the polynomial."""
        w = np.asarray(speed_rpm, dtype=float)
        if self.identified:
            a0, a1, a2 = self.thrust_poly
            return a0 + a1 * w + a2 * w * w
        return self.k_f * w * w

    @staticmethod
    def preset(name: str) -> Vehicle:
        """A named vehicle of the catalogue (`quadsim.model.vehicles`): 'report', 'cf2x_L250', ...

        Raises
        ------
        ValueError
            Naming `vehicle` and the choices, for an unknown name.

        Examples
        --------
        >>> from quadsim import Vehicle
        >>> Vehicle.preset("report") == Vehicle(), Vehicle.preset("cf2x_L250").layout
        (True, 'x')
        """
        return CATALOGUE.entry(name).vehicle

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
        p[P_MIX:P_MIX + 12] = np.array(self.mixing).ravel()
        p[P_A0], p[P_A1], p[P_A2] = self.thrust_poly
        p[P_B0], p[P_B1], p[P_B2] = self.torque_poly
        p[P_KUP1], p[P_KUP2], p[P_KDN1], p[P_KDN2] = self.rotor_dynamics
        p[P_JPROP], p[P_KAPPA] = self.prop_inertia_kgm2, self.thrust_to_torque_m
        p[P_PWM_MIN], p[P_PWM_MAX] = self.pwm_range
        p[P_IDENTIFIED] = 1.0 if self.identified else 0.0
        return p


def crazyflie(**overrides) -> Vehicle:
    """The course simulator's Crazyflie 2.0 model (docs/internals.md §1.1); keyword overrides allowed.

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
