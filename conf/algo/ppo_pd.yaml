# @package _global_
# PPO with PD stability augmentation (Algorithm 2): ppo + sas=param_iii (Table 3 parameter
# III); an explicit sas= on the command line wins.
defaults:
  - ppo
  - override /sas: param_iii
  - _self_
algo:
  name: ppo_pd
