# @package _global_
# PPO-DWC with PD stability augmentation; SAS defaults to Table 3 parameter III.
defaults:
  - override /sas: param_iii
algo:
  name: ppo_dwc_pd
  loss: dwc
  clip_epsilon: 0.2
  entropy_coeff: 0.01       # Table 1 says 0.5: read as swapped with the value coeff (docs/deviations.md)
  critic_coeff: 0.5
  gamma: 0.99
  lmbda: 0.95
  num_epochs: 4
  num_minibatches: 4
  normalize_advantage: true
  clip_value: null          # PPO2 clipped value loss radius (DISC: 0.4); null: off
  dwc:
    aggregation: product    # product (DISC) | mean (ablation: per-dimension average)
    self_normalize: true    # divide by stop-gradient mean ratio
    is_loss: true           # J_IS with adaptive alpha_IS (Eq. 11-12)
    alpha_is_init: 1.0
    is_target: 0.001        # J_target
    is_factor: 2.0          # k of Eq. 12 (DISC's code: 1.5)
    alpha_is_min: 0.0009765625
    alpha_is_max: 64.0
    clip_epsilon: null      # DWC's own eps (DISC: 0.4); null: algo.clip_epsilon
    reuse: false            # DISC's reuse of recent batches (off: on-policy DWC)
    reuse_capacity: 64
    reuse_max_deviation: 0.1
    is_weighted_advantage: true  # with reuse: DISC's IS-weighted advantage normalisation
