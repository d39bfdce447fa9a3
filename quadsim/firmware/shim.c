/* quadsim's flat entry points into the Crazyflie firmware's controllers (compiled from a firmware
 * checkout by quadsim/firmware/build.py; no firmware source is kept in quadsim). One call is one
 * tick of the firmware's 1 kHz stabilizer loop: the controller, then powerDistribution and
 * powerDistributionCap, as stabilizer.c runs them (battery compensation left out: with
 * cf2_defconfig the mixer's value means thrust).
 *
 * qs_init(controller)            1: controllerPidInit, 2: controllerMellingerInit (its defaults)
 * qs_step(controller, tick, in, out)
 *   in  (26 doubles): setpoint position [m] (3), velocity [m/s] (3), acceleration [m/s²] (3), yaw [deg],
 *       state position (3), velocity (3), attitude quaternion w, x, y, z (4), attitude roll, pitch,
 *       yaw [deg] as state_t holds them (pitch negated), gyro x, y, z [deg/s]
 *   out (9 doubles): control_t thrust, roll, pitch, yaw; the four motor commands after the cap [PWM];
 *       whether the cap lowered them
 * qs_power(thrust, roll, pitch, yaw, out): the legacy power distribution and the cap alone (out: 5)
 * Setpoint mode: position x, y, z absolute, yaw absolute, zero attitude rates (the high-level
 * commander's full-state setpoint without its attitude-rate feed-forward). */
#include <string.h>
#include "stabilizer_types.h"
#include "controller_pid.h"
#include "controller_mellinger.h"
#include "power_distribution.h"

static control_t control;
static controllerMellinger_t mellinger;

void qs_init(int controller) {
  memset(&control, 0, sizeof(control));
  if (controller == 1) controllerPidInit();
  else controllerMellingerInit(&mellinger);
}

static void distribute(const control_t *c, double *out) {
  motors_thrust_uncapped_t uncapped;
  motors_thrust_pwm_t pwm;
  powerDistribution(c, &uncapped);
  bool capped = powerDistributionCap(&uncapped, &pwm);
  out[0] = c->thrust;
  out[1] = c->roll;
  out[2] = c->pitch;
  out[3] = c->yaw;
  for (int i = 0; i < 4; i++) out[4 + i] = pwm.list[i];
  out[8] = capped ? 1.0 : 0.0;
}

int qs_step(int controller, unsigned int tick, const double *in, double *out) {
  setpoint_t sp;
  state_t st;
  sensorData_t se;
  memset(&sp, 0, sizeof(sp));
  memset(&st, 0, sizeof(st));
  memset(&se, 0, sizeof(se));
  sp.mode.x = modeAbs; sp.mode.y = modeAbs; sp.mode.z = modeAbs; sp.mode.yaw = modeAbs;
  sp.position.x = in[0]; sp.position.y = in[1]; sp.position.z = in[2];
  sp.velocity.x = in[3]; sp.velocity.y = in[4]; sp.velocity.z = in[5];
  sp.acceleration.x = in[6]; sp.acceleration.y = in[7]; sp.acceleration.z = in[8];
  sp.attitude.yaw = in[9];
  sp.attitudeQuaternion.w = 1.0f;
  st.position.x = in[10]; st.position.y = in[11]; st.position.z = in[12];
  st.velocity.x = in[13]; st.velocity.y = in[14]; st.velocity.z = in[15];
  st.attitudeQuaternion.w = in[16]; st.attitudeQuaternion.x = in[17];
  st.attitudeQuaternion.y = in[18]; st.attitudeQuaternion.z = in[19];
  st.attitude.roll = in[20]; st.attitude.pitch = in[21]; st.attitude.yaw = in[22];
  se.gyro.x = in[23]; se.gyro.y = in[24]; se.gyro.z = in[25];
  if (controller == 1) controllerPid(&control, &sp, &se, &st, tick);
  else controllerMellinger(&mellinger, &control, &sp, &se, &st, tick);
  distribute(&control, out);
  return 0;
}

void qs_power(double thrust, double roll, double pitch, double yaw, double *out) {
  double all[9];
  control_t c;
  memset(&c, 0, sizeof(c));
  c.controlMode = controlModeLegacy;
  c.thrust = thrust;
  c.roll = (int16_t)roll;
  c.pitch = (int16_t)pitch;
  c.yaw = (int16_t)yaw;
  distribute(&c, all);
  for (int i = 0; i < 4; i++) out[i] = all[4 + i];
  out[4] = all[8];
}
