"""Sweep jobs that fail on their own, and the sweep's summary.

Each job of ``scripts/train.py -m`` is validated and run on its own (:func:`run_job`): a job
that fails records ``FAILED`` (its one-line reason) and ``status.json`` in its own dir and
the sweep goes on. When the sweep ends, :class:`SweepSummary` (a Hydra callback, see
``conf/config.yaml``) writes ``summary.csv`` and ``summary.md`` in the sweep dir, one row
per job, and makes the sweep exit with the number of jobs that did not finish.
"""

from __future__ import annotations

import csv
import json
import logging
import sys
import traceback
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from quadrl.cli import MAX_EXIT, debug_enabled, exit_code, one_line
from quadrl.errors import RunDirError
from quadrl.rundir import RunDir, remove_if_empty
from quadrl.training.run import FAILED_NAME, RUN_ARTEFACTS, STATUS_NAME, record_failure, run

log = logging.getLogger(__name__)

OK_STATUSES = ("finished", "skipped")
SUMMARY_COLUMNS = (
    "job",
    "status",
    "overrides",
    "variant",
    "seed",
    "frames",
    "final_return_mean",
    "final_crash_fraction",
    "wall_time_s",
    "reason",
)


def run_job(
    cfg: DictConfig, run_dir: Path, overrides: list[str], isolate: bool = True
) -> dict[str, Any] | None:
    """:func:`~quadrl.training.run.run` one job.

    Args:
        cfg: the job's composed config.
        run_dir: the job's Hydra dir.
        overrides: the job's overrides.
        isolate: a sweep job: record any failure in ``run_dir`` and return None instead of
            raising. Otherwise the error propagates, and ``run_dir`` is removed if the
            command failed before writing anything into it.
    """
    try:
        return run(cfg, run_dir, overrides)
    except Exception as err:
        if not isolate:
            remove_if_empty(run_dir)
            raise
        _record_job_failure(run_dir, err, overrides)
        return None


def _record_job_failure(run_dir: Path, err: Exception, overrides: list[str]) -> None:
    expected = exit_code(err) is not None
    reason = one_line(err)
    log.error("job failed: %s", reason)
    if not expected or debug_enabled():
        log.error("%s", "".join(traceback.format_exception(err)).rstrip())
    status = _read_status(run_dir)
    if status is not None and status.get("status") in ("failed", "diverged"):
        return  # recorded by the run itself, in the dir it held
    if isinstance(err, RunDirError):
        return  # the dir belongs to another run: touch nothing
    rd = RunDir(run_dir, RUN_ARTEFACTS)
    try:
        rd.acquire()
    except (RunDirError, OSError):
        return
    try:
        if not rd.existing():
            record_failure(rd, err, overrides)
            if not expected:
                (run_dir / FAILED_NAME).write_text(
                    reason + "\n\n" + "".join(traceback.format_exception(err))
                )
    finally:
        rd.release()


def _read_status(job_dir: Path) -> dict[str, Any] | None:
    try:
        data = json.loads((job_dir / STATUS_NAME).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _job_key(path: Path) -> tuple[int, str]:
    head = path.name.split("_", 1)[0]
    return (int(head) if head.isdigit() else 1 << 30, path.name)


def collect_jobs(sweep_dir: str | Path) -> list[dict[str, Any]]:
    """One row per job dir of a sweep (``SUMMARY_COLUMNS``), in job order."""
    rows = []
    dirs = [d for d in Path(sweep_dir).iterdir() if d.is_dir() and not d.name.startswith(".")]
    for d in sorted(dirs, key=_job_key):
        status = _read_status(d)
        if status is None:
            failed = d / FAILED_NAME
            reason = failed.read_text().strip().splitlines()[0] if failed.is_file() else ""
            status = {"status": "failed" if reason else "unknown", "reason": reason}
        elif status.get("status") == "running":
            status = {**status, "status": "interrupted", "reason": "the job stopped while running"}
        row = {k: status.get(k, "") for k in SUMMARY_COLUMNS}
        row["job"] = d.name
        row["overrides"] = " ".join(status.get("overrides", []) or [])
        rows.append(row)
    return rows


def write_summary(sweep_dir: str | Path) -> tuple[list[dict[str, Any]], int]:
    """Write ``summary.csv`` and ``summary.md`` into the sweep dir.

    Returns:
        The rows, and the number of jobs that did not finish (failed, diverged,
        interrupted, unknown).
    """
    sweep_dir = Path(sweep_dir)
    rows = collect_jobs(sweep_dir)
    with (sweep_dir / "summary.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=SUMMARY_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    lines = ["| " + " | ".join(SUMMARY_COLUMNS) + " |", "|" + "---|" * len(SUMMARY_COLUMNS)]
    for row in rows:
        cells = [_cell(row[k]) for k in SUMMARY_COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    bad = sum(row["status"] not in OK_STATUSES for row in rows)
    head = f"# Sweep {sweep_dir.name}: {len(rows) - bad} of {len(rows)} jobs finished or skipped\n"
    (sweep_dir / "summary.md").write_text(head + "\n" + "\n".join(lines) + "\n")
    return rows, bad


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value).replace("|", "\\|")


class SweepSummary(Callback):
    """Hydra callback: the sweep summary, and the exit status counting failed jobs."""

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(OmegaConf.select(config, "hydra.sweep.dir")))
        if not sweep_dir.is_dir():
            return
        rows, bad = write_summary(sweep_dir)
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
