# Tune mode (docs/tune_mode.md): mass and inertias doubled from t = 0 on the heavy-lift paper airframe
# (twr 5 at m0, so 2.5 at 2 m0: room left for the attitude torques), light gusts so that seeds differ.
# The pilot's references (hover, then the square path as attitude steps) come from a scripted ground
# station. With the inertias doubled the default rate gains are half as stiff as on the nominal vehicle.
name: tune_mass
description: mass and inertia x2 from t = 0, light gusts; the pilot flies hover then the square path
airframe: paper_heavy_lift
seed: 1
duration_s: 60.0            # [s]
disturbances:
  gusts:
    preset: authors_code    # tau 3.2 s, stationary std 7.31 rad/s^2 before the scales below
    roll_pitch_scale: 0.15  # [1]
    yaw_scale: 0.1          # [1]
  mass_schedule:
    steps: [[0.0, 2.0]]     # [s, factor of m0]
    scale_inertia: true     # Jx, Jy, Jz x2 too: the payload is distributed like the airframe
