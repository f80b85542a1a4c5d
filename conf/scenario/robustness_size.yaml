# Figs. 10/11, robustness case I: arm length 0.1 ... 1.2 m (12 runs, inertia and mass
# unchanged) from [-15, -10, -10] deg, 10 s.
name: robustness_size
initial_attitude_deg: [[-15.0, -10.0, -10.0]]
arm_length: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2]
combine: product
duration_s: 10.0
desired_attitude_deg: [0.0, 0.0, 0.0]
