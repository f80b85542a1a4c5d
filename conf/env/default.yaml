# The paper's airframe and training task: every env.* key keeps the schema default of
# quadrl.config.EnvConfig / ParamsConfig (Table 2 and Table 1 plus the decisions of
# docs/deviations.md; docs/configuration.md lists each key with its value, unit, range and
# source). Presets such as env=robust start from this file and hold only their differences.
{}
