"""Configs for the TorchRL-trainer integration tests."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from quadrl.config import TrainConfig, register_configs
from quadrl.training.run import prepare

ROOT = Path(__file__).resolve().parents[2]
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


@pytest.fixture(autouse=True)
def _restore_torchrl_logger():
    """Training routes TorchRL's logger through logging (route_torchrl_logging); put it back
    so later tests see TorchRL's default state."""
    lg = logging.getLogger("torchrl")
    saved = (list(lg.handlers), lg.propagate, lg.level)
    yield
    lg.handlers[:] = saved[0]
    lg.propagate, lg.level = saved[1], saved[2]


@pytest.fixture
def train_cfg():
    """A typed quadrl config from ``conf/`` with the tiny overrides plus ``overrides``."""
    register_configs()

    def _make(*overrides: str) -> tuple[TrainConfig, dict]:
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            cfg = compose("config", overrides=TINY + list(overrides))
        typed, container, _ = prepare(cfg)
        return typed, container

    return _make
