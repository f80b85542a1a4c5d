"""Training throughput and time to a control-quality threshold: :mod:`benchmarks.train`.

Usage:
    python scripts/bench_train.py --quick                     # smoke test, ~2 min
    python scripts/bench_train.py --seeds 5 --sas-seeds 3 --peers --profile --sweep \
        --write docs/benchmarks.md
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo root: benchmarks/

from benchmarks.train import main  # noqa: E402

if __name__ == "__main__":
    main()
