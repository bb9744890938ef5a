# Mass uncertainty (Section IV-B): the paper's schedule m0 -> 2 m0 -> 3 m0 -> 2 m0 -> m0 in equal fifths,
# hovering at 1 m. The rotors are sized to lift 3 m0 (thrust-to-weight 5 at m0); the thrust feed-forward
# keeps using the nominal mass, so the altitude loop must make up for the rest.
name: mass
description: hover at 1 m while the mass goes m0, 2 m0, 3 m0, 2 m0, m0
airframe: paper_heavy_lift
seed: 1
duration_s: 100.0           # [s]
metrics_from_s: 3.0         # [s]
disturbances:
  gusts: {preset: none}
  mass_schedule: paper
reference:
  kind: hover
  altitude_m: 1.0           # [m]
controller:
  learner: {adam_amsgrad: true}  # AMSGrad, not the paper's plain Adam: docs/experiments.md, "Optimiser"
  control: {mode: torque}
  axes:
    z:
      output_limit: 25.0    # [m/s^2] room for 2 g of correction at 3 m0
      integral_limit: 15.0  # [m s] the integral must carry 2 g / ki
