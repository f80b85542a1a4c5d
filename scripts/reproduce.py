"""Reproduce the paper's Sec. IV: ``python scripts/reproduce.py [--quick] [--seeds N] ...``.

Trains every variant over N seeds (Hydra multirun, local parallel launcher), evaluates them
and the PD/PID baselines on every scenario and writes ``reports/<name>/REPORT.md``.
See ``docs/reproduction.md``.
"""

from __future__ import annotations

import sys

from quadrl.apps.reproduce.study import main

if __name__ == "__main__":
    sys.exit(main())
