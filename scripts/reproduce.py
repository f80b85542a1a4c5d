"""Reproduce the paper's Sec. IV: ``python scripts/reproduce.py [--quick] [--seeds N] ...``.

Trains every variant over N seeds (Hydra multirun, local parallel launcher), evaluates them
and the PD/PID baselines on every scenario and writes ``reports/<name>/REPORT.md``.
See ``docs/reproduction.md``.
"""

from __future__ import annotations

import sys

from quadrl.apps.reproduce.cli import parse_args, study_spec


def main() -> int:
    try:  # a bad command is refused here, before the study's imports (seconds)
        study_spec(parse_args())
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    from quadrl.apps.reproduce.study import main as run

    return run()


if __name__ == "__main__":
    sys.exit(main())
