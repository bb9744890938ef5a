# Example scenario for the SITL (a2cpid-sitl --scenario configs/scenarios/sitl_example.yaml).
# The sections name, description, reference and controller belong to the companion; the SITL ignores them.
name: sitl_example
description: paper airframe, gusts equivalent to the authors' code, the paper's mass schedule
airframe: paper              # a name in configs/airframes or a path to an airframe YAML
seed: 7                      # seeds every random stream (gusts, sensor noise) [integer]
duration_s: 100.0            # run length; the mass schedule preset 'paper' is spread over it [s]
disturbances:
  gusts:
    preset: authors_code     # none | paper_text (tau 0.3 s, rho 0.5) | authors_code (tau 3.2 s, std 7.31 rad/s^2, yaw x5)
    # tau_s: 3.2             # override: Gauss-Markov time constant [s]
    # rho: 5.78              # override: intensity, stationary std = rho sqrt(tau/2) [rad/s^2/sqrt(s)]
    # roll_pitch_scale: 1.0  # gain on phi'' and theta'' [1]
    # yaw_scale: 5.0         # gain on psi'' [1]
    # z_scale: 0.0           # gain on z'' [(m/s^2)/(rad/s^2)]
  mass_schedule: paper       # none | paper (m0, 2m0, 3m0, 2m0, m0 in fifths of duration_s) | [[t_s, factor], ...]
  sensor_noise:
    attitude_rad: 0.0        # std on phi, theta, psi [rad]
    rate_rad_s: 0.0          # std on the angular rates [rad/s]
    position_m: 0.0          # std on x, y, z [m]
  telemetry_latency_periods: 0   # telemetry shows the state this many control periods old [periods]
