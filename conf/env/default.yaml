# Airframe (Table 2 + the decisions of docs/deviations.md) and training task.
num_envs: 1024
params:
  arm_length: 0.31        # L (m)
  thrust_coeff: 0.000572  # b
  yaw_coeff: 0.000172     # K_psi = c * b
  rotor_inertia: 0.0073   # I_p
  inertia_x: 0.008
  inertia_y: 0.008
  inertia_z: 0.03
  drag_x: 0.001
  drag_y: 0.001
  drag_z: 0.001
  omega_max: 100.0        # Omega_m (rad/s): not in the paper, decision
  total_lift: 2.0         # T of Eq. 17: not in the paper, decision
  dt: 0.02                # Table 1
  rate_limit_deg: 258.0
  angle_limit_deg: 45.0
  integrator: euler       # euler | rk4
  substeps: 1
alpha: 1.0                # Eq. 18
beta: 0.01
termination_penalty: null # null: automatic (never better to crash than to stay)
episode_length_s: 5.0
init_attitude_range_deg: 40.0
init_rate_range_deg: 0.0
desired_attitude_deg: [0.0, 0.0, 0.0]
desired_attitude_range_deg: null
randomize_arm_length: null  # e.g. [0.1, 1.2] to train across airframes
