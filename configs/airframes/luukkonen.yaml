# Luukkonen (2011), "Modelling and control of quadcopter", parameter set.
name: luukkonen
mass_kg: 0.468              # m, nominal mass [kg]
gravity_m_s2: 9.81          # g [m/s^2]
arm_length_m: 0.225         # l, centre of mass to rotor axis [m]
jx_kg_m2: 4.856e-3          # Jx, roll inertia [kg m^2]
jy_kg_m2: 4.856e-3          # Jy, pitch inertia [kg m^2]
jz_kg_m2: 8.801e-3          # Jz, yaw inertia [kg m^2]
thrust_coeff_n_s2: 2.980e-6 # b, rotor thrust = b Omega^2 [N s^2]
drag_coeff_n_m_s2: 1.140e-7 # d, rotor reaction torque = d Omega^2 [N m s^2]
thrust_to_weight: 2.0       # 4 b Omega_max^2 = thrust_to_weight * m g at nominal mass [1]
omega_min_rad_s: 0.0        # lowest rotor speed when armed [rad/s]
motor_tau_s: 0.0            # first-order motor lag time constant on Omega, 0 = none [s]
