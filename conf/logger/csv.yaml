# CSV scalars only (<run_dir>/logs/train/scalars/*.csv); no external logger.
backend: csv
log_every: 1
