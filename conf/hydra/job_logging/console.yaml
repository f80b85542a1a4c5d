# Console only: the run writes its own <run_dir>/train.log (eval.log) once it holds the run dir,
# so a command that fails before (bad config, dir in use) touches no file (docs/reliability.md).
version: 1
formatters:
  simple:
    format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
handlers:
  console:
    class: logging.StreamHandler
    formatter: simple
    stream: ext://sys.stdout
root:
  level: INFO
  handlers: [console]
disable_existing_loggers: false
