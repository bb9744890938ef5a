# Disturbance rejection (the paper's Section IV-C and its RMSE table): hover at 1 m under Gauss-Markov
# gusts on the angular accelerations, 100 s at 100 Hz, the paper's torque-level structure.
# The gust process is the authors' code's (tau 3.2 s), scaled so that the static PID lands near the
# paper's PID column (4.49 / 3.85 / 2.50 deg); see docs/experiments.md for the calibration. The airframe
# is the paper's with their code's rotor drag, whose yaw authority is not limited by the rotors.
name: gusts
description: hover at 1 m under Gauss-Markov gusts on phi'', theta'', psi''
airframe: paper_code        # d = 7.5e-5: yaw torque up to 15.3 N m
seed: 1
duration_s: 100.0           # [s]
metrics_from_s: 3.0         # [s] RMSE ignores the take-off
disturbances:
  gusts:
    preset: authors_code    # tau 3.2 s, stationary std 7.31 rad/s^2 before the scales below
    roll_pitch_scale: 0.15  # [1] gain on phi'' and theta''
    yaw_scale: 1.5          # [1] gain on psi''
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
    yaw: {learning_rate: 3.0e-4, output_limit: 15.0}  # [N m] the airframe's yaw full scale, not 0.15
