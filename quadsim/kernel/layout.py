"""The kernel's data layout, in one place: the slots of every array the compiled loop reads and
writes, and the records (named tuples) it takes. Plain Python: importing it loads no numba, so the
model's records (vehicle, gains, trajectories) pack themselves with these constants without
loading the compiler.

Arrays:
    vehicle  (N_VEHICLE,)              `Vehicle.packed()`: P_* slots
    gains    (N_GAINS,)                a gains record's `packed()`: G_* slots of its controller
    ref      (n_steps + 1, REF_COLS)   the reference at every physics step: REF_* columns
    state    (N_STATE,)                p_w, v_w, q_wb (w, x, y, z), ω_b, rotor speeds [rpm]
    acc      (N_ACC,)                  a run's accumulators: A_* slots
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# ---- vehicle (Vehicle.packed) ----------------------------------------------------------------
P_MASS, P_G, P_IXX, P_IYY, P_IZZ, P_L, P_KF, P_KM = range(8)
P_FMIN, P_FMAX, P_DX, P_DY, P_DZ, P_MOTOR_K, P_YAW_ROTORS = range(8, 15)
P_INV_MASS, P_INV_IXX, P_INV_IYY, P_INV_IZZ = range(15, 19)  # reciprocals: multiplies in the hot loop
P_GAMMA, P_INV_2L, P_INV_4GAMMA, P_INV_G = range(19, 23)  # γ = kM/kF [m], 1/(2L), 1/(4γ), 1/g
# The identified rotor model (Vehicle.rotor_model == "identified"; read only by the kernel's identified-rotor
# paths): the sign matrix S (3×4, row-major: roll, pitch, yaw rows) with M1 = L·S₀·f, M2 = L·S₁·f,
# M3 = S₂·τ (τ_i the rotor drag torques); thrust f_i = a0 + a1·ω_i + a2·ω_i² [N, ω in rpm]; drag torque
# τ_i = b0 + b1·ω_i + b2·ω_i² [N·m]; rotor dynamics ω̇ = k_up1·(u − ω) + k_up2·(u² − ω²) when the command
# u > ω, else k_dn1·(u − ω) + k_dn2·(u² − ω²) [rpm/s]; the propeller's inertia about its axis [kg·m²];
# κ, the mixer's thrust-to-torque ratio [m]; the firmware's PWM range; the rotor-model flag (0 the
# report's kF·ω² rotors, 1 identified).
P_MIX = 23  # 12 slots: S[r, i] at P_MIX + 4·r + i
P_A0, P_A1, P_A2, P_B0, P_B1, P_B2 = range(35, 41)
P_KUP1, P_KUP2, P_KDN1, P_KDN2, P_JPROP, P_KAPPA, P_PWM_MIN, P_PWM_MAX, P_IDENTIFIED = range(41, 50)
N_VEHICLE = 50

# ---- state --------------------------------------------------------------------------------------
N_STATE = 17

# ---- reference table: sin and cos of the yaw precomputed (no trigonometry in the hot loop) -------
REF_POS, REF_VEL, REF_ACC, REF_JERK, REF_SNAP = 0, 3, 6, 9, 12
REF_YAW, REF_YAW_RATE, REF_YAW_ACC, REF_SIN_YAW, REF_COS_YAW, REF_COLS = 15, 16, 17, 18, 19, 20

# ---- controllers: ids, the packed gain vector, the outer loop's command --------------------------
CTRL_PD = 0
"""The kernel's id of the PD cascade (a gains record's `ctrl_id`)."""
CTRL_LQR = 1
"""The kernel's id of the LQR."""
CTRL_SE3 = 2
"""The kernel's id of the SE(3) controller."""
CTRL_MEL = 3
"""The kernel's id of the firmware Mellinger."""
CTRL_PID = 4
"""The kernel's id of the firmware PID cascade."""
N_GAINS = 96
"""The length of every packed gain vector."""
N_CMD = 5  # outer-loop command: (F [N], φ_des, θ_des, ψ_des [rad], r_des [rad/s])
# PD
G_KP_POS, G_KD_POS, G_KP_ATT, G_KD_ATT = 0, 3, 6, 9
# LQR: K (4, 12) row-major, the feedforward flag, sin and cos of the design yaw ψ0
G_K, G_FEEDFORWARD, G_SIN_YAW0, G_COS_YAW0 = 0, 48, 49, 50
# SE(3): gains, then the feed-forward and drag flags
G_KX, G_KV, G_KR, G_KW, G_FF, G_DRAG = 0, 3, 6, 9, 12, 13
# Mellinger (the Crazyflie firmware's controller_mellinger): position gains kp, kd, ki and the
# integral's range (x, y, z each), attitude gains kR, kw, ki_m, kd_omega and the attitude
# integral's range (roll, pitch, yaw each), the controller's mass [kg], massThrust [PWM/N], the
# torque limit in PWM (3)
G_MEL_KP, G_MEL_KD, G_MEL_KI, G_MEL_I_RANGE = 0, 3, 6, 9
G_MEL_KR, G_MEL_KW, G_MEL_KI_M, G_MEL_KD_OMEGA, G_MEL_I_RANGE_M = 12, 15, 18, 21, 24
G_MEL_MASS, G_MEL_MASS_THRUST, G_MEL_TORQUE_PWM_MAX = 27, 28, 29
# The Mellinger controller's memory (slots of the N_MEM scratch, zero at a run's start): the position
# integral [m·s] (3), the attitude integral [s] (3), the last body rate ω_b [rad/s] (3)
M_MEL_POS_I, M_MEL_ATT_I, M_MEL_PREV_OMEGA = 0, 3, 6
# The firmware PID cascade (controller_pid.c; quadsim.kernel.pid_law): its twelve PIDs, in this order,
# N_PID_GAINS slots each from G_PID (kp, ki, kd, kff, i_limit, the D filter's cutoff [Hz], 0: none), then
# the thrust base and minimum [PWM], the roll and pitch limits [deg], the velocity limits x, y, z [m/s],
# the supply voltage of an uncompensated build [V] (0: the battery-compensated thrust) and the motors'
# voltage-to-thrust cubic's four coefficients (thrust [N] per motor of the motor voltage [V])
PID_RATE_ROLL, PID_RATE_PITCH, PID_RATE_YAW, PID_ATT_ROLL, PID_ATT_PITCH, PID_ATT_YAW = range(6)
PID_VEL_X, PID_VEL_Y, PID_VEL_Z, PID_POS_X, PID_POS_Y, PID_POS_Z = range(6, 12)
G_PID, N_PID_GAINS = 0, 6
G_PID_THRUST_BASE, G_PID_THRUST_MIN, G_PID_RP_LIMIT, G_PID_VEL_MAX = 72, 73, 74, 76
G_PID_BATTERY_V, G_PID_VMOTOR = 79, 80
# Its memory: N_PID_MEM slots per PID from M_PID (integral, last measurement, the D filter's two delay
# elements and five coefficients b0, b1, b2, a1, a2), then two flags (each stage's first call done)
M_PID, N_PID_MEM, M_PID_READY = 0, 9, 108
# A controller's memory between updates (integrators, the last rates): the loop's scratch array
N_MEM = 112

# ---- turbulence filter ----------------------------------------------------------------------------
N_TURB = 5  # filter states: u (1), v (2), w (2)

# ---- a run's outcome --------------------------------------------------------------------------------
RUNNING, REACHED_GOAL, TIMEOUT, DIVERGED_NONFINITE, DIVERGED_ERROR = 0, 1, 2, 3, 4
STATUS_NAMES = {REACHED_GOAL: "reached_goal", TIMEOUT: "timeout",
                DIVERGED_NONFINITE: "diverged", DIVERGED_ERROR: "diverged"}
A_SSE, A_MAX_ERR, A_N_SAT, A_EFFORT, A_FINAL_ERR, A_T_END, A_N_SAMPLES, A_ITER, A_STATUS = 0, 3, 4, 5, 6, 7, 8, 9, 10
N_ACC = 11


# ---- the records the loop takes ------------------------------------------------------------------

class Loop(NamedTuple):
    """A run's timing and termination settings (`simulate.loop_of` builds it from SimConfig and the
    trajectory): physics steps per 0.01 s sample, samples per 0.05 s iteration, physics steps per
    outer (position) and inner (attitude) controller update, the iteration limit, the first
    iteration after which the goal test runs, the physics step dt [s], the goal tolerances
    [m, m/s] and the divergence bound [m]."""

    steps_per_sample: int
    samples_per_iter: int
    steps_per_outer: int
    steps_per_inner: int
    max_iter: int
    goal_from_iter: int
    dt: float
    pos_tol: float
    vel_tol: float
    diverge_m: float


class Recorder(NamedTuple):
    """Where a run writes its samples (store=False: nowhere; the arrays are then 1-row dummies):
    x (N, N_STATE) state, s (N, 12) true controller view, wrench (N, 4) applied (F, M), thrust
    (N, 4) rotor thrusts [N], sat (N,) a rotor at a limit, wind (N, 3) the wind [m/s], meas (N, 12)
    what the controller last measured (noise and latency included)."""

    store: bool
    x: np.ndarray
    s: np.ndarray
    wrench: np.ndarray
    thrust: np.ndarray
    sat: np.ndarray
    wind: np.ndarray
    meas: np.ndarray


def no_recorder() -> Recorder:
    """A Recorder that stores nothing (metrics-only runs)."""
    d2 = np.zeros((1, 1))
    return Recorder(False, d2, d2, d2, d2, np.zeros(1, dtype=np.bool_), d2, d2)


class World(NamedTuple):
    """The disturbances as the kernel reads them (`quadsim.simulation.packing.world_of` builds it from a
    quadsim.Disturbance): wind (3,) constant [m/s]; gust (5,) amplitude x, y, z [m/s], start [s],
    length [s] (length 0: none); turbulence: on, physics steps per update, the exact discrete
    filter z ← ad·z + ld·n, wind = c·z (5 states) and p_chol, the Cholesky factor of its stationary
    covariance (the filter starts there); noise (4,) σ of position [m], velocity [m/s], attitude
    [rad], rates [rad/s]; latency_steps: the attitude and rates' (IMU) latency in physics steps;
    latency_pos_steps: the position and velocity's (the position source's); pos_every: inner-loop
    updates per update of the position source (1: every update), the measured position and velocity
    held in between."""

    wind: np.ndarray
    gust: np.ndarray
    turb_on: bool
    turb_every: int
    turb_ad: np.ndarray
    turb_ld: np.ndarray
    turb_c: np.ndarray
    turb_p_chol: np.ndarray
    noise: np.ndarray
    latency_steps: int
    latency_pos_steps: int = 0
    pos_every: int = 1


def calm_world() -> World:
    z5 = np.zeros((5, 5))
    return World(np.zeros(3), np.zeros(5), False, 1, z5, z5, np.zeros((3, 5)), z5, np.zeros(4), 0, 0, 1)
