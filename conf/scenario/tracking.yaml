# Figs. 8/9 (Sec. IV.A.1): from [-30, -20, -10] deg to level, 10 s.
name: tracking
initial_attitude_deg: [[-30.0, -20.0, -10.0]]
arm_length: null           # m; null = env.params.arm_length (0.31)
duration_s: 10.0
desired_attitude_deg: [0.0, 0.0, 0.0]
