# Fig. 19 (Sec. IV.C.2): L = 1.5 m from [-40, -40, -40] deg, 10 s.
name: worst_case
initial_attitude_deg: [[-40.0, -40.0, -40.0]]
arm_length: [1.5]
duration_s: 10.0
desired_attitude_deg: [0.0, 0.0, 0.0]
