"""The reproduction study of the paper's Sec. IV: ``scripts/reproduce.py``.

- :mod:`~quadrl.reproduce.spec`: variants, baselines, scenarios, budgets, the paper's numbers.
- :mod:`~quadrl.reproduce.sweep`: the training sweeps (Hydra multirun, local launcher).
- :mod:`~quadrl.reproduce.evaluate`: every policy and baseline on every scenario.
- :mod:`~quadrl.reproduce.data`: the numbers read back from the study's files.
- :mod:`~quadrl.reproduce.stats`: the verdict rule (paired t-intervals) and convergence.
- :mod:`~quadrl.reproduce.claims`: the paper's claims as tests.
- :mod:`~quadrl.reproduce.figures`, :mod:`~quadrl.reproduce.report`: figures and REPORT.md.
- :mod:`~quadrl.reproduce.study`: the phases and the command line.

How to run it and what each claim's test is: ``docs/reproduction.md``.
"""
