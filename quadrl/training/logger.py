"""Run loggers: CSV always, wandb (offline by default) on request."""

from __future__ import annotations

import logging
import os
import uuid
from pathlib import Path
from typing import Any

from torchrl.record.loggers import CSVLogger, Logger, WandbLogger

from quadrl.config import LoggerConfig
from quadrl.errors import DataError
from quadrl.rundir import RunDir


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


def read_csv_rows(path: Path) -> list[tuple[float, float]]:
    """The ``(step, value)`` rows of one CSV scalar file.

    A last line without its newline is a write torn by a kill and is dropped (the resumed
    run logs that step again); any other line that is not ``step,value`` raises
    :class:`~quadrl.errors.DataError` naming the file and line.
    """
    lines = path.read_text().split("\n")
    lines = lines[:-1]  # "" after the final newline, or the torn last line
    rows = []
    for number, line in enumerate(lines, 1):
        if not line:
            continue
        parts = line.split(",")
        try:
            if len(parts) != 2:
                raise ValueError
            rows.append((float(parts[0]), float(parts[1])))
        except ValueError:
            raise DataError(
                f"{path} line {number} is not 'step,value': {line[:60]!r}; "
                "repair or delete that line"
            ) from None
    return rows


def truncate_csv(run_dir: str | Path, max_step: int) -> None:
    """Drop CSV rows logged after ``max_step`` (a killed run may have logged past its last
    checkpoint; the resumed run logs those steps again)."""
    folder = RunDir(run_dir).scalars
    if not folder.is_dir():
        return
    for f in folder.glob("*.csv"):
        kept = [line for line in f.read_text().split("\n")[:-1] if line]
        steps = [step for step, _ in read_csv_rows(f)]
        kept = [line for line, step in zip(kept, steps, strict=True) if step <= max_step]
        tmp = f.with_suffix(".csv.tmp")
        tmp.write_text("".join(line + "\n" for line in kept))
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
        layout = RunDir(run_dir)  # CSV scalars land in layout.scalars
        self.loggers: list[Logger] = [CSVLogger(RunDir.CSV_EXPERIMENT, log_dir=str(layout.logs))]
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
