"""Sweep jobs that fail on their own, and the sweep's summary (training and evaluation).

Each job of a ``-m`` sweep (``scripts/train.py``, ``scripts/eval.py``) runs under
:func:`run_isolated`: a job that fails records ``FAILED`` (its one-line reason) and
``status.json`` in its own dir and the sweep goes on (a job refused a dir that holds another
run records that under :data:`REFUSED` instead). When the sweep ends,
:class:`SweepSummary` (a Hydra callback, see ``conf/config.yaml`` and ``conf/eval.yaml``)
writes ``summary.csv`` and ``summary.md`` in the sweep dir, one row per job, and makes the
sweep exit with the number of jobs that did not finish.
"""

from __future__ import annotations

import csv
import json
import logging
import shutil
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from quadrl.cli import MAX_EXIT, debug_enabled, exit_code, on_failure, one_line
from quadrl.errors import RunDirError
from quadrl.rundir import RunDir, record_failure

log = logging.getLogger(__name__)
T = TypeVar("T")

OK_STATUSES = ("finished", "skipped")
REFUSED = ".refused"
"""``<sweep dir>/.refused/<job dir name>``: a job of this sweep whose dir holds another run
(or is in use by one) records its refusal here, since it may not write into that dir; the
sweep's start clears it (:class:`SweepSummary`)."""
HEAD_COLUMNS = ("job", "status", "overrides")
TAIL_COLUMNS = ("reason",)


def run_isolated(
    job: Callable[[], T], job_dir: Path, overrides: list[str], artefacts: tuple[str, ...]
) -> T | None:
    """Run one sweep job; a failure is recorded in ``job_dir`` and None returned.

    Args:
        job: the job's work; it records its own ``status.json`` when it holds the dir.
        job_dir: the job's dir.
        overrides: the job's overrides (recorded with a failure).
        artefacts: what the job writes: a dir holding any of them is not touched (it holds a
            run of its own, or the job recorded its failure itself).
    """
    try:
        return job()
    except Exception as err:
        _record_job_failure(job_dir, err, overrides, artefacts)
        return None


def _record_job_failure(
    job_dir: Path, err: Exception, overrides: list[str], artefacts: tuple[str, ...]
) -> None:
    expected = exit_code(err) is not None
    reason = one_line(err)
    log.error("job failed: %s", reason)
    if not expected or debug_enabled():
        log.error("%s", "".join(traceback.format_exception(err)).rstrip())
    status = read_status(job_dir)
    if status is not None and status.get("status") in ("failed", "diverged"):
        return  # recorded by the job itself, in the dir it held
    if isinstance(err, RunDirError):  # the dir belongs to another run: touch nothing in it
        _record_refusal(job_dir, reason, overrides)
        return
    rd = RunDir(job_dir, artefacts)
    try:
        rd.acquire()
    except (RunDirError, OSError):
        return
    try:
        if not rd.existing():
            record_failure(rd, err, overrides)
            if not expected:
                rd.failed.write_text(reason + "\n\n" + "".join(traceback.format_exception(err)))
    finally:
        rd.release()


def _record_refusal(job_dir: Path, reason: str, overrides: list[str]) -> None:
    """Note in the sweep dir that this sweep's job at ``job_dir`` was refused, so that the
    summary does not report the other run's status as this job's."""
    record = {"status": "refused", "reason": reason, "overrides": list(overrides)}
    try:
        folder = job_dir.parent / REFUSED
        folder.mkdir(exist_ok=True)
        (folder / job_dir.name).write_text(json.dumps(record) + "\n")
    except OSError:
        log.error("could not record the refusal of %s in its sweep dir", job_dir)


def read_status(job_dir: Path) -> dict[str, Any] | None:
    """A job dir's ``status.json``, None if absent or unreadable."""
    return _read_json(RunDir(job_dir).status)


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _job_key(path: Path) -> tuple[int, str]:
    head = path.name.split("_", 1)[0]
    return (int(head) if head.isdigit() else 1 << 30, path.name)


def summary_columns(columns: Sequence[str] = ()) -> tuple[str, ...]:
    """The summary's columns: job, status, overrides, then ``columns``, then the reason."""
    return (*HEAD_COLUMNS, *columns, *TAIL_COLUMNS)


def collect_jobs(sweep_dir: str | Path, columns: Sequence[str] = ()) -> list[dict[str, Any]]:
    """One row per job dir of a sweep (:func:`summary_columns`), in job order."""
    rows = []
    dirs = [d for d in Path(sweep_dir).iterdir() if d.is_dir() and not d.name.startswith(".")]
    for d in sorted(dirs, key=_job_key):
        status = _read_json(Path(sweep_dir) / REFUSED / d.name) or read_status(d)
        if status is None:
            failed = RunDir(d).failed
            reason = failed.read_text().strip().splitlines()[0] if failed.is_file() else ""
            status = {"status": "failed" if reason else "unknown", "reason": reason}
        elif status.get("status") == "running":
            status = {**status, "status": "interrupted", "reason": "the job stopped while running"}
        row = {k: status.get(k, "") for k in summary_columns(columns)}
        row["job"] = d.name
        row["overrides"] = " ".join(status.get("overrides", []) or [])
        rows.append(row)
    return rows


def write_summary(
    sweep_dir: str | Path, columns: Sequence[str] = ()
) -> tuple[list[dict[str, Any]], int]:
    """Write ``summary.csv`` and ``summary.md`` into the sweep dir.

    Args:
        sweep_dir: the sweep dir (one subdir per job).
        columns: the ``status.json`` fields shown between the overrides and the reason.

    Returns:
        The rows, and the number of jobs that did not finish (failed, diverged,
        interrupted, unknown).
    """
    sweep_dir = Path(sweep_dir)
    names = summary_columns(columns)
    rows = collect_jobs(sweep_dir, columns)
    with (sweep_dir / "summary.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=names)
        writer.writeheader()
        writer.writerows(rows)
    lines = ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]
    for row in rows:
        lines.append("| " + " | ".join(_cell(row[k]) for k in names) + " |")
    bad = sum(row["status"] not in OK_STATUSES for row in rows)
    head = f"# Sweep {sweep_dir.name}: {len(rows) - bad} of {len(rows)} jobs finished or skipped\n"
    (sweep_dir / "summary.md").write_text(head + "\n" + "\n".join(lines) + "\n")
    return rows, bad


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value).replace("|", "\\|")


class SweepSummary(Callback):
    """Hydra callback: the sweep summary, and the exit status counting failed jobs.

    Args:
        columns: the ``status.json`` fields of a job shown in the summary (from the conf's
            ``hydra.callbacks.sweep_summary.columns``).
    """

    def __init__(self, columns: Sequence[str] = ()) -> None:
        self.columns = tuple(str(c) for c in columns)

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(OmegaConf.select(config, "hydra.sweep.dir"))).absolute()
        shutil.rmtree(sweep_dir / REFUSED, ignore_errors=True)  # a previous sweep's refusals
        if not sweep_dir.exists():
            # Hydra writes multirun.yaml there before it composes the jobs: a sweep that
            # fails there (a bad override) must not leave that dir, or its new parents, behind
            top = sweep_dir
            while not top.parent.exists():
                top = top.parent
            on_failure(lambda: _remove_unused_sweep_dir(sweep_dir, top))

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(OmegaConf.select(config, "hydra.sweep.dir")))
        if not sweep_dir.is_dir():
            return
        rows, bad = write_summary(sweep_dir, self.columns)
        log.info(
            "sweep summary: %s (%d of %d jobs ok)",
            sweep_dir / "summary.md",
            len(rows) - bad,
            len(rows),
        )
        if bad:
            log.error(
                "%d of %d jobs did not finish: see %s", bad, len(rows), sweep_dir / "summary.md"
            )
            sys.exit(min(bad, MAX_EXIT))


def _remove_unused_sweep_dir(sweep_dir: Path, top: Path) -> None:
    """Remove ``sweep_dir`` if it holds nothing but ``multirun.yaml``, then its empty
    parents up to ``top`` (the highest one that did not exist before the sweep)."""
    try:
        names = {p.name for p in sweep_dir.iterdir()}
    except OSError:
        return
    if not names <= {"multirun.yaml"}:
        return
    shutil.rmtree(sweep_dir, ignore_errors=True)
    p = sweep_dir
    while p != top:
        p = p.parent
        try:
            p.rmdir()
        except OSError:
            return
