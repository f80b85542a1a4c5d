# @package _global_
# DISC's defaults as its authors' code sets them (seungyulhan/disc, baselines/DISC/DISC.py:
# learn() signature l. 254-256, lr floor l. 397, Model l. 65-104, Runner l. 146-161,
# reuse l. 443-485). docs/deviations.md ("Training regimes") lists what differs here.
regime:
  name: disc
env:
  num_envs: 16              # DISC: 1 env x 2048 steps; batched as 16 envs x 128 steps (docs/deviations.md)
  stagger_start: true
  obs_norm: true            # running mean/std of observations, clipped to +-10 (l. 151-157)
  obs_norm_clip: 10.0
  reward_scaling: true      # reward / std of the running discounted return, clipped (l. 159-161)
  reward_scaling_clip: 10.0
collector:
  frames_per_batch: 2048    # nsteps = 2048
algo:
  gamma: 0.99
  lmbda: 0.95
  num_epochs: 10            # noptepochs
  num_minibatches: 32       # gradstepsperepoch: minibatches of 64
  entropy_coeff: 0.0        # no entropy term (l. 90-93)
  critic_coeff: 0.25        # loss = J + vf_coef * 0.5 * mean(max(...)), vf_coef = 0.5 (l. 74, 93)
  clip_value: 0.4           # PPO2 clipped value loss with the same epsilon (l. 68-74)
  normalize_advantage: true # per minibatch; IS-weighted with reuse (l. 107-109)
  dwc:
    clip_epsilon: 0.4       # epsilon = 0.4 (DWC only; PPO keeps its 0.2)
    is_target: 0.001        # J_targ
    is_factor: 1.5          # l. 500-505
    alpha_is_init: 1.0
    alpha_is_min: 0.0009765625
    alpha_is_max: 64.0
    reuse: true             # replay_length 64 batches, epsilon_b 0.1 (l. 443-452)
    reuse_capacity: 64
    reuse_max_deviation: 0.1
    is_weighted_advantage: true
optim:
  lr: 3.0e-4
  anneal_lr: true           # linear decay ...
  lr_min: 1.0e-4            # ... to a floor of 1e-4 (l. 397)
  max_grad_norm: null       # plain Adam, no gradient clipping (l. 100-104)
  eps: 1.0e-5
