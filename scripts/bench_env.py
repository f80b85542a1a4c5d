"""Throughput of the quadrotor attitude env, in env-steps per second: :mod:`benchmarks.env`.

Usage:
    python scripts/bench_env.py --threads 1 --compile --collector --breakdown --profile \
        --write docs/benchmarks.md
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo root: benchmarks/

from benchmarks.env import main  # noqa: E402

if __name__ == "__main__":
    main()
