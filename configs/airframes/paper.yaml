# The paper's quadrotor (the OS4 parameter set used by the A2CPID paper and its authors' code),
# with the physical rotor drag coefficient d = 7.5e-7 N m s^2 (their code prints 7.5e-5 but never uses it).
name: paper
mass_kg: 0.65               # m, nominal mass [kg]
gravity_m_s2: 9.81          # g [m/s^2]
arm_length_m: 0.23          # l, centre of mass to rotor axis [m]
jx_kg_m2: 7.5e-3            # Jx, roll inertia [kg m^2]
jy_kg_m2: 7.5e-3            # Jy, pitch inertia [kg m^2]
jz_kg_m2: 1.3e-2            # Jz, yaw inertia [kg m^2]
thrust_coeff_n_s2: 3.13e-5  # b, rotor thrust = b Omega^2 [N s^2]
drag_coeff_n_m_s2: 7.5e-7   # d, rotor reaction torque = d Omega^2 [N m s^2]
thrust_to_weight: 2.0       # 4 b Omega_max^2 = thrust_to_weight * m g at nominal mass [1]
omega_min_rad_s: 0.0        # lowest rotor speed when armed [rad/s]
motor_tau_s: 0.0            # first-order motor lag time constant on Omega, 0 = none [s]
