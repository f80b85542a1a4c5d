"""Run loggers: CSV always, wandb (offline by default) on request."""

from __future__ import annotations

import csv
import logging
import os
import uuid
from pathlib import Path
from typing import Any

from torchrl.record.loggers import CSVLogger, Logger, WandbLogger

from quadrl.config import LoggerConfig

CSV_EXP_NAME = "train"


def route_torchrl_logging() -> None:
    """Send TorchRL's log records through the standard logging tree (the run's handlers,
    Hydra's ``train.log``) instead of its own coloured stdout handler, which prints into
    the progress bar; its INFO chatter ("Initialized LazyTensorStorage ...") is dropped
    unless ``RL_LOGGING_LEVEL`` asks for it."""
    lg = logging.getLogger("torchrl")
    for handler in list(lg.handlers):
        lg.removeHandler(handler)
    lg.propagate = True
    if "RL_LOGGING_LEVEL" not in os.environ:
        lg.setLevel(logging.WARNING)


def csv_dir(run_dir: str | Path) -> Path:
    """Where a run's CSV scalars live: ``<run_dir>/logs/train/scalars/<name>.csv``."""
    return Path(run_dir) / "logs" / CSV_EXP_NAME / "scalars"


def truncate_csv(run_dir: str | Path, max_step: int) -> None:
    """Drop CSV rows logged after ``max_step`` (a killed run may have logged past its last
    checkpoint; the resumed run logs those steps again)."""
    folder = csv_dir(run_dir)
    if not folder.is_dir():
        return
    for f in folder.glob("*.csv"):
        with f.open() as fh:
            rows = [r for r in csv.reader(fh) if r and float(r[0]) <= max_step]
        tmp = f.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as fh:
            csv.writer(fh).writerows(rows)
        os.replace(tmp, f)


class RunLogger:
    """Fans scalars out to a CSV logger and, optionally, an offline wandb run."""

    def __init__(
        self,
        cfg: LoggerConfig,
        run_dir: str | Path,
        run_name: str,
        config: dict[str, Any],
        wandb_id: str | None = None,
    ) -> None:
        self.loggers: list[Logger] = [CSVLogger(CSV_EXP_NAME, log_dir=str(Path(run_dir) / "logs"))]
        self.wandb_id: str | None = None
        if cfg.backend == "wandb":
            mode = cfg.mode
            if os.environ.get("WANDB_MODE") == "disabled":
                mode = "disabled"  # tests and CI: never touch wandb's files or network
            import wandb

            wandb_id = wandb_id or uuid.uuid4().hex[:8]
            self.loggers.append(
                WandbLogger(
                    run_name,
                    save_dir=str(run_dir),
                    id=wandb_id,
                    project=cfg.project,
                    mode=mode,
                    config=config,
                    log_env_packages=False,
                    settings=wandb.Settings(silent=True, console="off"),
                )
            )
            self.wandb_id = wandb_id

    def log(self, scalars: dict[str, float], step: int) -> None:
        for logger in self.loggers:
            for name, value in scalars.items():
                logger.log_scalar(name, float(value), step=step)

    def close(self) -> None:
        for logger in self.loggers:
            if isinstance(logger, WandbLogger):
                logger.experiment.finish()
