# No external logger; the CSV scalars are still written.
backend: none
log_every: 1
