# Slurm sweeps through submitit: `python scripts/train.py -m hydra/launcher=slurm ...`.
# Set partition/account for your cluster, e.g. hydra.launcher.partition=cpu.
defaults:
  - submitit_slurm

timeout_min: 120
cpus_per_task: 2
mem_gb: 8
tasks_per_node: 1
nodes: 1
partition: null
account: null
