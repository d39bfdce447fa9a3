"""Control-engineering views of a scenario (headless, pure): the loop transfer functions of the PD
cascade and of the LQR at hover, their stability margins, the closed-loop poles, and the margins
under random plant-parameter errors. Three modules by job:

    quadsim.analysis.linear     the linear closed loop at hover: plant, actuators, delays, loop gains,
                                the sampled closed loop
    quadsim.analysis.frequency  the margins of one loop gain: grid, crossovers, disk and MIMO disk margins
    quadsim.analysis.report     the analysis of a scenario: analyze, loop_margins, margins_under_errors
    quadsim.analysis.firmware_pid  the firmware PID cascade's twelve discrete loops at their own rates
                                (its model and checks: that module)
    quadsim.analysis.parts      which of those a scenario's controller gets (its `linearised` form)

and this package's face re-exports their public names.

    a = quadsim.analysis.analyze(scenario)
    a.loops["z"].pm_deg, a.bode("roll"), a.poles, a.format_table(), a.to_dict()
    quadsim.analysis.loop_margins(scenario)   # what a tuner reads of it: disk, delay, phase and gain
                                              # margins per loop and the sampled stability, faster

The rest of this docstring describes the continuous laws (PD, SE(3), LQR); the firmware PID's
loops are discrete (`quadsim.analysis.firmware_pid`), the Mellinger has no linear form here.

**Linear model.** The hover linearisation of `controllers.lqr.hover_linearization` (12 states
q = (r, ṙ, (φ, θ, ψ), (p, q, r)), inputs u = (F − m·g, M1, M2, M3)) of the *plant*
(`scenario.vehicle`), plus

- its linear drag −D·v/m (body axes, rotated by the yaw; `drag=False` drops it: the textbook and
  LQR-design model, whose closed forms the docstrings quote);
- the actuator chain from the commanded to the applied wrench: the mixer is the controller's model
  (`scenario.design_vehicle`), the plant's kF, arm and kM/kF make the wrench, so the gains are
  r = kF_plant/kF_model on F, r·L_plant/L_model on M1, M2, r·γ_plant/γ_model on M3 (γ = kM/kF; 1 with
  the course simulator's pass-through yaw, `yaw_through_rotors=False`);
- the motor lag 1/(τs + 1), τ = 1/`motor_lag_per_s` of the plant, on F, M1, M2 and on M3 when the
  yaw goes through the rotors (None: no lag). For identified rotors τ = 2/(λ_up + λ_down), the
  rotor dynamics linearised at hover (`quadsim.model.vehicles.rotor_rates_at_hover`: the mean of
  the spin-up and spin-down rates, as a small oscillation sees both), and the yaw moment per
  commanded yaw moment is the torque curve's slope per thrust slope at hover over the mixer's κ.
  The propellers' gyroscopic torque has no linear term at hover (Σ s_i·Ω_i = 0 there).

The controller's laws use the model's mass, inertia and g, so parameter errors scale the loop gains
by model/plant ratios (m_model/m_plant on z, I_model/I_plant on the attitude loops, g_plant/g_model
on x, y).

**Delays** (exact e^{−sτ} in every frequency response, never Padé). A loop updated every T holds its
output: the zero-order hold is modelled as its mean delay T/2 (its sinc magnitude, −0.14 dB at a
tenth of the sampling rate, is neglected). The kernel updates the outer and the inner loop at the
same instants (the outer rate divides the inner one), so each signal path is held once, at the rate
of the loop that samples it:

- attitude paths (the PD's φ, θ, ψ and rate feedback) and every LQR channel: T = 1/inner_rate_hz;
- position paths (the PD's r, ṙ feedback, through θ_des / φ_des, and its thrust u1, which the outer
  loop computes): T = 1/outer_rate_hz (equal to the inner delay at the default rates).

The measurement latencies are added: the IMU's (`latency_s`) to the attitude paths and every LQR
channel, the position source's (`position_latency_s`, default `latency_s`) plus half its period
(`position_rate_hz`: the source's hold) to the position paths. "no_delay" margins drop the holds
and the latencies (the motor lag stays).

**PD loops** (at hover, ψ = 0; with equal roll/pitch gains and equal x/y drag the numbers hold at
any yaw). Without errors, lag, drag or delay:

- "z": broken at the thrust input: L = (kd_z·s + kp_z)/s²;
- "roll", "pitch", "yaw": broken at the moment input, position loop open (φ_des, θ_des, ψ_T fixed):
  L = (kd·s + kp)/s² (the derivative acts on the measured rate; M = I·(kp·e − kd·ω));
- "x" (through pitch), "y" (through roll): broken at the position loop's output θ_des (φ_des), the
  attitude loop closed inside: L = (kd·s + kp)·T_att(s)/s², T_att = kp_att/(s² + kd_att·s + kp_att)
  (the derivative on the measurement only puts no zero in T_att).

**LQR loops** ("thrust", "M1", "M2", "M3"): loop at a time at the plant input, the other three
channels closed (with their delays and lags): L_i = G_ii − G_i,o·(I + G_o,o)⁻¹·G_o,i for
G(s) = K·(sI − A)⁻¹·B·E(s), E the channels' actuator gain, lag and delay; u = −K·q, so a stable
design has positive margins. The design is `LQRGains.design(model, ψ0)`, ψ0 the trajectory's
initial yaw.

**Margins** (`margins`): L(jω) on a log grid (1e-2 … 1e4 rad/s, 2000 points, extended by decades
while |L| > 1 at the top, up to 1e9 rad/s), crossings refined with `scipy.optimize.brentq` on the
exact expression.
- pm_deg: the phase margin in (−180°, 180°], the smallest over the gain crossovers (python-control
  takes the smallest |PM|: the same for one crossover), wc_rps its frequency; inf without a
  crossover, NaN when |L| > 1 still at the top of the grid.
- gm_db: the upper gain margin, the smallest positive one over the phase crossovers (L real
  negative), wpc_rps its frequency; when every crossover has |L| > 1, the one closest to 0 dB
  (negative: the gain must fall); inf when the phase never crosses −180°. gm_low_db: the lower
  gain margin (the gain reduction a conditionally stable loop tolerates: the negative margin
  closest to 0 dB; −inf if none).
- dm_s: the delay margin, the extra delay the loop tolerates: min over the crossovers of
  PM [rad]/ωc (0 when a PM ≤ 0, inf without crossover).
Far above the default grid (report-LQR gains) the grid may miss phase crossovers of the delayed
loop; the gain crossover and its PM stay exact, and the delay-free delay margin tells.

  Every gain crossover is kept (`crossovers`: (ω, PM) …, and `phase_crossovers`: (ω, GM) of the
  refined ones); dm_w_rps: the crossover that limits the delay margin.
- disk_margin: the balanced (skew 0) disk margin α = min 2|1 + L|/|1 − L| over the grid (exact
  delays), disk_gm_db = 20·log10((2 + α)/(2 − α)), disk_pm_deg = 2·atan(α/2) (`disk_margin_of`;
  python-control's `disk_margins` formula, which takes only rational systems).

**Poles**: eigenvalues of the delay-free linear closed loop (plant, errors, drag, actuator gains;
the motor lag adds one state per lagged channel) under u = K·(q_des − q); for the PD the cascade
linearised into K (4, 12).

**Stability** (`stable`, `max_abs_pole_z`, `pole_re_per_s`, `sampled`) is decided by the sampled
closed loop (`sampled_closed_loop`), never by a crossover: the continuous plant above discretised
exactly (zero-order hold, expm) over the base step h (the inner period, or the greatest common
divisor of it and the two latencies in physics steps), the IMU's and the position source's
latencies as chains of unit delays, the PD's outer loop (every inner_per_outer inner updates) and
the position source's hold (every pos_every) as held values, the linear law K_law; the periodic
model lifted exactly over its period (a multiple of the inner period: lcm of the two), stable iff
the monodromy's spectral radius ρ_P < 1. max_abs_pole_z is ρ per inner period (ρ_P^(T_in/T_P)),
pole_re_per_s = ln ρ_P/T_P. The warnings follow it: "unstable" only when it is unstable; a
stable closed loop with a loop whose PM ≤ 0 (several gain crossovers) names its disk margin.
Disk margins and the delay-approximated loops presume a stable closed loop (when it is not, the
simultaneous margin is 0).

**MIMO disk margin** (`simultaneous`): the loop broken at the four plant inputs at once,
L = K·D(s)·(sI − A)⁻¹·B·E(s) (D: the position-path and attitude-path delays, exact) gives the
loop-at-a-time disk margin of each input (`per_input`, from [(I + L)⁻¹]_ii) and the simultaneous
one, 1/max μ(S − I/2) over diagonal complex Δ, μ bounded above by D-scaling (`_mu_upper`; a
guaranteed lower bound of α; python-control needs slycot for it). `worst_loop`: the loop of
`loops` with the smallest disk margin.
"""

from quadsim.analysis.frequency import (
    W_MAX_RPS,
    W_MIN_RPS,
    W_POINTS,
    W_TOP_LIMIT_RPS,
    LoopFn,
    bode_of,
    disk_margin_of,
    frequency_grid,
    margins,
    simultaneous_disk_margin,
)
from quadsim.analysis.linear import (
    INPUTS,
    LQR_LOOPS,
    PD_LOOPS,
    mimo_loop_at_input,
    motor_tau_s,
    pd_gain_matrix,
    sampled_closed_loop,
    zoh,
)
from quadsim.analysis.report import (
    DISK_WARN,
    GM_WARN_DB,
    PM_WARN_DEG,
    Analysis,
    ErrorMargins,
    LoopMargins,
    MarginSummary,
    analyze,
    depends_on,
    loop_margins,
    margins_under_errors,
)

__all__ = ["DISK_WARN", "GM_WARN_DB", "INPUTS", "LQR_LOOPS", "PD_LOOPS", "PM_WARN_DEG", "W_MAX_RPS", "W_MIN_RPS",
           "W_POINTS", "W_TOP_LIMIT_RPS", "Analysis", "ErrorMargins", "LoopFn", "LoopMargins", "MarginSummary",
           "analyze", "bode_of", "depends_on", "disk_margin_of", "frequency_grid", "loop_margins", "margins",
           "margins_under_errors", "mimo_loop_at_input", "motor_tau_s", "pd_gain_matrix", "sampled_closed_loop",
           "simultaneous_disk_margin", "zoh"]
