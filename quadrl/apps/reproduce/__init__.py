"""The reproduction study of the paper's Sec. IV: ``scripts/reproduce.py``.

- :mod:`~quadrl.apps.reproduce.spec`: variants, baselines, scenarios, budgets, the paper's numbers.
- :mod:`~quadrl.apps.reproduce.sweep`: the training sweeps (Hydra multirun, local launcher).
- :mod:`~quadrl.apps.reproduce.evaluate`: every policy and baseline on every scenario.
- :mod:`~quadrl.apps.reproduce.data`: the numbers read back from the study's files.
- :mod:`~quadrl.apps.reproduce.stats`: the verdict rule (paired t-intervals) and convergence.
- :mod:`~quadrl.apps.reproduce.claims`: the paper's claims as tests.
- :mod:`~quadrl.apps.reproduce.figures`, :mod:`~quadrl.apps.reproduce.report`: figures and
  REPORT.md.
- :mod:`~quadrl.apps.reproduce.study`: the phases and the command line.

How to run it and what each claim's test is: ``docs/reproduction.md``.
"""
