# The paper's quadrotor with rotors five times its nominal weight (thrust-to-weight 5), so it can
# still hover at three times its mass: the airframe of the paper's mass-change scenario (m0 -> 3 m0).
name: paper_heavy_lift
mass_kg: 0.65               # m, nominal mass [kg]
gravity_m_s2: 9.81          # g [m/s^2]
arm_length_m: 0.23          # l, centre of mass to rotor axis [m]
jx_kg_m2: 7.5e-3            # Jx, roll inertia [kg m^2]
jy_kg_m2: 7.5e-3            # Jy, pitch inertia [kg m^2]
jz_kg_m2: 1.3e-2            # Jz, yaw inertia [kg m^2]
thrust_coeff_n_s2: 3.13e-5  # b, rotor thrust = b Omega^2 [N s^2]
drag_coeff_n_m_s2: 7.5e-7   # d, rotor reaction torque = d Omega^2 [N m s^2]
thrust_to_weight: 5.0       # 4 b Omega_max^2 = thrust_to_weight * m g at nominal mass [1]
omega_min_rad_s: 0.0        # lowest rotor speed when armed [rad/s]
motor_tau_s: 0.0            # first-order motor lag time constant on Omega, 0 = none [s]
