# The paper's quadrotor as the authors' code prints it: the OS4 parameter set with the rotor drag
# coefficient d = 7.5e-5 N m s^2, a hundred times the physical 7.5e-7 of `paper`. Their code has no
# motors, so its yaw torque is never limited by the rotors; here d = 7.5e-5 gives the same effect:
# 15.3 N m of yaw at full scale (1175 rad/s^2) against the physical airframe's 0.153 N m. The paper's
# scenarios `square`, `helix` and `gusts` fly it, so that its yaw gusts can be matched
# (docs/experiments.md).
name: paper_code
mass_kg: 0.65               # m, nominal mass [kg]
gravity_m_s2: 9.81          # g [m/s^2]
arm_length_m: 0.23          # l, centre of mass to rotor axis [m]
jx_kg_m2: 7.5e-3            # Jx, roll inertia [kg m^2]
jy_kg_m2: 7.5e-3            # Jy, pitch inertia [kg m^2]
jz_kg_m2: 1.3e-2            # Jz, yaw inertia [kg m^2]
thrust_coeff_n_s2: 3.13e-5  # b, rotor thrust = b Omega^2 [N s^2]
drag_coeff_n_m_s2: 7.5e-5   # d, rotor reaction torque = d Omega^2 [N m s^2], the authors' code's value
thrust_to_weight: 2.0       # 4 b Omega_max^2 = thrust_to_weight * m g at nominal mass [1]
omega_min_rad_s: 0.0        # lowest rotor speed when armed [rad/s]
motor_tau_s: 0.0            # first-order motor lag time constant on Omega, 0 = none [s]
