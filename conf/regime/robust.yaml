# @package _global_
# Robust training (docs/robust.md, "Training recipe"), used with env=robust:
#   python scripts/train.py env=robust regime=robust algo=ppo
# No entropy bonus and a small initial std: with the defaults (entropy 0.01, std 0.25
# throttle) the std stayed at 0.26-0.27 over 13 M frames and the deterministic mean
# left [0, 1]; 9.8 M frames train in about 3 min on 2 cores (2 threads, idle machine).
regime:
  name: robust
model:
  init_std: 0.1             # 0.05 throttle (0.1 of the action half-width)
algo:
  entropy_coeff: 0.0
collector:
  total_frames: 9830400     # 300 iterations of 32,768 frames
