"""Reference points for the training benchmark: a plain-torch PPO in CleanRL's style
(:mod:`~benchmarks.peers.plain_ppo` on :mod:`~benchmarks.peers.vec_env`) and
Stable-Baselines3's PPO (:mod:`~benchmarks.peers.sb3_ppo`) on quadrl's own Gymnasium env."""
