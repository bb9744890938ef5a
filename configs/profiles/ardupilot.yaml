# ArduPilot (ArduCopter 4.x AC_AttitudeControl) and the bundled SITL, which uses the same names.
#
# The cascade: angle P (ATC_ANG_*_P, (rad/s)/rad) -> rate PID (ATC_RAT_*_P/I/D, normalised torque
# -1..1 per rad/s, per rad, per rad/s^2) -> mixer. The daemon's gains become these params as follows
# (docs/gains.md derives it):
#
#   rates mode  (daemon command = body-rate request [rad/s], into the autopilot's rate loop):
#     ATC_ANG_*_P = Kp                        one to one, (rad/s)/rad
#     Ki, Kd: no counterpart in a P-only angle loop -> shown, not pushed
#   torque mode (daemon command = torque input u [N, or N m for yaw], the paper's structure):
#     for a constant reference, normalised torque = RATE_P (ANG_P e - rate) + RATE_I int(ANG_P e - rate)
#     and u / FS = (Kp e + Ki int(e) - Kd rate) / FS, so
#     ATC_RAT_*_P = Kd / FS                   FS = full scale [N or N m] of normalised torque 1
#     ATC_ANG_*_P = Kp / Kd
#     ATC_RAT_*_I = Ki / (ANG_P FS) = Ki Kd / (Kp FS)
#       conditions: constant (or slow) reference; no saturation (ATC_RATE_MAX, torque limits, IMAX);
#       RATE_I also adds RATE_I (e - e0), a proportional term the paper's PID has not (negligible while
#       RATE_I << RATE_P ANG_P); RATE_D acts on angular acceleration (no counterpart, left as it is).
#   z (altitude): no counterpart mapped (ArduPilot's PSC_* is a different, three-loop cascade).
#
# tuned: the rate gains a tune-mode result (`a2cpid-mav run --mode tune`, tuned-gains-*.yaml) holds are
# already ATC_RAT_* values; `gains push --tuned FILE` sets them as they are, within these bounds.
#
# Bounds: ArduPilot AutoTune's limits (libraries/AC_AutoTune: rate P 0.01..2.0, rate D <= 0.2, angle
# P 0.5..40); rate I within the parameter's 0..2 (ATC_RAT_*_I @Range 0.01..2.0; 0 allowed so that
# Ki = 0 can be pushed; the SITL accepts 0..2).
name: ardupilot
autopilot: "ArduCopter 4.x (AC_AttitudeControl_Multi), bundled a2cpid-sitl"
mav_autopilot: 3  # the HEARTBEAT's autopilot type: another vehicle's is refused
description: "angle P -> rate PID cascade; rate gains are normalised torque per rad/s"
max_change_pct: 50.0          # [%] largest change of one param per push (AutoTune moves 5 % per twitch)
full_scale:                   # normalised torque 1.0 in the daemon's torque-mode units
  roll_param: SIM_ACT_RLL_N   # [N]   read from the vehicle if it has it (the SITL does)
  pitch_param: SIM_ACT_PIT_N  # [N]
  yaw_param: SIM_ACT_YAW_NM   # [N m]
  roll_n: null                # fallback [N]; null = the state's config vehicle section
  pitch_n: null
  yaw_nm: null
params:
  timeout_s: 0.5              # [s] wait for a PARAM_VALUE, then resend
  retries: 3
  probe_timeout_s: 0.3        # [s] wait for an optional param (the full scales) before the fallback
rates:
  roll:
    angle_p: {param: ATC_ANG_RLL_P, conversion: kp, min: 0.5, max: 40.0}
  pitch:
    angle_p: {param: ATC_ANG_PIT_P, conversion: kp, min: 0.5, max: 40.0}
  yaw:
    angle_p: {param: ATC_ANG_YAW_P, conversion: kp, min: 0.5, max: 40.0}
torque:
  roll:
    angle_p: {param: ATC_ANG_RLL_P, conversion: kp/kd, min: 0.5, max: 40.0}
    rate_p: {param: ATC_RAT_RLL_P, conversion: kd/full_scale, min: 0.01, max: 2.0}
    rate_i: {param: ATC_RAT_RLL_I, conversion: ki*kd/(kp*full_scale), min: 0.0, max: 2.0}
  pitch:
    angle_p: {param: ATC_ANG_PIT_P, conversion: kp/kd, min: 0.5, max: 40.0}
    rate_p: {param: ATC_RAT_PIT_P, conversion: kd/full_scale, min: 0.01, max: 2.0}
    rate_i: {param: ATC_RAT_PIT_I, conversion: ki*kd/(kp*full_scale), min: 0.0, max: 2.0}
  yaw:
    angle_p: {param: ATC_ANG_YAW_P, conversion: kp/kd, min: 0.5, max: 40.0}
    rate_p: {param: ATC_RAT_YAW_P, conversion: kd/full_scale, min: 0.01, max: 2.0}
    rate_i: {param: ATC_RAT_YAW_I, conversion: ki*kd/(kp*full_scale), min: 0.0, max: 2.0}
tuned:
  roll:
    p: {param: ATC_RAT_RLL_P, min: 0.01, max: 2.0}
    i: {param: ATC_RAT_RLL_I, min: 0.0, max: 2.0}
    d: {param: ATC_RAT_RLL_D, min: 0.0, max: 0.2}
  pitch:
    p: {param: ATC_RAT_PIT_P, min: 0.01, max: 2.0}
    i: {param: ATC_RAT_PIT_I, min: 0.0, max: 2.0}
    d: {param: ATC_RAT_PIT_D, min: 0.0, max: 0.2}
  yaw:
    p: {param: ATC_RAT_YAW_P, min: 0.01, max: 2.0}
    i: {param: ATC_RAT_YAW_I, min: 0.0, max: 2.0}
    d: {param: ATC_RAT_YAW_D, min: 0.0, max: 0.2}
