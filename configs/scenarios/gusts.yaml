# Disturbance rejection (the paper's Section IV-C and its RMSE table): hover at 1 m under Gauss-Markov
# gusts on the angular accelerations, 100 s at 100 Hz, the paper's torque-level structure.
# The gust process is the authors' code's (tau 3.2 s), scaled so that the static PID lands near the
# paper's PID column (4.49 / 3.85 / 2.50 deg); see docs/experiments.md for the calibration.
name: gusts
description: hover at 1 m under Gauss-Markov gusts on phi'', theta'', psi''
airframe: paper
seed: 1
duration_s: 100.0           # [s]
metrics_from_s: 3.0         # [s] RMSE ignores the take-off
disturbances:
  gusts:
    preset: authors_code    # tau 3.2 s, stationary std 7.31 rad/s^2 before the scales below
    roll_pitch_scale: 0.15  # [1] gain on phi'' and theta''
    yaw_scale: 0.5          # [1] gain on psi'' (more spins the paper airframe: its yaw authority is small)
reference:
  kind: hover
  altitude_m: 1.0           # [m]
controller:
  learner: {adam_amsgrad: true}  # AMSGrad, not the paper's plain Adam: docs/experiments.md, "Optimiser"
  control:
    mode: torque            # SET_ACTUATOR_CONTROL_TARGET: the paper's PID-to-torque structure
  axes:                     # learning rates tuned for this scenario (docs/experiments.md); the rest default
    roll: {learning_rate: 1.0e-3}
    pitch: {learning_rate: 1.0e-3}
    yaw: {learning_rate: 1.0e-4}
