# Robust training preset: the paper's airframe plus rotor lag, command delay, sensor noise
# and bias, torque disturbances, domain randomisation of every physical field, an action
# and observation history and an asymmetric critic. `python scripts/train.py env=robust`.
# Ranges and their sources: docs/robust.md (peer files cited there).
defaults:
  - default
  - _self_

params:
  # the values the nominal evaluations use; training redraws them from distributions.train
  motor_tau_rise: 0.03      # Aerial Gym's default is about 0.04 s (motor_model.py)
  motor_tau_fall: 0.05      # RLtools: fall slower than rise (l2f/multirotor.h)
  command_delay: 0
  noise_attitude_deg: 0.1   # ~2x learning-to-fly's sigma 0.001 rad
  noise_rates_deg: 0.5      # ~4x learning-to-fly's sigma 0.002 rad/s
  bias_attitude_deg: 0.2    # decision: well inside the 1 deg settling band
  bias_rates_deg: 0.5
  disturbance_torque: 0.02  # 2 % of the control authority per axis
  impulse_prob: 0.02        # Aerial Gym's kick probability per step
  impulse_torque: 0.1       # 10 % of the control authority for one step

distributions:
  # drawn per env at every reset during training
  train:
    arm_length: [0.08, 1.3]                         # the paper's 0.1-1.2 m plus a margin
    thrust_coeff: [0.000486, 0.000658]              # b x 0.85-1.15
    yaw_coeff: [0.000138, 0.000215, log_uniform]    # K_psi x 0.8-1.25 (OmniDrones: force-to-moment)
    rotor_inertia: [0.00365, 0.011]                 # I_p x 0.5-1.5
    inertia_x: [0.0064, 0.01, log_uniform]          # x 0.8-1.25 (OmniDrones: inertia)
    inertia_y: [0.0064, 0.01, log_uniform]
    inertia_z: [0.024, 0.0375, log_uniform]
    drag_x: [0.0005, 0.004, log_uniform]            # OmniDrones: drag
    drag_y: [0.0005, 0.004, log_uniform]
    drag_z: [0.0005, 0.004, log_uniform]
    omega_max: [95.0, 105.0]
    total_lift: [1.8, 2.2]                          # hover throttle 0.45-0.55 (thrust-to-weight)
    motor_tau_rise: [0.0, 0.03]                     # from 0 (the paper); narrower than RLtools' 0.05-0.09 s: docs/robust.md
    motor_tau_fall: [0.0, 0.05]                     # RLtools 0.07-0.3 s; capped at 0.05 s, see docs/robust.md
    command_delay: [0, 1]                           # control steps (20 ms each)
    noise_attitude_deg: [0.0, 0.2]
    noise_rates_deg: [0.0, 1.0]
    disturbance_torque: [0.0, 0.03]
  # held-out airframes: every field lies outside its training range (no overlap)
  heldout:
    arm_length: [1.35, 1.6]
    thrust_coeff: [0.000665, 0.00072]
    inertia_x: [0.0102, 0.012]
    inertia_y: [0.0102, 0.012]
    inertia_z: [0.038, 0.045]
    drag_x: [0.0042, 0.006]
    drag_y: [0.0042, 0.006]
    drag_z: [0.0042, 0.006]
    total_lift: [2.25, 2.5]
    motor_tau_rise: [0.062, 0.08]
    motor_tau_fall: [0.105, 0.15]

randomize: train
observe_action: true    # the commanded throttle is part of the observation ...
history: 4              # ... and CatFrames stacks the last 4 observations (40 inputs)
privileged_critic: true # the critic also reads the true parameters and state
action_rate_penalty: 0.1  # without it the policies chatter bang-bang (docs/robust.md)
hover_penalty: 1.0        # without it the collective drifts into saturation (docs/robust.md)
