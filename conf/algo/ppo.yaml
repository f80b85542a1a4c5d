# @package _global_
# Plain PPO (joint-ratio clipping, TorchRL's ClipPPOLoss).
algo:
  name: ppo
  loss: clip
  clip_epsilon: 0.2
  entropy_coeff: 0.01       # Table 1 says 0.5: read as swapped with the value coeff (docs/deviations.md)
  critic_coeff: 0.5
  gamma: 0.99               # Table 1
  lmbda: 0.95
  num_epochs: 4
  num_minibatches: 4
  normalize_advantage: true
  clip_value: null          # PPO2 clipped value loss radius (DISC: 0.4); null: off
