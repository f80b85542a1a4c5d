# quadrl.controllers.pid.PIDController; null gains = its tuned defaults (docs/pid_tuning.md).
name: pid
k_p: null                  # [roll, pitch, yaw], throttle per rad, <= 0
k_i: null                  # throttle per (rad s), <= 0
k_d: null                  # throttle per (rad/s), <= 0
integral_torque_limit: null
