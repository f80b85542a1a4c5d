# wandb offline (never touches the network; `wandb sync <run_dir>/wandb/offline-run-*` later) + CSV.
backend: wandb
project: quadrl
mode: offline
log_every: 1
