# A helix (Section IV-B): a 1 m circle every 25 s while climbing 1.5 m over the run; no disturbance.
name: helix
description: helix of radius 1 m, 25 s per turn, climbing 1.5 cm/s
airframe: paper_code        # the paper's plant as its authors' code has it (see gusts.yaml)
seed: 1
duration_s: 100.0           # [s]
metrics_from_s: 3.0         # [s]
disturbances:
  gusts: {preset: none}
reference:
  kind: helix
  amplitude_m: 1.0          # [m] radius
  period_s: 25.0            # [s] one turn
  altitude_m: 1.0           # [m] where the climb starts
  climb_rate_m_s: 0.015     # [m/s]
  start_delay_s: 3.0        # [s]
controller:
  learner: {adam_amsgrad: true}  # AMSGrad, not the paper's plain Adam: docs/experiments.md, "Optimiser"
  control: {mode: torque}
  axes:
    roll: {learning_rate: 1.0e-3}
    pitch: {learning_rate: 1.0e-3}
    yaw: {learning_rate: 3.0e-4, output_limit: 15.0}  # [N m] the airframe's yaw full scale
