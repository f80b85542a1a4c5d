"""The robustness study (``docs/robust.md``, ``scripts/robust_study.py``): nominal- and
robust-trained policies against PD-III and the PID on the paper's arm-length protocol,
under rotor lag and sensor noise, on held-out airframes and on robustness maps.

- :mod:`~quadrl.apps.robust.spec`: variants, seeds, budgets and the scenarios.
- :mod:`~quadrl.apps.robust.study`: the train and evaluate phases (resumable).
- :mod:`~quadrl.apps.robust.report`: the numbers, the goals' verdicts, ``REPORT.md``.
"""
