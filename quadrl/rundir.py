"""Ownership of a run dir: one run writes into a dir, and only after it holds the dir.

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
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback

from quadrl.cli import one_line
from quadrl.errors import DivergenceError, RunDirError

LOCK_NAME = ".lock"
STATUS_NAME = "status.json"
FAILED_NAME = "FAILED"
STRAY_PATTERNS = ("checkpoint.pt.*.tmp", "*.json.tmp", "logs/**/*.csv.tmp")
"""Temporary files a killed writer leaves behind (atomic writes rename them on success)."""

_FORMAT = "[%(asctime)s][%(name)s][%(levelname)s] - %(message)s"

PREEXISTING: set[Path] = set()
"""Run dirs that existed before Hydra created them (see :class:`RunDirProbe`): a failed
command never removes a dir the user made."""


class RunDir:
    """An exclusively held run dir.

    Args:
        path: the dir (created if missing).
        artefacts: names (relative to ``path``) whose presence means the dir holds a run.
    """

    def __init__(self, path: str | Path, artefacts: tuple[str, ...]) -> None:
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
            fd = os.open(self.path / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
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
        for pattern in STRAY_PATTERNS:
            for stray in self.path.glob(pattern):
                stray.unlink(missing_ok=True)
        return self

    @property
    def held(self) -> bool:
        return self._fd is not None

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
        STATUS_NAME, {"status": status, "pid": os.getpid(), "time": time.time(), **fields}
    )


def record_failure(
    rd: RunDir, err: BaseException, overrides: list[str] | None, **fields: Any
) -> None:
    """``FAILED`` (the one-line reason) and ``status.json`` in a held dir."""
    status = "diverged" if isinstance(err, DivergenceError) else "failed"
    reason = one_line(err)
    (rd.path / FAILED_NAME).write_text(reason + "\n")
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
