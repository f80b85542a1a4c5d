# @package _global_
# PPO with dimension-wise clipping (DISC, ref. [37]; docs/deviations.md rows 10-12):
# ppo + the DWC loss. algo.dwc.* defaults: quadrl.config.DwcConfig (docs/configuration.md).
defaults:
  - ppo
  - _self_
algo:
  name: ppo_dwc
  loss: dwc
