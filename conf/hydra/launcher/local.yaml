# Local parallel sweeps: `python scripts/train.py -m hydra/launcher=local algo=ppo,ppo_dwc seed=0,1`.
# Each job runs in its own worker process with one torch thread (set by scripts/train.py).
defaults:
  - joblib

n_jobs: 2          # one job per core on the 2-core reference machine
prefer: processes
verbose: 0
