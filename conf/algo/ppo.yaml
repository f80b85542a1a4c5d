# @package _global_
# Plain PPO: joint-ratio clipping (TorchRL's ClipPPOLoss). Every other algo.* key keeps the
# schema default of quadrl.config.AlgoConfig (docs/configuration.md: values and sources).
algo:
  name: ppo
  loss: clip
