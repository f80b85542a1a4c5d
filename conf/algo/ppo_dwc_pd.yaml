# @package _global_
# PPO-DWC with PD stability augmentation: ppo_dwc + sas=param_iii (Table 3 parameter III);
# an explicit sas= on the command line wins.
defaults:
  - ppo_dwc
  - override /sas: param_iii
  - _self_
algo:
  name: ppo_dwc_pd
