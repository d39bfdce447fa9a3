"""LQR on the hover-linearised model (report §2.2, eqs. 12-13, Table 2).

Linear model about hover at yaw ψ: q̇ = A(ψ)q + Bu with q = (r, ṙ, (φ, θ, ψ), (p, q, r)) (12,)
and u = (u1 - m·g [N], M1, M2, M3 [N·m]) (4,):
    ẍ = g(θ cosψ + φ sinψ),  ÿ = g(θ sinψ - φ cosψ)   (report eqs. 7-8),  z̈ = u1/m,
    (φ̇, θ̇, ψ̇) = (p, q, r),  (ṗ, q̇, ṙ) = M / (Ixx, Iyy, Izz).

Input units. "physical": R weighs (N, N·m)², as the report. With Table 2 (R = 1e-5) the gains are
~7e3 N/m and ~1e4 N·m/rad, far beyond what the rotors give, so the loop runs into the thrust
limits (bang-bang). "acceleration": R weighs the inputs as accelerations, ũ = (u1/m [m/s²],
M/I [rad/s²]), i.e. B̃ = B·S with S = diag(m, Ixx, Iyy, Izz) and K = S·K̃: the scaling that
makes Q and R comparable and the tuning sensible (the `tuned` preset).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from quadsim.kernel.layout import CTRL_LQR, G_COS_YAW0, G_FEEDFORWARD, G_K, G_SIN_YAW0, N_GAINS
from quadsim.model import _validate as v
from quadsim.model._validate import FieldError
from quadsim.model.controllers.registry import StateFeedback, gain, presets_of
from quadsim.model.vehicle import Vehicle

REPORT_Q = (500.0, 500.0, 500.0, 100.0, 100.0, 100.0, 1000.0, 1000.0, 1000.0, 10.0, 10.0, 10.0)
REPORT_R = (1e-5, 1e-5, 1e-5, 1e-5)
# Tuned in acceleration units with feedforward by a batch sweep (README "LQR tuning"): the best
# worst-case MSE ratio to the PD preset over both helices and both start points among designs
# whose rotors stay off their limits but for the first ~0.1 s of a 1 m start offset.
TUNED_Q = (2000.0, 2000.0, 2000.0, 60.0, 60.0, 60.0, 20.0, 20.0, 5.0, 1.0, 1.0, 1.0)
TUNED_R = (1.0, 1.0e-4, 1.0e-4, 1.0e-4)
INPUT_UNITS = ("physical", "acceleration")


def hover_linearization(vehicle: Vehicle, yaw_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(A (12, 12), B (12, 4)) of report eqs. (12)-(13) at hover with yaw ψ = yaw_rad."""
    g, m = vehicle.gravity_mps2, vehicle.mass_kg
    s, c = np.sin(yaw_rad), np.cos(yaw_rad)
    A = np.zeros((12, 12))
    A[0:3, 3:6] = np.eye(3)
    A[3, 6], A[3, 7] = g * s, g * c
    A[4, 6], A[4, 7] = -g * c, g * s
    A[6:9, 9:12] = np.eye(3)
    B = np.zeros((12, 4))
    B[5, 0] = 1.0 / m
    B[9:12, 1:4] = np.diag(1.0 / np.asarray(vehicle.inertia_kgm2))
    return A, B


def _check_weight(name: str, M: np.ndarray, n: int, *, definite: bool) -> np.ndarray:
    M = np.asarray(M, dtype=float)
    if M.shape != (n, n):
        raise FieldError(name, f"expected a {n}x{n} matrix, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise FieldError(name, "must be finite")
    if not np.allclose(M, M.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(M).max())):
        raise FieldError(name, "must be symmetric")
    lam = np.linalg.eigvalsh(M)
    tol = 1e-12 * max(1.0, np.abs(lam).max())
    if definite and lam.min() <= 0.0:
        raise FieldError(name, f"must be positive definite (smallest eigenvalue {lam.min():.3g})")
    if not definite and lam.min() < -tol:
        raise FieldError(name, f"must be positive semi-definite (smallest eigenvalue {lam.min():.3g})")
    return M


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray):
    """(K (m, n), S (n, n), closed-loop eigenvalues (n,)) of the continuous-time LQR
    min ∫ qᵀQq + uᵀRu, u = -Kq, via python-control's `lqr` (Riccati solve).
    Raises ValueError naming Q or R when they are not symmetric PSD / PD."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    Q = _check_weight("Q", Q, A.shape[0], definite=False)
    R = _check_weight("R", R, B.shape[1], definite=True)
    import control

    try:
        K, S, E = control.lqr(A, B, Q, R)
    except Exception as exc:  # slycot/scipy raise assorted types for unstabilisable designs
        raise FieldError("gains.lqr", f"no LQR design for these Q and R ({exc}); check for weights near 0 or "
                         f"very far apart") from None
    return np.asarray(K), np.asarray(S), np.asarray(E)


@dataclass(frozen=True)
class LQRDesign:
    """Result of an LQR design: K (4, 12) in physical units (u = K·(q_des - q)), Riccati solution
    S (12, 12) of the scaled problem (of the physical one if only that could be solved),
    closed-loop eigenvalues (12,), the model A, B, yaw."""

    K: np.ndarray
    S: np.ndarray
    eigenvalues: np.ndarray
    A: np.ndarray
    B: np.ndarray
    yaw_rad: float


@functools.lru_cache(maxsize=256)
def _design(gains: LQRGains, vehicle: Vehicle, yaw_rad: float) -> LQRDesign:
    A, B = hover_linearization(vehicle, yaw_rad)
    S_u = gains.input_scale(vehicle)
    try:
        K_scaled, S, E = lqr_gain(A, B * S_u, np.diag(gains.q_diag), np.diag(gains.r_diag))
        K = S_u[:, None] * K_scaled
    except ValueError:
        if np.all(S_u == 1.0):
            raise
        # The same problem in physical units (uᵀ·S⁻¹R̃S⁻¹·u = ũᵀR̃ũ): the Riccati solver may handle
        # it when the scaled one is too ill-conditioned (a physical R of 1e-5 is 2e-15 in
        # acceleration units). Only tried when the scaled solve fails, so working designs are unchanged.
        K, S, E = lqr_gain(A, B, np.diag(gains.q_diag), np.diag(np.asarray(gains.r_diag) / S_u**2))
    for arr in (K, S, E, A, B):
        arr.setflags(write=False)
    return LQRDesign(K=K, S=S, eigenvalues=E, A=A, B=B, yaw_rad=yaw_rad)


@dataclass(frozen=True)
class LQRGains:
    """Weights of the LQR at hover (report §2.2); `design` turns them into the gain matrix K.

    Defaults: report Table 2, whose Q tail is cut off in the report after "10, 1": we use 10 for
    each of the last three.

    Attributes
    ----------
    q_diag : (12,) float, default report Table 2
        State weights for (x, y, z [1/m²], ẋ, ẏ, ż [s²/m²], φ, θ, ψ [1/rad²], p, q, r [s²/rad²]);
        each ≥ 0.
    r_diag : (4,) float, default (1e-05, 1e-05, 1e-05, 1e-05)
        Input weights of (F, M1, M2, M3) in `input_units`; each > 0.
    input_units : {'physical', 'acceleration'}, default 'physical'
        physical: R weighs N, N·m (report); acceleration: R weighs m/s², rad/s² (module docstring).
    feedforward : bool, default False
        Add the trajectory's acceleration (thrust and tilt) to the law.

    Raises
    ------
    ValueError
        A `FieldError` naming gains.lqr.<field>: a weight vector of the wrong length or sign,
        an unknown input_units, a feedforward that is not a bool.

    Examples
    --------
    >>> from quadsim.model.controllers import LQRGains
    >>> g = LQRGains.preset("tuned")
    >>> g.input_units, g.feedforward, LQRGains().input_units
    ('acceleration', True, 'physical')
    >>> LQRGains(input_units="si")
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: gains.lqr.input_units: 'si' is not one of physical, acceleration
    """

    q_diag: tuple = gain(REPORT_Q, unit="", lo=1e-3, hi=1e6, scale="log",
                         labels=("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r"),
                         note="x y z [1/m²], vx vy vz [s²/m²], roll pitch yaw [1/rad²], p q r [s²/rad²]")
    r_diag: tuple = gain(REPORT_R, unit="", lo=1e-8, hi=1e3, scale="log", labels=("F", "M1", "M2", "M3"),
                         note="F, M1, M2, M3 in input_units")
    input_units: str = gain("physical", unit="", choices=INPUT_UNITS, note="physical | acceleration",
                            help="physical: R weighs N, N·m (report); acceleration: R weighs m/s², rad/s²")
    feedforward: bool = gain(False, unit="", help="add the trajectory's acceleration to the law",
                             note="add the trajectory acceleration to the law")

    name: ClassVar[str] = "lqr"
    ctrl_id: ClassVar[int] = CTRL_LQR

    def __post_init__(self):
        object.__setattr__(self, "q_diag", v.vector("gains.lqr.q_diag", self.q_diag, 12, sign="nonnegative"))
        object.__setattr__(self, "r_diag", v.vector("gains.lqr.r_diag", self.r_diag, 4, sign="positive"))
        if self.input_units not in INPUT_UNITS:
            raise FieldError("gains.lqr.input_units", f"{self.input_units!r} is not one of {', '.join(INPUT_UNITS)}")
        if not isinstance(self.feedforward, (bool, np.bool_)):
            raise FieldError("gains.lqr.feedforward", f"expected true or false, got {self.feedforward!r}")

    @classmethod
    def preset(cls, name: str = "report") -> LQRGains:
        """A preset by name.

        'report': Table 2 in physical units, no feedforward. 'tuned': acceleration units with
        feedforward, tuned to beat the PD preset on both helices (README).

        Parameters
        ----------
        name : {'report', 'tuned'}, default 'report'
            The preset's name.

        Returns
        -------
        LQRGains
            The preset's weights.

        Raises
        ------
        ValueError
            For a name that is not one of its two presets, which the message lists.

        Examples
        --------
        >>> from quadsim.model.controllers import LQRGains
        >>> LQRGains.preset() == LQRGains(), LQRGains.preset("tuned").r_diag[0]
        (True, 1.0)
        """
        return PRESETS.entry(name)

    def input_scale(self, vehicle: Vehicle) -> np.ndarray:
        """S (4,): u = S·ũ, with ũ the inputs in which r_diag is expressed."""
        if self.input_units == "physical":
            return np.ones(4)
        return np.array([vehicle.mass_kg, *vehicle.inertia_kgm2])

    def design(self, vehicle: Vehicle, yaw_rad: float = 0.0) -> LQRDesign:
        """LQR design on A(yaw_rad), B of `vehicle` (cached: gains, vehicle and yaw are immutable).

        Parameters
        ----------
        vehicle : Vehicle
            The model the design linearises at hover.
        yaw_rad : float, default 0.0
            The hover yaw ψ of the linearisation [rad].

        Returns
        -------
        LQRDesign
            K (4, 12) in physical units (u = K·(q_des - q)), the Riccati solution S, the
            closed-loop eigenvalues (12,), the model A, B and the yaw; read-only arrays.

        Raises
        ------
        ValueError
            A `FieldError` naming gains.lqr when the Riccati equation has no solution for these
            weights.

        Examples
        --------
        >>> from quadsim.model.controllers import LQRGains
        >>> from quadsim.model.vehicle import Vehicle
        >>> d = LQRGains.preset("tuned").design(Vehicle())
        >>> d.K.shape, bool((d.eigenvalues.real < 0).all())
        ((4, 12), True)
        """
        return _design(self, vehicle, float(yaw_rad))

    def packed(self, vehicle: Vehicle, *, design_yaw_rad: float = 0.0) -> np.ndarray:
        """(N_GAINS,) kernel gain vector: K designed at ψ0 = design_yaw_rad, then flags."""
        g = np.zeros(N_GAINS)
        g[G_K:G_K + 48] = self.design(vehicle, design_yaw_rad).K.reshape(-1)
        g[G_FEEDFORWARD] = 1.0 if self.feedforward else 0.0
        g[G_SIN_YAW0], g[G_COS_YAW0] = np.sin(design_yaw_rad), np.cos(design_yaw_rad)
        return g

    def to_dict(self) -> dict:
        return {"q_diag": list(self.q_diag), "r_diag": list(self.r_diag),
                "input_units": self.input_units, "feedforward": bool(self.feedforward)}


def linearised(g: LQRGains) -> StateFeedback:
    """The law at hover is its own state feedback, designed on the controller's vehicle."""
    return StateFeedback(lambda vehicle, yaw_rad: np.asarray(g.design(vehicle, yaw_rad).K, dtype=float))


PRESETS = presets_of("lqr")
PRESETS.register("report", LQRGains())
PRESETS.register("tuned", LQRGains(q_diag=TUNED_Q, r_diag=TUNED_R, input_units="acceleration", feedforward=True))
