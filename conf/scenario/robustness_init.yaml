# Fig. 12, robustness case II: 20 seeded random starts, uniform in +-30 deg per axis
# (the "safe range"), 10 s.
name: robustness_init
initial_attitude_deg: null
random_starts: 20
random_range_deg: 30.0
seed: 0
arm_length: null
duration_s: 10.0
desired_attitude_deg: [0.0, 0.0, 0.0]
