"""Training sweep jobs: :func:`run_job` runs one job of ``scripts/train.py -m`` on its own.

The isolation and the sweep summary are shared with evaluation sweeps
(:mod:`quadrl.sweeps`); this module adds what is particular to training: the run's
artefacts (the summary's columns are set in ``conf/config.yaml``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from quadrl.rundir import RunDir, removed_on_failure
from quadrl.sweeps import run_isolated
from quadrl.training.run import EndOfTraining, run


def run_job(
    cfg: DictConfig,
    run_dir: Path,
    overrides: list[str],
    isolate: bool = True,
    evaluate: EndOfTraining | None = None,
) -> dict[str, Any] | None:
    """:func:`~quadrl.training.run.run` one job.

    Args:
        cfg: the job's composed config.
        run_dir: the job's Hydra dir.
        overrides: the job's overrides.
        isolate: a sweep job: record any failure in ``run_dir`` and return None instead of
            raising (:func:`~quadrl.sweeps.run_isolated`). Otherwise the error propagates,
            and ``run_dir`` is removed if the command failed before writing anything into it.
        evaluate: the end-of-training evaluation (:func:`~quadrl.training.run.run`).
    """
    if isolate:
        return run_isolated(
            lambda: run(cfg, run_dir, overrides, evaluate),
            run_dir,
            overrides,
            RunDir.TRAIN_ARTEFACTS,
        )
    with removed_on_failure(run_dir):
        return run(cfg, run_dir, overrides, evaluate)
