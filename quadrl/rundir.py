"""A run dir: its layout (:class:`RunDir`, the one place its file names are spelled) and its
ownership: one run writes into a dir, and only after it holds the dir.

A run takes an exclusive ``flock`` on ``<dir>/.lock`` before it writes anything; the kernel
releases the lock when the process ends, however it ends, so a killed run never blocks its
own resume. While one process holds the lock, every other process that asks for the dir
gets :class:`~quadrl.errors.RunDirError` and writes nothing. What a holder may then do with
a dir that already holds a run (continue it, refuse) is the caller's decision, made from
:meth:`RunDir.existing`.
"""

from __future__ import annotations

import fcntl
import json
import logging
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

from quadrl.cli import one_line
from quadrl.errors import DivergenceError, RunDirError
from quadrl.results.io import RESULT_FILES

_FORMAT = "[%(asctime)s][%(name)s][%(levelname)s] - %(message)s"

PREEXISTING: set[Path] = set()
"""Run dirs that existed before Hydra created them (see :class:`RunDirProbe`): a failed
command never removes a dir the user made."""


class RunDir:
    """A run dir's layout, and the dir exclusively held.

    The layout (``docs/architecture.md``, Run-dir layout) is spelled here only: writers and
    readers (logger, checkpoint, run planner, sweep summary, evaluation, plotting, the
    studies) take the names and paths from this class. A training run dir
    (``scripts/train.py``) holds :attr:`CONFIG`, :attr:`OVERRIDES`, :attr:`CHECKPOINT`, the
    CSV scalars under :attr:`scalars`, :attr:`WANDB`, :attr:`STATUS`, :attr:`FAILED`,
    :attr:`LOCK`, :attr:`TRAIN_SUMMARY`, :attr:`EVAL_SUMMARY`, the end-of-training results
    under :attr:`EVAL` (``eval/<scenario>/<controller>/``, each an eval result dir),
    :attr:`RESPONSE_PLOT` and :attr:`VERSIONS`. An eval output dir (``scripts/eval.py``)
    holds :data:`quadrl.results.io.RESULT_FILES`, :attr:`CONFIG`, :attr:`STATUS`,
    :attr:`FAILED` and :attr:`LOCK`.

    Constructing one reads and writes nothing; :meth:`acquire` takes the dir.

    Args:
        path: the dir (created by :meth:`acquire` if missing).
        artefacts: names (relative to ``path``) whose presence means the dir holds a run:
            :attr:`TRAIN_ARTEFACTS`, :attr:`EVAL_ARTEFACTS` or none (only reading paths).
    """

    LOCK = ".lock"
    """the ``flock`` file, holding the holder's pid"""
    STATUS = "status.json"
    """``running`` / ``finished`` / ``failed`` / ``diverged`` and details (:func:`write_status`)"""
    FAILED = "FAILED"
    """the one-line reason of a failed run (:func:`record_failure`)"""
    CONFIG = "config.yaml"
    """the resolved config of the run (for training: what a resume and evaluation load)"""
    OVERRIDES = "overrides.yaml"
    """the command-line overrides of the training run"""
    CHECKPOINT = "checkpoint.pt"
    """the training state (:mod:`quadrl.checkpoint`)"""
    LOGS = "logs"
    """the CSV logger's dir; scalars in :attr:`scalars`"""
    CSV_EXPERIMENT = "train"
    """TorchRL ``CSVLogger``'s experiment name: ``logs/train/scalars/<name>.csv``"""
    WANDB = "wandb"
    """the wandb logger's dir"""
    TRAIN_SUMMARY = "train_summary.json"
    """written when training finished (frames, wall time, ...)"""
    EVAL_SUMMARY = "eval.json"
    """the end-of-training evaluation's combined summary"""
    EVAL = "eval"
    """the end-of-training evaluation's result dirs: ``eval/<scenario>/<controller>/``"""
    RESPONSE_PLOT = "attitude_response.png"
    """the end-of-training evaluation's figure"""
    VERSIONS = "versions"
    """``versions/iter<N>/``: a finished run's outputs kept when its budget is extended"""
    TRAIN_LOG = "train.log"
    """the training run's log records"""
    EVAL_LOG = "eval.log"
    """``scripts/eval.py``'s log records"""

    TRAIN_ARTEFACTS = (
        CONFIG,
        CHECKPOINT,
        LOGS,
        STATUS,
        TRAIN_SUMMARY,
        FAILED,
        EVAL_SUMMARY,
        EVAL,
        WANDB,
    )
    """What a training run writes; any of them in a dir means the dir holds a run."""
    FINISHED_OUTPUTS = (TRAIN_SUMMARY, EVAL_SUMMARY, EVAL, RESPONSE_PLOT)
    """Outputs of a finished training run that an extension of its budget would replace."""
    EVAL_ARTEFACTS = (*RESULT_FILES, CONFIG, STATUS, FAILED)
    """What ``scripts/eval.py`` writes into its output dir."""
    STRAY_PATTERNS = (f"{CHECKPOINT}.*.tmp", "*.json.tmp", f"{LOGS}/**/*.csv.tmp")
    """Temporary files a killed writer leaves behind (atomic writes rename them on success)."""

    def __init__(self, path: str | Path, artefacts: tuple[str, ...] = ()) -> None:
        self.path = Path(path)
        self.artefacts = artefacts
        self._fd: int | None = None
        self._log_handler: logging.Handler | None = None

    def acquire(self) -> RunDir:
        """Create the dir if needed, take its lock and remove stray temporary files.

        Raises:
            RunDirError: another process holds the dir.
            OSError: the dir cannot be created or written.
        """
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path / self.LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:  # name the dir, not the lock file inside it
            raise OSError(
                err.errno, f"cannot write the run dir ({err.strerror})", str(self.path)
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 64).decode(errors="replace").strip() or "unknown"
            os.close(fd)
            raise RunDirError(
                f"run dir {self.path} is in use by another run (pid {holder}): wait for it, "
                "or choose another hydra.run.dir"
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        for pattern in self.STRAY_PATTERNS:
            for stray in self.path.glob(pattern):
                stray.unlink(missing_ok=True)
        return self

    @property
    def held(self) -> bool:
        return self._fd is not None

    # ------------------------------------------------------------------ paths (no I/O)
    @property
    def config(self) -> Path:
        return self.path / self.CONFIG

    @property
    def overrides(self) -> Path:
        return self.path / self.OVERRIDES

    @property
    def checkpoint(self) -> Path:
        return self.path / self.CHECKPOINT

    @property
    def logs(self) -> Path:
        return self.path / self.LOGS

    @property
    def scalars(self) -> Path:
        """``logs/train/scalars``: one CSV per logged scalar."""
        return self.path / self.LOGS / self.CSV_EXPERIMENT / "scalars"

    def scalar_csv(self, name: str) -> Path:
        """``logs/train/scalars/<name>.csv``."""
        return self.scalars / f"{name}.csv"

    @property
    def status(self) -> Path:
        return self.path / self.STATUS

    @property
    def failed(self) -> Path:
        return self.path / self.FAILED

    @property
    def train_summary(self) -> Path:
        return self.path / self.TRAIN_SUMMARY

    @property
    def eval_summary(self) -> Path:
        return self.path / self.EVAL_SUMMARY

    def eval_dir(self, scenario: str, controller: str) -> Path:
        """``eval/<scenario>/<controller>/``: one end-of-training eval result dir."""
        return self.path / self.EVAL / scenario / controller

    @property
    def response_plot(self) -> Path:
        return self.path / self.RESPONSE_PLOT

    def version(self, iteration: int) -> Path:
        """``versions/iter<iteration>/``."""
        return self.path / self.VERSIONS / f"iter{iteration}"

    # ------------------------------------------------------------------ ownership

    def existing(self) -> list[str]:
        """The artefacts present, i.e. evidence that the dir already holds a run."""
        return [name for name in self.artefacts if (self.path / name).exists()]

    def attach_log(self, name: str) -> None:
        """Append the root logger's records to ``<dir>/<name>`` while the dir is held."""
        handler = logging.FileHandler(self.path / name)
        handler.setFormatter(logging.Formatter(_FORMAT))
        logging.getLogger().addHandler(handler)
        self._log_handler = handler

    def write_json(self, name: str, obj: Any) -> Path:
        """Write ``obj`` to ``<dir>/<name>`` atomically."""
        path = self.path / name
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(obj, indent=2, default=str) + "\n")
        os.replace(tmp, path)
        return path

    def release(self) -> None:
        if self._log_handler is not None:
            logging.getLogger().removeHandler(self._log_handler)
            self._log_handler.close()
            self._log_handler = None
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> RunDir:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def write_status(rd: RunDir, status: str, **fields: Any) -> None:
    """``status.json`` in a held dir: ``running``, ``finished``, ``failed`` or ``diverged``,
    with details (what a sweep summary reads, :mod:`quadrl.sweeps`)."""
    rd.write_json(
        RunDir.STATUS, {"status": status, "pid": os.getpid(), "time": time.time(), **fields}
    )


def record_failure(
    rd: RunDir, err: BaseException, overrides: list[str] | None, **fields: Any
) -> None:
    """``FAILED`` (the one-line reason) and ``status.json`` in a held dir."""
    status = "diverged" if isinstance(err, DivergenceError) else "failed"
    reason = one_line(err)
    rd.failed.write_text(reason + "\n")
    write_status(rd, status, reason=reason, overrides=list(overrides or []), **fields)


def remove_if_empty(path: str | Path, root: str | Path | None = None) -> None:
    """Remove ``path`` if it is an empty dir, then each empty parent inside ``root``
    (default: the working dir), so that a command that failed leaves no stray dirs
    (Hydra creates the run dir before the script can check anything)."""
    root = Path(root or Path.cwd()).resolve()
    p = Path(path).resolve()
    if p == root or p in PREEXISTING:
        return
    try:
        p.rmdir()
    except OSError:
        return
    p = p.parent
    while p != root and root in p.parents:
        try:
            p.rmdir()
        except OSError:
            return
        p = p.parent


@contextmanager
def removed_on_failure(path: str | Path) -> Iterator[None]:
    """Run the block; if it raises, :func:`remove_if_empty` ``path`` and re-raise (a
    command that failed before writing into the run dir Hydra made leaves no dir)."""
    try:
        yield
    except Exception:
        remove_if_empty(path)
        raise


class RunDirProbe(Callback):
    """Hydra callback (``hydra.callbacks`` in ``conf/*.yaml``): notes whether the run dir
    existed before Hydra creates it, so that :func:`remove_if_empty` leaves such a dir."""

    def on_run_start(self, config: Any, **kwargs: Any) -> None:
        from omegaconf import OmegaConf

        try:
            path = Path(str(OmegaConf.select(config, "hydra.run.dir"))).resolve()
        except Exception:  # an unresolvable dir: Hydra reports it right after this
            return
        if path.exists():
            PREEXISTING.add(path)
