# The paper's square path at constant height (Section IV-A): x and y square waves of 1 m around 1 m,
# a quarter period apart, z = 1 m, yaw a 10 degree square wave; no disturbance.
name: square
description: square path at 1 m, yaw square wave of 10 deg, no disturbance
airframe: paper_code        # the paper's plant as its authors' code has it (see gusts.yaml)
seed: 1
duration_s: 100.0           # [s]
metrics_from_s: 3.0         # [s] RMSE ignores the take-off
disturbances:
  gusts: {preset: none}
reference:
  kind: square
  center_x_m: 1.0           # [m]
  center_y_m: 1.0           # [m]
  amplitude_m: 1.0          # [m]
  period_s: 40.0            # [s] one lap: each corner is held 10 s
  altitude_m: 1.0           # [m]
  yaw_amplitude_rad: 0.1745 # [rad] 10 deg
  start_delay_s: 3.0        # [s] take off and hover first
controller:
  learner: {adam_amsgrad: true}  # AMSGrad, not the paper's plain Adam: docs/experiments.md, "Optimiser"
  control: {mode: torque}
  axes:
    roll: {learning_rate: 1.0e-3}
    pitch: {learning_rate: 1.0e-3}
    yaw: {learning_rate: 3.0e-4, output_limit: 15.0}  # [N m] the airframe's yaw full scale
