"""TorchRL's own coloured stdout handler would print into the progress bar; the run routes
its records through the standard logging tree instead."""

from __future__ import annotations

import logging

import pytest
import torchrl  # noqa: F401  (installs TorchRL's handler on import)

from quadrl.training.logger import route_torchrl_logging


@pytest.fixture
def torchrl_logger():
    lg = logging.getLogger("torchrl")
    saved = (list(lg.handlers), lg.propagate, lg.level)
    yield lg
    lg.handlers[:] = saved[0]
    lg.propagate, lg.level = saved[1], saved[2]


def test_torchrl_info_is_dropped_and_warnings_reach_the_run_logs(
    torchrl_logger, caplog, monkeypatch
):
    monkeypatch.delenv("RL_LOGGING_LEVEL", raising=False)
    # TorchRL's default state (an earlier in-process training run may have routed it already)
    if not torchrl_logger.handlers:
        torchrl_logger.addHandler(logging.StreamHandler())
    torchrl_logger.propagate = False
    route_torchrl_logging()
    torchrl_logger.info("Initialized LazyTensorStorage")
    torchrl_logger.warning("a real warning")
    assert not torchrl_logger.handlers  # its own stdout handler, which drew into the bar, is gone
    got = [r.getMessage() for r in caplog.records if r.name == "torchrl"]
    assert got == ["a real warning"]


def test_rl_logging_level_still_wins(torchrl_logger, caplog, monkeypatch):
    monkeypatch.setenv("RL_LOGGING_LEVEL", "INFO")
    torchrl_logger.setLevel(logging.INFO)
    route_torchrl_logging()
    with caplog.at_level(logging.INFO):
        torchrl_logger.info("asked for")
    assert [r.getMessage() for r in caplog.records if r.name == "torchrl"] == ["asked for"]
