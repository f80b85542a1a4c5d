"""PPO-DWC through TorchRL's PPOTrainer reaches the training benchmark's threshold
(``benchmarks/threshold.py``, slow)."""

from __future__ import annotations

import sys

import pytest

from quadrl.integrations.torchrl_trainer import make_ppo_trainer
from quadrl.policies import deterministic_policy

from .conftest import ROOT


@pytest.mark.slow
def test_ppo_dwc_through_ppotrainer_reaches_the_benchmark_threshold(train_cfg):
    sys.path.insert(0, str(ROOT))
    try:
        from benchmarks import runs, threshold
    finally:
        sys.path.remove(str(ROOT))
    # the benchmark's settings: conf defaults, learning-rate decay over its SCHEDULE,
    # rounded up to whole iterations as benchmarks.runs.compose_cfg does (the schema
    # refuses a budget that is not a multiple of the batch)
    fpb = 32768
    cfg, _ = train_cfg(
        "algo=ppo_dwc",
        "env.num_envs=1024",
        f"collector.frames_per_batch={fpb}",
        f"collector.total_frames={-(-runs.SCHEDULE // fpb) * fpb}",
        "checkpoint.every_iters=1000000",
    )
    evaluator = threshold.Evaluator(cfg)
    trainer = make_ppo_trainer(cfg)
    cap = 3_000_000  # the benchmark's five seeds reach it by 0.85 M frames (docs/benchmarks.md)
    result: dict = {}

    def check() -> None:
        metrics = evaluator(deterministic_policy(trainer.loss_module.actor_network))
        if threshold.base_pass(metrics):
            result["frames"] = trainer.collected_frames
            trainer.request_stop("threshold reached")
        elif trainer.collected_frames >= cap:
            result["last"] = metrics
            trainer.request_stop("cap")

    trainer.register_op("post_steps", check)
    trainer.train()
    assert "frames" in result, result.get("last")
