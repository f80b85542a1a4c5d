"""The applications built on the library, the top layer (``docs/architecture.md``, Layers).

- :mod:`~quadrl.apps.evaluate`: what ``scripts/eval.py`` does (validate, own the output
  dir, evaluate, write).
- :mod:`~quadrl.apps.reproduce`: the reproduction study of the paper's Sec. IV
  (``scripts/reproduce.py``).
- :mod:`~quadrl.apps.robust`: the robustness study (``scripts/robust_study.py``).

No library package imports these (``tests/test_layering.py``).
"""
