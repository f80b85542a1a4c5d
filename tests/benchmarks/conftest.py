"""``benchmarks/`` is a top-level directory, not an installed package: put the repo root on
the path (as ``scripts/bench_*.py`` do)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


@pytest.fixture(scope="module")
def bench_cfg():
    """The benchmark's composed config (conf defaults, CPU) for a few small overrides."""
    from benchmarks.runs import compose_cfg
    from quadrl.config import register_configs

    register_configs()

    def make(*overrides: str):
        return compose_cfg(["algo=ppo", *overrides])[0]

    return make
