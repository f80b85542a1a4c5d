"""Evaluation phase: every trained policy and every baseline on every scenario.

Layout under ``<study>/eval/``: ``<label>/seed<k>/<scenario>/`` for a policy (label = its
variant), ``<label>/<scenario>/`` for a baseline (``pd-param_i`` ... ``pid``), each with
the files of :meth:`quadrl.evaluation.EvalResult.save` (``trajectories.npz`` left out for
:data:`~quadrl.apps.reproduce.spec.NO_TRAJECTORIES`), and ``<label>/seeds/<scenario>/summary.json``
with the runs of all seeds of a policy in one summary (for the figures that average over
seeds). Controllers are evaluated in parallel, one torch thread per job.
"""

from __future__ import annotations

import logging
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadrl.apps.reproduce.spec import BASELINES, NO_TRAJECTORIES, StudySpec
from quadrl.apps.reproduce.sweep import RunRecord
from quadrl.config import EnvConfig, load_train_config
from quadrl.controllers.laws import get_preset
from quadrl.evaluation.controllers import PDBaseline, PIDBaseline, PolicyController
from quadrl.evaluation.rollout import evaluate
from quadrl.evaluation.scenarios import ScenarioConfig
from quadrl.policies import load_policy
from quadrl.results.io import (
    METRICS_FILE,
    PER_AXIS_METRICS,
    PER_RUN_METRICS,
    SUMMARY_FILE,
    read_summary,
    write_json,
    write_metrics_csv,
)
from quadrl.results.stats import aggregate

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvalTask:
    """One controller to evaluate on every scenario.

    Attributes:
        label: controller label (a variant or a baseline).
        out_dir: where its ``<scenario>/`` dirs go.
        seed: the policy's seed (None for a baseline).
        checkpoint: the policy's run dir (None for a baseline).
    """

    label: str
    out_dir: Path
    seed: int | None = None
    checkpoint: Path | None = None


def policy_dir(eval_dir: Path, label: str, seed: int) -> Path:
    return eval_dir / label / f"seed{seed}"


def seeds_dir(eval_dir: Path, label: str) -> Path:
    return eval_dir / label / "seeds"


def baseline_dir(eval_dir: Path, label: str) -> Path:
    return eval_dir / label


def _baseline(label: str) -> Any:
    if label == "pid":
        return PIDBaseline()
    preset = label.removeprefix("pd-")
    return PDBaseline(get_preset(preset), preset)


def run_task(
    task: EvalTask, scenarios: dict[str, ScenarioConfig], env_cfg: EnvConfig
) -> dict[str, Any]:
    """Evaluate one controller on every scenario and save the results.

    A policy runs on the airframe of its checkpoint, a baseline on ``env_cfg`` (the
    training runs' airframe). Errors are caught and returned, so one bad checkpoint does
    not stop the phase.

    Returns:
        ``{"label", "seed", "seconds", "error"}`` (error: None or the traceback's last line).
    """
    import torch

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    try:
        if task.checkpoint is not None:
            loaded = load_policy(task.checkpoint)
            controller: Any = PolicyController(loaded)
            env = loaded.config.env
        else:
            controller, env = _baseline(task.label), env_cfg
        for name, sc in scenarios.items():
            out = task.out_dir / name
            result = evaluate(controller, sc, env)
            if name in NO_TRAJECTORIES:
                write_json(out / SUMMARY_FILE, result.summary())
                write_metrics_csv(out / METRICS_FILE, result.records())
            else:
                result.save(out)
        error = None
    except Exception as err:  # recorded in the report; the phase goes on
        log.debug("%s", traceback.format_exc())
        error = f"{type(err).__name__}: {err}"
    return {
        "label": task.label,
        "seed": task.seed,
        "seconds": time.perf_counter() - t0,
        "error": error,
    }


def eval_tasks(spec: StudySpec, runs: list[RunRecord]) -> list[EvalTask]:
    """A task per finished run and per baseline."""
    tasks = [
        EvalTask(r.variant, policy_dir(spec.eval_dir, r.variant, r.seed), r.seed, r.path)
        for r in runs
        if r.ok
    ]
    tasks += [EvalTask(b, baseline_dir(spec.eval_dir, b)) for b in BASELINES]
    return tasks


def env_of_runs(runs: list[RunRecord]) -> EnvConfig:
    """The airframe the runs were trained on (the first finished run's ``env``)."""
    for r in runs:
        if r.ok:
            return load_train_config(r.path).env
    return EnvConfig()


def evaluate_all(spec: StudySpec, runs: list[RunRecord]) -> list[dict[str, Any]]:
    """Run every :func:`eval_tasks` task (``spec.jobs`` in parallel), then write the
    per-seed combined summaries. Returns the task outcomes."""
    tasks = eval_tasks(spec, runs)
    env_cfg = env_of_runs(runs)
    if spec.jobs > 1 and len(tasks) > 1:
        from joblib import Parallel, delayed

        outcomes = Parallel(n_jobs=spec.jobs, backend="loky")(
            delayed(run_task)(t, spec.scenarios, env_cfg) for t in tasks
        )
    else:
        outcomes = [run_task(t, spec.scenarios, env_cfg) for t in tasks]
    for o in outcomes:
        if o["error"]:
            log.error("evaluation of %s (seed %s) failed: %s", o["label"], o["seed"], o["error"])
    combine_seeds(spec, runs)
    return list(outcomes)


def combine_seeds(spec: StudySpec, runs: list[RunRecord]) -> None:
    """``<label>/seeds/<scenario>/summary.json``: the runs of every seed of a policy in one
    summary (each run record gains a ``"seed"``), its aggregate over all of them."""
    by_variant: dict[str, list[int]] = {}
    for r in runs:
        if r.ok:
            by_variant.setdefault(r.variant, []).append(r.seed)
    for label, seeds in by_variant.items():
        for name in spec.scenarios:
            parts = []
            for seed in sorted(seeds):
                path = policy_dir(spec.eval_dir, label, seed) / name / SUMMARY_FILE
                if path.is_file():
                    parts.append((seed, read_summary(path)))
            if not parts:
                continue
            combined = dict(parts[0][1])
            records: list[dict[str, Any]] = [
                dict(rec, seed=seed) for seed, s in parts for rec in s["runs"]
            ]
            for i, rec in enumerate(records):
                rec["run"] = i
            combined.update(runs=records, num_runs=len(records), seeds=[s for s, _ in parts])
            agg = {}
            for k in PER_AXIS_METRICS + PER_RUN_METRICS:
                agg[k] = aggregate([rec["metrics"][k] for rec in records], spec.level)
            agg["left_envelope"] = aggregate(
                [float(rec["left_envelope"]) for rec in records], spec.level
            )
            combined["aggregate"] = agg
            write_json(seeds_dir(spec.eval_dir, label) / name / SUMMARY_FILE, combined)
