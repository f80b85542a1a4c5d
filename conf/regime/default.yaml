# @package _global_
# quadrl's own defaults (conf/config.yaml, conf/algo/*): large batched iterations
# (1024 envs x 32 steps), 4 epochs x 4 minibatches, gradient-norm clip 0.5. Measured in
# docs/deviations.md ("Training regimes"): here PPO's clip almost never binds.
regime:
  name: default
