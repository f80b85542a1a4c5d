"""The training checkpoint file: atomic writes, reading with one-line errors, its layout
version and its stored config. What a checkpoint holds is
:class:`quadrl.training.state.TrainState`'s payload (``docs/architecture.md``, Checkpoint
layout); a trained policy is built from it by :func:`quadrl.policies.load_policy`."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from quadrl.config import TrainConfig, load_train_config
from quadrl.errors import CheckpointError, CheckpointNotFoundError
from quadrl.rundir import RunDir

CHECKPOINT_FORMAT = 2
"""Layout version of the training checkpoints this quadrl writes (the ``"format"`` entry;
none in format 1, before :class:`~quadrl.training.state.TrainState`). Formats 1 and 2 are
read; a newer one is refused with a one-line error."""


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` to ``path`` atomically: a crash leaves the old file or the new one,
    never a partial file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(payload, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file, or a run dir holding ``checkpoint.pt``; clear error if missing."""
    p = Path(path).expanduser()
    if p.is_dir():
        p = RunDir(p).checkpoint
    if not p.is_file():
        raise CheckpointNotFoundError(
            f"checkpoint not found: {path!s} (expected a file or a run dir "
            f"containing {RunDir.CHECKPOINT})"
        )
    return p


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a training checkpoint (file or run dir).

    Raises:
        CheckpointError: missing, truncated, unreadable or not a quadrl checkpoint (one line).
    """
    p = resolve_checkpoint(path)
    try:
        payload = torch.load(p, map_location=map_location, weights_only=False)
    except Exception as err:
        detail = " ".join(str(err).split())[:200]
        raise CheckpointError(
            f"checkpoint {p} could not be read (truncated or not a torch file?): {detail}"
        ) from None
    needed = ("config", "loss")
    if not isinstance(payload, dict) or any(k not in payload for k in needed):
        raise CheckpointError(f"{p} is not a quadrl training checkpoint")
    check_format(payload, p)
    return payload


def check_format(payload: dict[str, Any], source: str | Path) -> int:
    """The payload's layout version; a version this quadrl cannot read raises.

    Raises:
        CheckpointError: ``"format"`` is not an int from 1 to :data:`CHECKPOINT_FORMAT`.
    """
    fmt = payload.get("format", 1)
    if isinstance(fmt, bool) or not isinstance(fmt, int) or not 1 <= fmt <= CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"checkpoint {source} has format {fmt!r}; this quadrl reads formats 1 to "
            f"{CHECKPOINT_FORMAT} (written by a newer quadrl?)"
        )
    return fmt


def config_from_checkpoint(payload: dict[str, Any]) -> TrainConfig:
    """The run's typed config; a config this version cannot load raises CheckpointError."""
    try:
        return load_train_config(dict(payload["config"]))
    except Exception as err:
        detail = " ".join(str(err).split())[:300]
        raise CheckpointError(f"the checkpoint's config cannot be loaded: {detail}") from None
