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
  # actuator, sensor and disturbance models (quadrl.dynamics.NonidealParams); 0 = off
  motor_tau_rise: 0.0     # rotor-speed lag time constant while speeding up (s)
  motor_tau_fall: 0.0     # ... while slowing down (s)
  command_delay: 0        # control steps between a command and its application
  noise_attitude_deg: 0.0 # std of the attitude measurement noise (deg)
  noise_rates_deg: 0.0    # std of the rate measurement noise (deg/s)
  bias_attitude_deg: 0.0  # per-episode attitude bias, uniform in +-this (deg)
  bias_rates_deg: 0.0     # per-episode rate bias (deg/s)
  disturbance_torque: 0.0 # per-episode constant torque, uniform in +-this x control authority
  impulse_prob: 0.0       # probability per step of a torque impulse
  impulse_torque: 0.0     # impulse torque, uniform in +-this x control authority
alpha: 1.0                # Eq. 18
beta: 0.01
termination_penalty: null # null: automatic (never better to crash than to stay)
episode_length_s: 5.0
init_attitude_range_deg: 40.0
init_rate_range_deg: 0.0
desired_attitude_deg: [0.0, 0.0, 0.0]
desired_attitude_range_deg: null
randomize_arm_length: null  # e.g. [0.1, 1.2] to train across airframes
distributions: {}         # {name: {field: [low, high] or [low, high, log_uniform]}}
randomize: null           # the distribution drawn at every reset (null: none)
observe_action: false     # append the commanded throttle to the observation
history: 1                # observation frames stacked (CatFrames); 1 = the current one
privileged_critic: false  # asymmetric critic: also reads the true parameters and state
action_rate_penalty: 0.0  # reward -= this x sum |a(t) - a(t-1)| (0: the paper's Eq. 18)
stagger_start: false      # first episode of each env starts at a random step count (spreads episode ends)
obs_norm: false           # running observation mean/std (TorchRL VecNorm), clipped; saved in checkpoints
obs_norm_clip: 10.0
reward_scaling: false     # reward / std of the running discounted return (DISC), clipped
reward_scaling_clip: 10.0
