# `gusts` with the gust spectrum of the paper's text (Gauss-Markov, tau 0.3 s, rho 0.5: preset
# paper_text) instead of the authors' code's (tau 3.2 s), calibrated in amplitude so that the static
# PID lands near the paper's PID column (4.49 / 3.85 / 2.50 deg): 3.94 / 4.44 / 2.50 over seeds 1-5.
# Under it A2CPID gains less than under `gusts`: docs/experiments.md, "The paper text's faster gusts".
name: gusts_fast
description: hover at 1 m under fast Gauss-Markov gusts (tau 0.3 s) on phi'', theta'', psi''
airframe: paper_code        # d = 7.5e-5: yaw torque up to 15.3 N m
seed: 1
duration_s: 100.0           # [s]
metrics_from_s: 3.0         # [s] RMSE ignores the take-off
disturbances:
  gusts:
    preset: paper_text      # tau 0.3 s, rho 0.5: stationary std 0.194 rad/s^2 before the scales below
    roll_pitch_scale: 5.2   # [1] gain on phi'' and theta'' (std 1.01 rad/s^2)
    yaw_scale: 59.0         # [1] gain on psi'' (std 11.4 rad/s^2)
reference:
  kind: hover
  altitude_m: 1.0           # [m]
controller:                 # as `gusts`
  learner: {adam_amsgrad: true}
  control:
    mode: torque
  axes:
    roll: {learning_rate: 1.0e-3}
    pitch: {learning_rate: 1.0e-3}
    yaw: {learning_rate: 3.0e-4, output_limit: 15.0}
