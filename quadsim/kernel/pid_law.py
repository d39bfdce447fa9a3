"""The Crazyflie firmware's default controller, the PID cascade (`stabilizer.controller` 1), compiled:
written from bitcraze/crazyflie-firmware at commit 2a18fc29 (Dec 2026), whose files it follows:
`controller_pid.c` (the cascade and its rate gating), `position_controller_pid.c` (position and
velocity loops), `attitude_pid_controller.c` (attitude and rate loops), `pid.c` (one PID),
`filter.c` (`lpf2p`, the second-order Butterworth low-pass), `power_distribution_quadrotor.c` (the
legacy mixer and `powerDistributionCap`). Frames as the rest of the kernel (W z-up, q_wb = (w, x, y,
z), ω_b in rad/s); the firmware's own units inside: angles in degrees with the legacy pitch sign
(state_t's pitch is minus the Euler pitch), rates in deg/s, thrust and motor commands in PWM units
(0..65535).

    pid_outer (POSITION_RATE, 100 Hz: positionController + velocityController)
        the state's yaw ψ (its Euler angles as kalman_core.c externalises them) turns position and
        velocity into the body-yaw frame;
        v_sp = PID_pos(p_sp, p)  (x, y limited to ±1.1·vel_max, z to ±1.1·max(vel_max_z, 0.5))
        pitch_sp = −PID_vx(v_sp.x, v.x), roll_sp = −PID_vy(v_sp.y, v.y)   [deg], limited to
            ±1.1·limit by the PID, then to ±limit
        thrust = max(PID_vz(v_sp.z, v.z)·1000 + thrust_base, thrust_min), in [0, 65535]  [PWM]
        cmd = (thrust, roll_sp, pitch_sp, 0, 0)
    pid_inner (ATTITUDE_RATE, 500 Hz: attitudeControllerCorrectAttitudePID + ...RatePID, the mixer)
        ψ_sp = the reference yaw in degrees, wrapped to ±180 (setpoint mode yaw: absolute);
        rate_sp = PID_att(att_sp, att)  (yaw: its error and its change wrapped to ±180)
        (roll, pitch, yaw) = int16-saturated PID_rate(rate_sp, (ω_x, −ω_y, ω_z) in deg/s); yaw negated
        m_i = thrust + (−r, −r, +r, +r)_i + (p, −p, −p, p)_i + (y, −y, y, −y)_i with r = roll/2,
            p = pitch/2 truncated to integers, m_i truncated, then powerDistributionCap (every motor
            lowered by the excess of the highest over 65535; below 0: 0, the idle thrust)
        f_i = m_i/65535·f_max [N] (the battery-compensated command of cf2_defconfig: the mixer's
            value means thrust), or, as an option, an uncompensated build on a supply of V volts:
            f_i = cubic(V·m_i/65535), the platform's motor voltage-to-thrust fit (`motor_thrust`);
            wrench = (Σf, L·S₀·f, L·S₁·f, κ·S₂·f), S the vehicle's sign matrix

PID (pid.c's pidUpdate, in the order it sums): e = sp − y (wrapped for yaw), out = kp·e;
d = −(y − y_prev)/dt (wrapped for yaw), through lpf2p where the loop filters (position and velocity
loops at 20 Hz; attitude and rate loops unfiltered by default), 0 if NaN, out += kd·d; i ← i + e·dt
clamped to ±i_limit (0: no limit), out += ki·i; out += kff·sp; clamped to ±output limit (0: none).

The cascade starts as `controllerPidReinitialize` leaves it on the first tick (the setpoint's mode
changes from the zero-initialised one): the position and attitude PIDs' last measurement the
current state's, every other memory zero. The filters' coefficients are computed on that first call
from their cutoff and the stage's period (the firmware's lpf2pSetCutoffFreq, at 1/dt, which is
POSITION_RATE and ATTITUDE_RATE at the firmware's rates). A thrust of exactly 0 (possible only with
thrust_min 0) sets every motor to 0 and reinitialises the cascade, as the firmware does.

Unlike the firmware: float64 throughout (the firmware computes in float32: the golden vectors'
tolerances, tests/test_firmware_vectors.py, say what that costs); the yaw setpoint is always absolute
and the position setpoint always absolute (the high-level commander's mode: the position PID's output
replaces the setpoint's velocity, so a trajectory's velocity is not fed forward); the reinitialisation
on zero thrust happens at the attitude loop's ticks (the firmware: at every 1 kHz tick); the supply
voltage of an uncompensated build is a constant (no battery discharge or sag), and a command
below the motor's THRUST_MIN flies the identified rotors' least thrust where motors.c's compensation
stops the motor (the loop's mixer, `dynamics.mix_identified`, clips each thrust to [f_min, f_max]).

Gains (layout.G_PID_*): per PID j (PID_RATE_ROLL .. PID_POS_Z) six slots kp, ki, kd, kff, i_limit,
the D filter's cutoff [Hz] (0: none); thrust base and minimum [PWM], the roll and pitch limits [deg],
the velocity limits x, y, z [m/s]; the supply voltage [V] (0: compensated) and the motor cubic's
four coefficients. Memory (layout.M_PID_*): per PID nine slots: its integral, last
measurement, the filter's two delay elements and its five coefficients; two flags, set by each
stage's first call (which sets its filters' coefficients for its period).
"""

from __future__ import annotations

import math

from quadsim.kernel.jit import jit
from quadsim.kernel.layout import (
    G_PID,
    G_PID_BATTERY_V,
    G_PID_RP_LIMIT,
    G_PID_THRUST_BASE,
    G_PID_THRUST_MIN,
    G_PID_VEL_MAX,
    G_PID_VMOTOR,
    M_PID,
    M_PID_READY,
    N_PID_GAINS,
    N_PID_MEM,
    P_FMAX,
    PID_ATT_PITCH,
    PID_ATT_ROLL,
    PID_ATT_YAW,
    PID_POS_X,
    PID_POS_Y,
    PID_POS_Z,
    PID_RATE_PITCH,
    PID_RATE_ROLL,
    PID_RATE_YAW,
    PID_VEL_X,
    PID_VEL_Y,
    PID_VEL_Z,
    REF_POS,
    REF_YAW,
)
from quadsim.kernel.mellinger_law import motor_wrench

DEG = 180.0 / math.pi  # rad -> deg (the firmware's degrees(), RAD_TO_DEG)
UINT16_MAX = 65535.0
THRUST_SCALE = 1000.0  # position_controller_pid.c's thrustScale
LIMIT_OVERHEAD = 1.10  # rpLimitOverhead and velMaxOverhead
VZ_OUTPUT_LIMIT = 32767.0 / THRUST_SCALE  # UINT16_MAX / 2 (integer division) / thrustScale


@jit(inline=True)
def euler_legacy_deg(q0, q1, q2, q3):
    """(roll, pitch, yaw) [deg] of q_wb = (w, x, y, z) as kalman_core.c's externalised state_t holds
    them: Z-Y-X Euler angles, the pitch negated (the legacy CF2 body frame)."""
    yaw = math.atan2(2.0 * (q1 * q2 + q0 * q3), q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3)
    sp = -2.0 * (q1 * q3 - q0 * q2)
    pitch = math.asin(min(max(sp, -1.0), 1.0))
    roll = math.atan2(2.0 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3)
    return roll * DEG, -pitch * DEG, yaw * DEG


@jit(inline=True)
def cap_angle(a):
    """The angle a [deg] brought into [−180, 180] (controller_pid.c's capAngle)."""
    while a > 180.0:
        a -= 360.0
    while a < -180.0:
        a += 360.0
    return a


@jit(inline=True)
def lpf2p_coefficients(cutoff_hz, dt):
    """filter.c's lpf2pSetCutoffFreq: (b0, b1, b2, a1, a2) of the second-order Butterworth low-pass
    at cutoff_hz [Hz] sampled every dt [s]; all 0 for no filter (cutoff_hz ≤ 0)."""
    if cutoff_hz <= 0.0:
        return (0.0, 0.0, 0.0, 0.0, 0.0)
    ohm = math.tan(math.pi / ((1.0 / dt) / cutoff_hz))
    c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
    b0 = ohm * ohm / c
    return (b0, 2.0 * b0, b0, 2.0 * (ohm * ohm - 1.0) / c, (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c)


@jit(inline=True)
def _set_filters(mem, gains, lo, hi, dt):
    """lpf2pInit of the D filters of PIDs lo..hi−1 at the sample rate 1/dt (no filter: b0 = 0)."""
    for j in range(lo, hi):
        m = M_PID + N_PID_MEM * j
        mem[m + 2], mem[m + 3] = 0.0, 0.0
        mem[m + 4], mem[m + 5], mem[m + 6], mem[m + 7], mem[m + 8] = lpf2p_coefficients(
            gains[G_PID + N_PID_GAINS * j + 5], dt)


@jit(inline=True)
def pid_update(gains, mem, j, desired, measured, dt, is_yaw, output_limit):
    """pid.c's pidUpdate of PID j (gains G_PID + N_PID_GAINS·j, memory M_PID + N_PID_MEM·j): the
    output for the setpoint `desired` and the measurement `measured`; updates its memory."""
    g = G_PID + N_PID_GAINS * j
    m = M_PID + N_PID_MEM * j
    error = desired - measured
    if is_yaw:
        if error > 180.0:
            error -= 360.0
        elif error < -180.0:
            error += 360.0
    output = gains[g] * error
    delta = -(measured - mem[m + 1])
    if is_yaw:
        if delta > 180.0:
            delta -= 360.0
        elif delta < -180.0:
            delta += 360.0
    deriv = delta / dt
    b0 = mem[m + 4]
    if b0 != 0.0:  # lpf2pApply
        d0 = deriv - mem[m + 2] * mem[m + 7] - mem[m + 3] * mem[m + 8]
        if not math.isfinite(d0):
            d0 = deriv
        deriv = d0 * b0 + mem[m + 2] * mem[m + 5] + mem[m + 3] * mem[m + 6]
        mem[m + 3] = mem[m + 2]
        mem[m + 2] = d0
    if math.isnan(deriv):
        deriv = 0.0
    output += gains[g + 2] * deriv
    integ = mem[m] + error * dt
    i_limit = gains[g + 4]
    if i_limit != 0.0:
        integ = min(max(integ, -i_limit), i_limit)
    mem[m] = integ
    output += gains[g + 1] * integ
    output += gains[g + 3] * desired
    if output_limit != 0.0:
        output = min(max(output, -output_limit), output_limit)
    mem[m + 1] = measured
    return output


@jit(inline=True)
def _reinitialize(mem, s):
    """controllerPidReinitialize for the measurement s: the position PIDs' last measurement the
    position, the attitude PIDs' the attitude [deg], every integral, other last measurement and
    filter delay 0 (the filters' coefficients stay: lpf2pInit computes the same ones again)."""
    roll, pitch, yaw = euler_legacy_deg(s[6], s[7], s[8], s[9])
    for j in range(12):
        m = M_PID + N_PID_MEM * j
        mem[m], mem[m + 1], mem[m + 2], mem[m + 3] = 0.0, 0.0, 0.0, 0.0
    mem[M_PID + N_PID_MEM * PID_POS_X + 1] = s[0]
    mem[M_PID + N_PID_MEM * PID_POS_Y + 1] = s[1]
    mem[M_PID + N_PID_MEM * PID_POS_Z + 1] = s[2]
    mem[M_PID + N_PID_MEM * PID_ATT_ROLL + 1] = roll
    mem[M_PID + N_PID_MEM * PID_ATT_PITCH + 1] = pitch
    mem[M_PID + N_PID_MEM * PID_ATT_YAW + 1] = yaw


@jit(inline=True)
def pid_outer(ref, k, s, gains, veh, cmd, mem, dt):
    """The position and velocity loops (position_controller_pid.c's positionController and
    velocityController) at reference row k for the measurement s (13-tuple), period dt [s]. On the
    run's first call it reinitialises the cascade. Returns
    cmd = (thrust [PWM], roll_sp, pitch_sp [deg, legacy pitch], 0, 0)."""
    if mem[M_PID_READY] == 0.0:  # the run's first tick: the outer stage runs first
        _reinitialize(mem, s)
        _set_filters(mem, gains, PID_VEL_X, 12, dt)
        mem[M_PID_READY] = 1.0
    _, _, yaw = euler_legacy_deg(s[6], s[7], s[8], s[9])
    cy = math.cos(yaw * math.pi / 180.0)
    sy = math.sin(yaw * math.pi / 180.0)
    px, py, pz = ref[k, REF_POS], ref[k, REF_POS + 1], ref[k, REF_POS + 2]
    setp_bx = px * cy + py * sy
    setp_by = -px * sy + py * cy
    state_bx = s[0] * cy + s[1] * sy
    state_by = -s[0] * sy + s[1] * cy
    vmx, vmy, vmz = gains[G_PID_VEL_MAX], gains[G_PID_VEL_MAX + 1], gains[G_PID_VEL_MAX + 2]
    vsx = pid_update(gains, mem, PID_POS_X, setp_bx, state_bx, dt, False, vmx * LIMIT_OVERHEAD)
    vsy = pid_update(gains, mem, PID_POS_Y, setp_by, state_by, dt, False, vmy * LIMIT_OVERHEAD)
    vsz = pid_update(gains, mem, PID_POS_Z, pz, s[2], dt, False, max(vmz, 0.5) * LIMIT_OVERHEAD)
    r_lim, p_lim = gains[G_PID_RP_LIMIT], gains[G_PID_RP_LIMIT + 1]
    state_bvx = s[3] * cy + s[4] * sy
    state_bvy = -s[3] * sy + s[4] * cy
    pitch = -pid_update(gains, mem, PID_VEL_X, vsx, state_bvx, dt, False, p_lim * LIMIT_OVERHEAD)
    roll = -pid_update(gains, mem, PID_VEL_Y, vsy, state_bvy, dt, False, r_lim * LIMIT_OVERHEAD)
    roll = min(max(roll, -r_lim), r_lim)
    pitch = min(max(pitch, -p_lim), p_lim)
    raw = pid_update(gains, mem, PID_VEL_Z, vsz, s[5], dt, False, VZ_OUTPUT_LIMIT)
    thrust = raw * THRUST_SCALE + gains[G_PID_THRUST_BASE]
    if thrust < gains[G_PID_THRUST_MIN]:
        thrust = gains[G_PID_THRUST_MIN]
    thrust = min(max(thrust, 0.0), UINT16_MAX)
    return (thrust, roll, pitch, 0.0, 0.0)


@jit(inline=True)
def _int16(x):
    """attitude_pid_controller.c's saturateSignedInt16: ±32767, else truncated toward zero."""
    if x > 32767.0:
        return 32767.0
    if x < -32767.0:
        return -32767.0
    return float(int(x))


@jit(inline=True)
def legacy_motors(thrust, roll, pitch, yaw):
    """powerDistributionLegacy then powerDistributionCap for the control (thrust [PWM], roll, pitch,
    yaw: the int16 commands, yaw as control_t holds it, negated): the four motor commands [PWM]."""
    r = float(int(roll / 2.0))
    p = float(int(pitch / 2.0))
    m1 = float(int(thrust - r + p + yaw))
    m2 = float(int(thrust - r - p - yaw))
    m3 = float(int(thrust + r - p + yaw))
    m4 = float(int(thrust + r + p - yaw))
    high = max(max(m1, m2), max(max(m3, m4), 0.0))
    red = high - UINT16_MAX if high > UINT16_MAX else 0.0
    return (max(m1 - red, 0.0), max(m2 - red, 0.0), max(m3 - red, 0.0), max(m4 - red, 0.0))


@jit(inline=True)
def pid_control(ref, k, cmd, s, gains, mem, dt):
    """The attitude and rate loops (attitude_pid_controller.c, as controllerPid calls them) for the
    command cmd of pid_outer and the measurement s (13-tuple), period dt [s]: control_t's (thrust
    [PWM], roll, pitch, yaw) (the int16 commands; yaw negated, as controllerPid leaves it)."""
    if mem[M_PID_READY + 1] == 0.0:  # the inner stage's first call: its filters for its period
        _set_filters(mem, gains, 0, PID_VEL_X, dt)
        mem[M_PID_READY + 1] = 1.0
    thrust = cmd[0]
    roll, pitch, yaw = euler_legacy_deg(s[6], s[7], s[8], s[9])
    yaw_sp = cap_angle(ref[k, REF_YAW] * DEG)
    rr = pid_update(gains, mem, PID_ATT_ROLL, cmd[1], roll, dt, False, 0.0)
    pr = pid_update(gains, mem, PID_ATT_PITCH, cmd[2], pitch, dt, False, 0.0)
    yr = pid_update(gains, mem, PID_ATT_YAW, yaw_sp, yaw, dt, True, 0.0)
    c_roll = _int16(pid_update(gains, mem, PID_RATE_ROLL, rr, s[10] * DEG, dt, False, 0.0))
    c_pitch = _int16(pid_update(gains, mem, PID_RATE_PITCH, pr, -s[11] * DEG, dt, False, 0.0))
    c_yaw = -_int16(pid_update(gains, mem, PID_RATE_YAW, yr, s[12] * DEG, dt, False, 0.0))
    if thrust == 0.0:  # controllerPid: zero thrust zeroes the commands and reinitialises the cascade
        _reinitialize(mem, s)
        return (0.0, 0.0, 0.0, 0.0)
    return (thrust, c_roll, c_pitch, c_yaw)


@jit(inline=True)
def pid_inner(ref, k, cmd, s, gains, veh, mem, dt):
    """pid_control and the legacy power distribution: the wrench of the motor forces (F [N], τx, τy,
    τz [N·m]) for the command cmd of pid_outer and the measurement s (13-tuple), period dt [s]."""
    c = pid_control(ref, k, cmd, s, gains, mem, dt)
    m = legacy_motors(c[0], c[1], c[2], c[3])
    battery = gains[G_PID_BATTERY_V]
    if battery > 0.0:  # uncompensated: the motor sees battery·m/65535 volts
        return motor_wrench(motor_thrust(m[0], battery, gains), motor_thrust(m[1], battery, gains),
                            motor_thrust(m[2], battery, gains), motor_thrust(m[3], battery, gains), veh)
    scale = veh[P_FMAX] / UINT16_MAX
    return motor_wrench(m[0] * scale, m[1] * scale, m[2] * scale, m[3] * scale, veh)


@jit(inline=True)
def motor_thrust(command, battery_v, gains):
    """The thrust [N] of a motor whose PWM command is not battery-compensated: the motor voltage
    v = battery·command/65535 through the firmware's voltage-to-thrust cubic (platform_defaults_*.h's
    VMOTOR2THRUST0..3: thrust = c0 + c1·v + c2·v² + c3·v³), at least 0."""
    v = battery_v * command / UINT16_MAX
    c = G_PID_VMOTOR
    f = gains[c] + v * (gains[c + 1] + v * (gains[c + 2] + v * gains[c + 3]))
    return max(f, 0.0)
