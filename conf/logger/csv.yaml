backend: csv
log_every: 1
