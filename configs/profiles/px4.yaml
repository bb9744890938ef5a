# PX4 (v1.14+ mc_att_control / mc_rate_control).
#
# The cascade: attitude P (MC_ROLL_P, MC_PITCH_P, MC_YAW_P, (rad/s)/rad) -> rate PID
# (MC_*RATE_P/I/D, normalised torque -1..1 per rad/s, per rad, per rad/s^2, times MC_*RATE_K) -> mixer.
# Same structure as ArduPilot's, so the same conversions (docs/gains.md):
#   rates mode:  MC_*_P = Kp; Ki, Kd shown, not pushed.
#   torque mode: MC_*RATE_P = Kd / FS, MC_*_P = Kp / Kd, MC_*RATE_I = Ki Kd / (Kp FS), for a constant
#                reference, no saturation, RATE_I << RATE_P ANG_P; MC_*RATE_D left as it is.
# Assumes MC_*RATE_K = 1 (the default; PX4 multiplies P, I and D by it) and MC_*RATE_FF = 0.
# PX4 has no actuator full-scale parameter: give FS here (N or N m of normalised torque 1.0 on your
# airframe), or leave null to take the learner state's config vehicle section.
#
# Bounds: PX4 parameter metadata (src/modules/mc_rate_control/mc_rate_control_params.yaml,
# src/modules/mc_att_control/mc_att_control_params.c): MC_ROLLRATE_P / MC_PITCHRATE_P 0.01..0.5,
# MC_YAWRATE_P 0..0.6, rate I >= 0 (upper bound here 2.0, ArduPilot's), MC_ROLL_P / MC_PITCH_P 0..12,
# MC_YAW_P 0..5; the angle P lower bound is raised to 0.5 as ArduPilot AutoTune's.
name: px4
autopilot: "PX4 v1.14+ (mc_att_control, mc_rate_control)"
mav_autopilot: 12  # the HEARTBEAT's autopilot type: another vehicle's is refused
description: "attitude P -> rate PID cascade; rate gains are normalised torque per rad/s"
max_change_pct: 50.0
full_scale:
  roll_param: null
  pitch_param: null
  yaw_param: null
  roll_n: null                # [N]; null = the state's config vehicle section
  pitch_n: null               # [N]
  yaw_nm: null                # [N m]
params:
  timeout_s: 0.5
  retries: 3
  probe_timeout_s: 0.3
rates:
  roll:
    angle_p: {param: MC_ROLL_P, conversion: kp, min: 0.5, max: 12.0}
  pitch:
    angle_p: {param: MC_PITCH_P, conversion: kp, min: 0.5, max: 12.0}
  yaw:
    angle_p: {param: MC_YAW_P, conversion: kp, min: 0.5, max: 5.0}
torque:
  roll:
    angle_p: {param: MC_ROLL_P, conversion: kp/kd, min: 0.5, max: 12.0}
    rate_p: {param: MC_ROLLRATE_P, conversion: kd/full_scale, min: 0.01, max: 0.5}
    rate_i: {param: MC_ROLLRATE_I, conversion: ki*kd/(kp*full_scale), min: 0.0, max: 2.0}
  pitch:
    angle_p: {param: MC_PITCH_P, conversion: kp/kd, min: 0.5, max: 12.0}
    rate_p: {param: MC_PITCHRATE_P, conversion: kd/full_scale, min: 0.01, max: 0.5}
    rate_i: {param: MC_PITCHRATE_I, conversion: ki*kd/(kp*full_scale), min: 0.0, max: 2.0}
  yaw:
    angle_p: {param: MC_YAW_P, conversion: kp/kd, min: 0.5, max: 5.0}
    rate_p: {param: MC_YAWRATE_P, conversion: kd/full_scale, min: 0.01, max: 0.6}
    rate_i: {param: MC_YAWRATE_I, conversion: ki*kd/(kp*full_scale), min: 0.0, max: 2.0}
