"""One training job from a composed Hydra config: validate, train, evaluate, report."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from quadrl.config import TrainConfig, to_train_config
from quadrl.training.checkpoint import load_policy
from quadrl.training.loop import TrainResult, resolve_device, train

log = logging.getLogger(__name__)


def prepare(cfg: DictConfig) -> tuple[TrainConfig, dict[str, Any]]:
    """Validate everything that can be checked before any work starts."""
    typed = to_train_config(cfg)
    resolve_device(typed.device)
    if typed.resume is not None:
        from quadrl.training.checkpoint import resolve_checkpoint

        resolve_checkpoint(typed.resume)
    container = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(container, dict)
    return typed, container


def run(cfg: DictConfig, run_dir: str | Path) -> dict[str, Any]:
    """Train ``cfg`` into ``run_dir`` and, if enabled, evaluate it; returns a summary."""
    typed, container = prepare(cfg)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(container)))
    log.info("training %s (seed %d) into %s", typed.variant, typed.seed, run_dir)
    result: TrainResult = train(typed, run_dir, container)
    summary: dict[str, Any] = {
        "variant": typed.variant,
        "seed": typed.seed,
        "frames": result.frames,
        "iterations": result.iterations,
        "wall_time_s": result.wall_time_s,
        "fps": result.history[-1]["fps"] if result.history else None,
        "final_return_mean": _last(result.history, "return_mean"),
        "checkpoint": str(result.checkpoint),
    }
    if typed.eval.enabled:
        from quadrl.evaluation import end_of_training

        summary["evaluation"] = end_of_training(load_policy(result.checkpoint), run_dir)
    (run_dir / "train_summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return summary


def _last(history: list[dict[str, float]], key: str) -> float | None:
    for row in reversed(history):
        if key in row:
            return row[key]
    return None
