# No stability augmentation: the agent commands the four throttles directly.
name: none
k_p: null
k_d: null
