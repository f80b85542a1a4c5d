"""Helpers to compose training configs through Hydra's compose API."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from quadrl.config import register_configs

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")
TINY = [
    "logger=csv",
    "progress=false",
    "eval.enabled=false",
    "env.num_envs=64",
    "collector.frames_per_batch=2048",
    "collector.total_frames=8192",
    "checkpoint.every_iters=1",
    "torch_threads=1",
]


@pytest.fixture
def tiny() -> list[str]:
    """Overrides for a tiny, fast, deterministic run."""
    return list(TINY)


@pytest.fixture
def compose_cfg():
    register_configs()

    def _compose(*overrides: str):
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            return compose("config", overrides=list(overrides))

    return _compose
