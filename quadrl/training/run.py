"""One training job from a composed Hydra config: validate, train, evaluate, report."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from quadrl.config import ConfigError, TrainConfig, to_train_config
from quadrl.training.checkpoint import load_checkpoint, load_policy, resolve_checkpoint
from quadrl.training.loop import TrainResult, resolve_device, train

log = logging.getLogger(__name__)


# Keys a resumed run may change; everything else comes from the checkpoint's config.
RESUME_OVERRIDABLE = (
    "resume",
    "progress",
    "device",
    "torch_threads",
    "compile",
    "collector.total_frames",
    "eval.enabled",
    "eval.plot",
    "checkpoint.every_iters",
)


def prepare(
    cfg: DictConfig, overrides: list[str] | None = None
) -> tuple[TrainConfig, dict[str, Any], Path | None]:
    """Validate everything that can be checked before any work starts.

    With ``resume=PATH`` the run continues with the checkpoint's config (and in its run dir);
    only :data:`RESUME_OVERRIDABLE` keys may be given alongside.

    Returns:
        The typed config, the same as plain containers, and the run dir to resume in (or None).
    """
    typed = to_train_config(cfg)
    resolve_device(typed.device)
    resume_dir = None
    if typed.resume is not None:
        ckpt = resolve_checkpoint(typed.resume)
        bad = [o for o in overrides or [] if o.split("=")[0].lstrip("+~") not in RESUME_OVERRIDABLE]
        if bad:
            raise ConfigError(
                f"resume={typed.resume!r} continues with the checkpoint's config; these "
                f"overrides would change it: {bad}. Only {list(RESUME_OVERRIDABLE)} may be given."
            )
        saved = OmegaConf.create(load_checkpoint(ckpt)["config"])
        for key in {o.split("=")[0].lstrip("+~") for o in overrides or []}:
            OmegaConf.update(saved, key, OmegaConf.select(cfg, key), force_add=True)
        OmegaConf.update(saved, "resume", str(ckpt))
        cfg = OmegaConf.merge(OmegaConf.structured(TrainConfig), saved)  # type: ignore[assignment]
        typed = to_train_config(cfg)
        resume_dir = ckpt.parent
    container = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(container, dict)
    return typed, {str(k): v for k, v in container.items()}, resume_dir


def run(cfg: DictConfig, run_dir: str | Path, overrides: list[str] | None = None) -> dict[str, Any]:
    """Train ``cfg`` into ``run_dir`` and, if enabled, evaluate it; returns a summary.

    Args:
        cfg: the composed config.
        run_dir: output dir (ignored when resuming: the checkpoint's run dir is used).
        overrides: the command-line overrides, checked against what a resume may change.
    """
    typed, container, resume_dir = prepare(cfg, overrides)
    run_dir = Path(resume_dir or run_dir)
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
