"""The world the vehicle flies in: wind (constant, a discrete 1−cos gust, Dryden turbulence), sensor
noise on what the controller measures, and measurement latency (docs/internals.md §1.7).

What the controller measures comes from two sources: the onboard IMU / attitude estimate (attitude
and body rates: `latency_s`, `noise_att_rad`, `noise_rate_rps`, fresh at every controller update)
and the position source (position and velocity: motion capture, GNSS, the flow deck's estimate;
`position_latency_s`, `position_rate_hz`, `noise_pos_m`, `noise_vel_mps`), whose measurement is
held between its updates. Unset, the position source has the IMU's latency and refreshes at every
controller update: a world written with one latency delays the whole state, as it always did.

Everything random depends only on (seed, run index): each run draws from its own PCG32 stream
(`rng_stream`), in the compiled kernel, so a run gives identical numbers whatever the thread
count, the batch composition or the order, and the plain-Python path gives the same numbers.

Dryden turbulence follows MIL-F-8785C, low-altitude form (h < 1000 ft): with h in ft (at least
10 ft) and W20 the wind speed at 20 ft (15 / 30 / 45 kt for light / moderate / severe),
    σ_w = 0.1·W20,  σ_u = σ_v = σ_w / (0.177 + 0.000823·h)^0.4,
    L_w = h,        L_u = L_v = h / (0.177 + 0.000823·h)^1.2,
and the spectra of the forms H_u ∝ 1/(1 + (L_u/V)s), H_v,w ∝ (1 + √3(L/V)s)/(1 + (L/V)s)², whose
autocorrelations are R_u(τ) = σ_u²·e^(−Vτ/L_u) and R_v,w(τ) = σ²·(1 − Vτ/(2L))·e^(−Vτ/L). V is
the frozen-turbulence speed: max(airspeed, airspeed_floor_mps), the airspeed taken as the constant
wind's speed plus the trajectory's mean ground speed unless given. Each filter is discretised
exactly (zero-order-hold white noise through the matrix exponential, Van Loan's method) at the
turbulence update step and scaled to the spec's σ from its stationary covariance, so the output σ
and autocorrelation are the spec's whatever the step: the step only sets how often the wind
changes (held in between; default every 0.01 s sample). The filter starts in its stationary
distribution. Components: u along world x, v along y, w along z (a hovering vehicle has no
meaningful flight direction).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from quadsim.kernel.layout import N_TURB
from quadsim.model import _validate as v
from quadsim.model._validate import FieldError
from quadsim.model.fields import declare
from quadsim.model.registry import Registry

FT = 0.3048  # m
KT = 0.514444  # m/s
W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}


@dataclass(frozen=True)
class Gust:
    """A discrete 1−cos gust.

    Wind amplitude_mps·½(1 − cos(2π(t − start_s)/length_s)) for start_s ≤ t ≤ start_s + length_s
    (peak amplitude at mid-gust), zero otherwise.

    Attributes
    ----------
    amplitude_mps : (3,) float, default (1.0, 0.0, 0.0)
        Peak wind of the gust in W [m/s].
    start_s : float, default 1.0
        When the gust begins [s] (≥ 0).
    length_s : float, default 1.0
        How long it lasts [s] (> 0).

    Raises
    ------
    ValueError
        A `FieldError` naming disturbance.gust.<field> for a refused value.

    Examples
    --------
    >>> from quadsim.model.disturbance import Gust
    >>> Gust(amplitude_mps=(0, 2, 0), start_s=0.5)
    Gust(amplitude_mps=(0.0, 2.0, 0.0), start_s=0.5, length_s=1.0)
    >>> Gust(length_s=0)
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: disturbance.gust.length_s: must be > 0, got 0.0
    """

    amplitude_mps: tuple[float, float, float] = declare((1.0, 0.0, 0.0), unit="m/s", kind="vec3",
                                                     doc="peak wind of the gust in W", label="gust amplitude")
    start_s: float = declare(1.0, unit="s", doc="when the gust begins", label="gust start")
    length_s: float = declare(1.0, unit="s", doc="how long it lasts", label="gust length")

    def __post_init__(self):
        object.__setattr__(self, "amplitude_mps", v.vector("disturbance.gust.amplitude_mps", self.amplitude_mps, 3))
        object.__setattr__(self, "start_s", v.nonnegative("disturbance.gust.start_s", self.start_s))
        object.__setattr__(self, "length_s", v.positive("disturbance.gust.length_s", self.length_s))


@dataclass(frozen=True)
class Turbulence:
    """Dryden turbulence (module docstring).

    severity sets W20; w20_mps, sigma_mps (u, v, w) and length_m (L_u, L_v, L_w) override the
    spec's values.

    Attributes
    ----------
    severity : {'light', 'moderate', 'severe'}, default 'light'
        MIL-F-8785C severity: sets W20 (15 / 30 / 45 kt).
    w20_mps : float or None, default None
        The wind at 20 ft [m/s], instead of the severity's.
    sigma_mps : (3,) float or None, default None
        σ of u, v, w [m/s], instead of the spec's.
    length_m : (3,) float or None, default None
        Scale lengths L_u, L_v, L_w [m], instead of the spec's.
    altitude_m : float or None, default None
        The altitude of σ and L [m]; None = the trajectory's start altitude.
    airspeed_mps : float or None, default None
        The frozen-turbulence speed [m/s]; None = constant wind speed + the trajectory's mean
        ground speed.
    airspeed_floor_mps : float, default 1.0
        The least frozen-turbulence speed [m/s].
    update_s : float, default 0.01
        The filter's update period [s] (whole physics steps).

    Raises
    ------
    ValueError
        A `FieldError` naming disturbance.turbulence.<field>: an unknown severity, a negative
        value, a non-positive scale length, floor or update period.

    Examples
    --------
    >>> from quadsim.model.disturbance import Turbulence
    >>> sigma, length = Turbulence("moderate").sigma_and_scale(altitude_m=1.0)
    >>> [round(float(x), 3) for x in sigma], round(float(length[2]), 3)
    ([3.03, 3.03, 1.543], 3.048)
    >>> Turbulence("extreme")
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: disturbance.turbulence.severity: 'extreme' is not one of light, moderate, severe
    """

    severity: str = declare("light", kind="choice", choices=tuple(W20_KT),
                         doc="MIL-F-8785C light / moderate / severe: sets W20")
    w20_mps: float | None = declare(None, unit="m/s", doc="the wind at 20 ft, instead of the severity's")
    sigma_mps: tuple[float, float, float] | None = declare(None, unit="m/s", kind="vec3",
                                                        doc="σ of u, v, w, instead of the spec's")
    length_m: tuple[float, float, float] | None = declare(None, unit="m", kind="vec3",
                                                       doc="scale lengths L_u, L_v, L_w, instead of the spec's")
    altitude_m: float | None = declare(None, unit="m", doc="the altitude of σ and L (default: the trajectory's start)")
    airspeed_mps: float | None = declare(None, unit="m/s", doc="the frozen-turbulence speed (default: wind speed + "
                                                            "the trajectory's mean ground speed)")
    airspeed_floor_mps: float = declare(1.0, unit="m/s", doc="the least frozen-turbulence speed")
    update_s: float = declare(0.01, unit="s", doc="the filter's update period (whole physics steps)")

    def __post_init__(self):
        if self.severity not in W20_KT:
            raise FieldError("disturbance.turbulence.severity", f"{self.severity!r} is not one of "
                             f"{', '.join(W20_KT)}")
        for name in ("w20_mps", "altitude_m", "airspeed_mps"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, v.nonnegative(f"disturbance.turbulence.{name}", getattr(self, name)))
        for name in ("sigma_mps", "length_m"):
            if getattr(self, name) is not None:
                sign = "nonnegative" if name == "sigma_mps" else "positive"
                object.__setattr__(self, name, v.vector(f"disturbance.turbulence.{name}", getattr(self, name), 3,
                                                        sign=sign))
        object.__setattr__(self, "airspeed_floor_mps",
                           v.positive("disturbance.turbulence.airspeed_floor_mps", self.airspeed_floor_mps))
        object.__setattr__(self, "update_s", v.positive("disturbance.turbulence.update_s", self.update_s))

    def sigma_and_scale(self, altitude_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(σ (3,) [m/s], L (3,) [m]) of u, v, w at altitude_m (MIL-F-8785C low altitude)."""
        h = max((self.altitude_m if self.altitude_m is not None else altitude_m) / FT, 10.0)
        w20 = self.w20_mps if self.w20_mps is not None else W20_KT[self.severity] * KT
        sw = 0.1 * w20
        su = sw / (0.177 + 0.000823 * h) ** 0.4
        lw = h * FT
        lu = h / (0.177 + 0.000823 * h) ** 1.2 * FT
        sigma = np.array(self.sigma_mps if self.sigma_mps is not None else (su, su, sw), dtype=float)
        length = np.array(self.length_m if self.length_m is not None else (lu, lu, lw), dtype=float)
        return sigma, length


@dataclass(frozen=True)
class Disturbance:
    """What the world does to a flight: wind, gust, turbulence, sensor noise, latency.

    The noise_* fields are σ of the Gaussian noise added to what the controller measures, at
    every controller update (position and velocity: at every update of the position source, held
    in between). Two sources: the IMU (attitude, rates; `latency_s`) and the position source
    (position, velocity; `position_latency_s`, `position_rate_hz`: unset, the IMU's latency and
    every controller update). Drag acts on the velocity relative to the air. Motor lag is a
    property of the plant (`Vehicle.motor_lag_per_s`). `preset` gives the named worlds, `with_`
    a copy with fields replaced.

    Attributes
    ----------
    wind_mps : (3,) float, default (0.0, 0.0, 0.0)
        Constant wind in W [m/s].
    gust : Gust or None, default None
        A discrete 1−cos gust (None: none).
    turbulence : Turbulence or None, default None
        Dryden turbulence (None: none).
    noise_pos_m : float, default 0.0
        σ of the noise on the measured position [m].
    noise_vel_mps : float, default 0.0
        σ of the noise on the measured velocity [m/s].
    noise_att_rad : float, default 0.0
        σ of the noise on the measured attitude (a body-frame rotation of the measured
        quaternion, σ per axis) [rad].
    noise_rate_rps : float, default 0.0
        σ of the noise on the measured body rates [rad/s].
    latency_s : float, default 0.0
        The controller sees the attitude and body rates this long ago [s] (a whole number of
        physics steps; ≤ 1 s); the position and velocity too unless position_latency_s is given.
    position_latency_s : float or None, default None
        The position source's latency [s] (a whole number of physics steps; ≤ 1 s); None: latency_s.
    position_rate_hz : float or None, default None
        The position source's update rate [Hz]: the measured position and velocity (noise
        included) are held between its updates (the inner-loop rate must be a whole multiple of
        it); None: fresh at every controller (inner-loop) update.
    seed : int, default 0
        With the run index, all the randomness (an integer ≥ 0).

    Raises
    ------
    ValueError
        A `FieldError` naming disturbance.<field>: a gust or turbulence of the wrong type, a
        negative σ or latency, a latency above 1 s, a non-positive position rate, a seed that is not an integer ≥ 0.

    Examples
    --------
    >>> from quadsim.model.disturbance import Disturbance
    >>> Disturbance().calm, Disturbance.preset("indoor").random
    (True, True)
    >>> windy = Disturbance().with_(wind_mps=(1, 0, 0))
    >>> windy.wind_mps, windy.calm, windy.random
    ((1.0, 0.0, 0.0), False, False)
    >>> Disturbance(latency_s=2)
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: disturbance.latency_s: must be ≤ 1 s, got 2
    """

    wind_mps: tuple[float, float, float] = declare((0.0, 0.0, 0.0), unit="m/s", kind="vec3", doc="constant wind in W",
                                                label="wind")
    gust: Gust | None = declare(None, kind="record", doc="a discrete 1−cos gust (Gust)")
    turbulence: Turbulence | None = declare(None, kind="record", doc="Dryden turbulence (Turbulence)")
    noise_pos_m: float = declare(0.0, unit="m", doc="σ of the noise on the measured position", label="noise position σ")
    noise_vel_mps: float = declare(0.0, unit="m/s", doc="σ of the noise on the measured velocity",
                                label="noise velocity σ")
    noise_att_rad: float = declare(0.0, unit="rad", doc="σ of the noise on the measured attitude (a body-frame "
                                                     "rotation, per axis)", label="noise attitude σ")
    noise_rate_rps: float = declare(0.0, unit="rad/s", doc="σ of the noise on the measured body rates",
                                 label="noise rates σ")
    latency_s: float = declare(0.0, unit="s", doc="the controller sees the state this long ago (whole physics steps)",
                            label="latency")
    position_latency_s: float | None = declare(None, unit="s", doc="the position source's latency (whole physics "
                                            "steps; default: latency_s)", label="position latency")
    position_rate_hz: float | None = declare(None, unit="Hz", doc="the position source's update rate: position and "
                                          "velocity held in between (default: every controller update)",
                                          label="position rate")
    seed: int = declare(0, kind="integer", doc="with the run index, all the randomness", label="seed")

    def __post_init__(self):
        object.__setattr__(self, "wind_mps", v.vector("disturbance.wind_mps", self.wind_mps, 3))
        if self.gust is not None and not isinstance(self.gust, Gust):
            raise FieldError("disturbance.gust", f"expected a Gust or None, got {type(self.gust).__name__}")
        if self.turbulence is not None and not isinstance(self.turbulence, Turbulence):
            raise FieldError("disturbance.turbulence", f"expected a Turbulence or None, got "
                             f"{type(self.turbulence).__name__}")
        for name in ("noise_pos_m", "noise_vel_mps", "noise_att_rad", "noise_rate_rps", "latency_s"):
            object.__setattr__(self, name, v.nonnegative(f"disturbance.{name}", getattr(self, name)))
        if self.position_latency_s is not None:
            object.__setattr__(self, "position_latency_s",
                               v.nonnegative("disturbance.position_latency_s", self.position_latency_s))
        for name in ("latency_s", "position_latency_s"):
            if getattr(self, name) is not None and getattr(self, name) > 1.0:
                raise FieldError(f"disturbance.{name}", f"must be ≤ 1 s, got {getattr(self, name):g}")
        if self.position_rate_hz is not None:
            object.__setattr__(self, "position_rate_hz", v.positive("disturbance.position_rate_hz",
                                                                    self.position_rate_hz))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer) or not 0 <= self.seed < 2**63:
            raise FieldError("disturbance.seed", f"expected an integer ≥ 0, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def calm(self) -> bool:
        """True when nothing disturbs the flight (the run is the perfect-world run)."""
        return (not any(self.wind_mps) and self.gust is None and self.turbulence is None
                and not (self.noise_pos_m or self.noise_vel_mps or self.noise_att_rad or self.noise_rate_rps)
                and self.latency_s == 0.0 and self.position_delay_s == 0.0 and self.position_rate_hz is None)

    @property
    def position_delay_s(self) -> float:
        """The position source's latency [s]: position_latency_s, or latency_s when unset."""
        return self.latency_s if self.position_latency_s is None else self.position_latency_s

    @property
    def random(self) -> bool:
        """True when runs with different run indices differ (turbulence or noise)."""
        return self.turbulence is not None or bool(self.noise_pos_m or self.noise_vel_mps or self.noise_att_rad
                                                   or self.noise_rate_rps)

    def with_(self, **changes) -> Disturbance:
        """A copy with fields replaced (each checked again).

        Parameters
        ----------
        **changes
            Fields of `Disturbance` and their new values.

        Returns
        -------
        Disturbance
            The new record.

        Raises
        ------
        ValueError
            A `FieldError` naming a refused field.

        Examples
        --------
        >>> from quadsim.model.disturbance import Disturbance
        >>> Disturbance.preset("indoor").with_(latency_s=0.0).latency_s
        0.0
        """
        return replace(self, **changes)

    @staticmethod
    def preset(name: str) -> Disturbance:
        """A named world (PRESETS; each value's source is in the README).

        Parameters
        ----------
        name : {'calm', 'indoor', 'outdoor-light', 'outdoor-moderate'}
            The preset's name.

        Returns
        -------
        Disturbance
            The preset's record.

        Raises
        ------
        ValueError
            For a name that is not a world of the catalogue (calm, indoor, outdoor-light, outdoor-moderate).

        Examples
        --------
        >>> from quadsim.model.disturbance import Disturbance
        >>> d = Disturbance.preset("outdoor-light")
        >>> d.turbulence.severity, d.latency_s, d.position_latency_s, d.position_rate_hz
        ('light', 0.001, 0.02, 100.0)
        >>> Disturbance.preset("storm")
        Traceback (most recent call last):
        ...
        quadsim.model._validate.FieldError: disturbance: unknown 'storm' for the presets; choose from calm, ...
        """
        return PRESETS.entry(name)


# Sensor figures (README "Disturbance presets" gives the sources). Two sources in each world:
#   the IMU (attitude, body rates), every world: the Crazyflie's BMI088 gyro, read at 1 kHz
#   (crazyflie-firmware sensors_bmi088_bmp3xx.c: SENSORS_READ_RATE_HZ 1000, gyro ODR 1000 Hz), the
#   stabilizer loop waiting on each sample (stabilizer.c: sensorsWaitDataReady, RATE_MAIN_LOOP 1000
#   Hz; the attitude loop at ATTITUDE_RATE 500 Hz): latency 1 ms (one sample; the firmware's 80 Hz
#   gyro low-pass adds a group delay of ~3 ms at low frequencies that is not modelled); noise
#   density 0.014 °/s/√Hz: ~0.3 °/s over 500 Hz; attitude σ as before.
#   indoor: motion capture for position and velocity (sub-millimetre markers): 100 Hz (Qualisys's
#   Crazyflie setup: capture rate 100 Hz), 11 ms latency (Crazyswarm, Preiss et al., ICRA 2017,
#   Vicon Vantage: estimated latency from 8 ms for the smallest swarm, measured 3 ms more).
#   outdoor: an RTK-GNSS position and velocity (2 cm, 5 cm/s) at 10 Hz (u-blox ZED-F9P: up to 20 Hz
#   with RTK; SparkFun RTK firmware docs). The raw fix arrives 120 ms late (ArduPilot AP_GPS_UBLOX
#   get_lag: 0.12 s for the u-blox 7/M8, from flight logs), but a controller reads the estimator's
#   output, which fuses the late fix and predicts it forward with the IMU (PX4 EKF2's output
#   predictor, ArduPilot EKF3; the Crazyflie's Kalman filter predicts at 100 Hz, estimator_kalman.c
#   PREDICT_RATE): that estimate at 100 Hz, with 20 ms of residual lag (our choice). The raw fix,
#   held at its 10 Hz: --position-rate 10 --position-latency-ms 120.
#   Attitude σ 0.6°.
_GYRO_RPS = math.radians(0.014 * math.sqrt(500.0))
_IMU_LATENCY_S = 0.001
_MOCAP: dict[str, Any] = dict(position_rate_hz=100.0, position_latency_s=0.011)
_GNSS: dict[str, Any] = dict(position_rate_hz=100.0, position_latency_s=0.02)
PRESETS: Registry[Disturbance] = Registry("disturbance", scope="the presets")
PRESETS.register("calm", Disturbance())
PRESETS.register("indoor", Disturbance(noise_pos_m=0.0005, noise_vel_mps=0.005, noise_att_rad=math.radians(0.2),
                                       noise_rate_rps=_GYRO_RPS, latency_s=_IMU_LATENCY_S, **_MOCAP))
PRESETS.register("outdoor-light", Disturbance(turbulence=Turbulence("light"), noise_pos_m=0.02, noise_vel_mps=0.05,
                                              noise_att_rad=math.radians(0.6), noise_rate_rps=_GYRO_RPS,
                                              latency_s=_IMU_LATENCY_S, **_GNSS))
PRESETS.register("outdoor-moderate", Disturbance(turbulence=Turbulence("moderate"), noise_pos_m=0.02,
                                                 noise_vel_mps=0.05, noise_att_rad=math.radians(0.6),
                                                 noise_rate_rps=_GYRO_RPS, latency_s=_IMU_LATENCY_S, **_GNSS))


def rng_stream(seed: int, run_index: int) -> tuple[int, int]:
    """(state, increment) of run `run_index`'s PCG32 stream under `seed`: a SHA-256 of both, so
    streams of different runs or seeds are unrelated; the increment (odd) selects the stream."""
    h = hashlib.sha256(f"quadsim/{int(seed)}/{int(run_index)}".encode()).digest()
    state = int.from_bytes(h[0:4], "little")
    inc = int.from_bytes(h[4:8], "little") | 1
    return state, inc


def _discretise(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Qd) of dx = A x dt + B dW over a step h (Van Loan): x_{k+1} = Ad x_k + N(0, Qd)."""
    from scipy.linalg import expm

    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = B @ B.T
    M[n:, n:] = A.T
    E = expm(M * h)
    Ad = E[n:, n:].T
    Qd = Ad @ E[:n, n:]
    return Ad, 0.5 * (Qd + Qd.T)


def psd_cholesky(m: np.ndarray) -> np.ndarray:
    """L with L·Lᵀ = m for a positive semi-definite m (zero where m is zero: an axis with σ = 0)."""
    if not np.any(m):
        return np.zeros_like(m)
    return np.linalg.cholesky(m + 1e-300 * np.eye(m.shape[0]))  # the nudge only lifts exact-zero blocks


def dryden_filters(sigma: np.ndarray, length: np.ndarray, airspeed: float, step_s: float):
    """(Ad (5, 5), Ld (5, 5), C (3, 5), P (5, 5)) of the three Dryden filters, block-diagonal:
    z ← Ad·z + Ld·n (n ~ N(0, I₅)) every step_s, wind (u, v, w) = C·z, stationary covariance P (the
    output variances are σ² exactly)."""
    from scipy.linalg import solve_continuous_lyapunov

    Ad = np.zeros((N_TURB, N_TURB))
    Qd = np.zeros((N_TURB, N_TURB))
    C = np.zeros((3, N_TURB))
    P = np.zeros((N_TURB, N_TURB))
    blocks = ((0, 1), (1, 2), (3, 2))  # (first state, order) of u, v, w
    for axis, (i0, order) in enumerate(blocks):
        tau = length[axis] / airspeed
        if order == 1:  # 1/(1 + τs): ẋ = -x/τ + w/τ, y = x
            A = np.array([[-1.0 / tau]])
            B = np.array([[1.0 / tau]])
            c = np.array([1.0])
        else:  # (1 + √3τs)/(1 + τs)² in controllable form
            A = np.array([[0.0, 1.0], [-1.0 / tau**2, -2.0 / tau]])
            B = np.array([[0.0], [1.0 / tau**2]])
            c = np.array([1.0, math.sqrt(3.0) * tau])
        Pc = solve_continuous_lyapunov(A, -B @ B.T)
        gain = sigma[axis] / math.sqrt(float(c @ Pc @ c)) if sigma[axis] > 0.0 else 0.0
        a, q = _discretise(A, B * gain, step_s)
        sl = slice(i0, i0 + order)
        Ad[sl, sl], Qd[sl, sl], P[sl, sl] = a, q, Pc * gain * gain
        C[axis, sl] = c
    try:
        Ld = psd_cholesky(Qd)
    except np.linalg.LinAlgError:  # the discretisation broke down: an update far slower than the filters
        tau = float(np.min(np.asarray(length, dtype=float))) / airspeed
        raise FieldError("disturbance.turbulence.update_s", f"{step_s:g} s is too long to discretise the Dryden "
                         f"filters, whose shortest time constant L/V is {tau:.3g} s; use a shorter update") from None
    return Ad, Ld, C, P


def analytic_autocorrelation(sigma: np.ndarray, length: np.ndarray, airspeed: float, lag_s) -> np.ndarray:
    """(len(lag_s), 3) Dryden autocorrelations of u, v, w at time lags lag_s [s] (module docstring)."""
    x = np.abs(np.asarray(lag_s, dtype=float))[:, None] * airspeed / np.asarray(length)[None, :]
    r = np.exp(-x)
    r[:, 1:] *= 1.0 - 0.5 * x[:, 1:]
    return r * np.asarray(sigma)[None, :] ** 2


def frozen_airspeed(dist: Disturbance, trajectory) -> float:
    """V of the Dryden filters (module docstring); dist has turbulence."""
    t = dist.turbulence
    if t is None:
        raise ValueError("frozen_airspeed: the disturbance has no turbulence")
    if t.airspeed_mps is not None:
        return max(t.airspeed_mps, t.airspeed_floor_mps)
    ts = np.linspace(0.0, trajectory.duration_s, 400)
    ground = float(np.mean(np.linalg.norm(trajectory.evaluate(ts).vel_mps, axis=1)))
    return max(float(np.linalg.norm(dist.wind_mps)) + ground, t.airspeed_floor_mps)
