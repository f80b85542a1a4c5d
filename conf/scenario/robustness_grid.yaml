# Robustness map (not in the paper): 15 arm lengths 0.1 ... 1.5 m x 8 starts
# [-5k, -5k, -5k] deg (k = 1 ... 8), 120 runs in one batch, 10 s.
name: robustness_grid
initial_attitude_deg:
  - [-5.0, -5.0, -5.0]
  - [-10.0, -10.0, -10.0]
  - [-15.0, -15.0, -15.0]
  - [-20.0, -20.0, -20.0]
  - [-25.0, -25.0, -25.0]
  - [-30.0, -30.0, -30.0]
  - [-35.0, -35.0, -35.0]
  - [-40.0, -40.0, -40.0]
arm_length: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5]
combine: product
duration_s: 10.0
desired_attitude_deg: [0.0, 0.0, 0.0]
