"""The results core: one definition of every number quadrl reports. numpy and stdlib only.

Nothing here imports torch or any other part of quadrl, so that evaluation, reproduction,
the robustness study, plotting, the benchmarks and the PID tuner all score, aggregate and
describe results the same way:

- :mod:`~quadrl.results.metrics`: step-response metrics of attitude-error arrays (IAE,
  steady-state MAE, settling and rise time, overshoot, effort, smoothness, motor output),
  the final-window mask and the penalised error of a run that left the envelope.
- :mod:`~quadrl.results.stats`: mean, sample std and Student-t interval.
- :mod:`~quadrl.results.io`: the saved result formats (``trajectories.npz``,
  ``summary.json``, ``metrics.csv``).
- :mod:`~quadrl.results.machine`: what machine a number was measured on.
- :mod:`~quadrl.results.tables`: markdown tables.
- :mod:`~quadrl.results.scoring`: every metric of a batch of trajectories
  (:class:`~quadrl.results.scoring.MetricOptions`, ``compute_metrics``) and ``EvalResult``,
  one controller in one scenario with its saved outputs.
"""
