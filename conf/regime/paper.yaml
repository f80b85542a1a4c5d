# @package _global_
# The paper's Table 1 as written where it is unambiguous: 4 actors, batch size M = 128,
# learning rate 0.00025 (constant: no schedule is given), gamma 0.99. Not given, chosen
# (docs/deviations.md, "Training regimes"): 512 steps per actor per iteration (2048
# frames, PPO's MuJoCo horizon, Schulman et al. 2017 Table 3), 10 epochs (same source),
# no gradient-norm clipping (the paper names none), lambda 0.95 and the swapped
# value / entropy coefficients of conf/algo (docs/deviations.md).
regime:
  name: paper
env:
  num_envs: 4               # Table 1: 4 actors
  stagger_start: true       # spread the 4 actors' episode ends (convergence resolution)
collector:
  frames_per_batch: 2048    # 4 actors x 512 steps: chosen
algo:
  gamma: 0.99               # Table 1
  num_epochs: 10            # chosen (Schulman et al. 2017, Table 3)
  num_minibatches: 16       # Table 1: batch size 128 = 2048 / 16
optim:
  lr: 2.5e-4                # Table 1
  anneal_lr: false          # Table 1 gives one rate
  max_grad_norm: null       # the paper names no gradient clipping
