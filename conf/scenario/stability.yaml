# Figs. 15/16 (Sec. IV.B.2): from [-30, -30, -30] deg, 8 s.
name: stability
initial_attitude_deg: [[-30.0, -30.0, -30.0]]
arm_length: null
duration_s: 8.0
desired_attitude_deg: [0.0, 0.0, 0.0]
