"""The study, phase by phase (train, evaluate, analyse, figures, report), and its command
line (``scripts/reproduce.py``)."""

from __future__ import annotations

import datetime as dt
import json
import logging
import os
import shlex
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from quadrl.apps.reproduce.claims import evaluate_claims
from quadrl.apps.reproduce.cli import parse_args, study_spec
from quadrl.apps.reproduce.data import load_study
from quadrl.apps.reproduce.evaluate import evaluate_all
from quadrl.apps.reproduce.figures import make_figures
from quadrl.apps.reproduce.report import claims_text_table, write_report, write_summary
from quadrl.apps.reproduce.spec import StudySpec
from quadrl.apps.reproduce.sweep import (
    discover_runs,
    portable,
    run_sweeps,
    sweep_commands,
    train_jobs,
)
from quadrl.results.io import write_json
from quadrl.results.machine import machine_info
from quadrl.rundir import RunDir

log = logging.getLogger("quadrl.apps.reproduce")


class StudyError(RuntimeError):
    """The study cannot go on (nothing to evaluate, or a study already in the way)."""


def _spec_from_runs(spec: StudySpec, records: list[Any]) -> StudySpec:
    """With ``--skip-train``: the seeds, frames and iteration size a regime's runs were
    made with."""
    from omegaconf import OmegaConf

    ok = [r for r in records if r.ok]
    frames = max(int(json.loads(RunDir(r.path).train_summary.read_text())["frames"]) for r in ok)
    fpb = int(OmegaConf.load(RunDir(ok[0].path).config).collector.frames_per_batch)
    seeds = max(r.seed for r in ok) + 1
    return replace(spec, seeds=seeds, frames=frames, frames_per_batch=fpb)


def run_study(
    spec: StudySpec,
    skip_train: bool = False,
    command: str = "",
    max_train_s: float | None = None,
    train_only: bool = False,
    resume_train: bool = False,
) -> int:
    """Run every phase; returns the exit status (0: complete, 1: report written but some
    run, evaluation or figure failed).

    Training runs every regime's cells first (``spec.jobs`` at a time, no new run after
    ``max_train_s``); then each regime is evaluated, analysed and reported in
    ``<study>/<regime>/``, and ``<study>/REPORT.md`` sums the regimes up.

    Raises:
        StudyError: a new study would write into existing runs, or there is nothing to
            evaluate.
    """
    started = dt.datetime.now().astimezone()
    subs = spec.sub_specs()
    # refused before anything is written: a refused command leaves no empty study dir
    if skip_train:
        if not any(r.ok for sub in subs for r in discover_runs(sub.runs_dir)):
            raise StudyError(f"--skip-train: no finished runs under {spec.study_dir}")
    elif not resume_train and any(discover_runs(sub.runs_dir) for sub in subs):
        raise StudyError(
            f"{spec.study_dir} already holds runs: re-report them with --skip-train, or "
            "choose another --name (or remove that dir)"
        )
    spec.study_dir.mkdir(parents=True, exist_ok=True)
    meta_path = spec.study_dir / "study.json"
    prev = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    phases: dict[str, Any] = {}
    load_start = _load()
    sweeps: list[dict[str, Any]] = []
    t_all = time.perf_counter()
    if skip_train:
        earlier = prev.get("phases", {}).get("train")
        phases["train"] = (
            f"skipped (earlier: {earlier:.0f} s)" if isinstance(earlier, int | float) else "skipped"
        )
        sweeps = prev.get("sweeps", [])
        cmds = [portable(s["command"], spec.study_dir) for s in sweeps] or [
            portable(shlex.join(c), spec.study_dir) for c in sweep_commands(spec)
        ]
    else:
        t0 = time.perf_counter()
        outcomes = run_sweeps(spec, max_train_s=max_train_s, resume=resume_train)
        phases["train"] = time.perf_counter() - t0
        sweeps = [
            {
                "command": portable(o.command, spec.study_dir),
                "returncode": o.returncode,
                "log": portable(str(o.log), spec.study_dir),
                "wall_time_s": o.wall_time_s,
            }
            for o in outcomes
        ]
        cmds = [s["command"] for s in sweeps]
        # written now so that a later phase's failure leaves the training record for --skip-train
        _write_meta(meta_path, spec, phases, sweeps, command, started, [])
        if not any(r.ok for sub in subs for r in discover_runs(sub.runs_dir)):
            raise StudyError(f"no run finished; see the logs in {spec.study_dir / 'logs'}")
        if train_only:
            print(f"trained in {phases['train']:.0f} s; report with --skip-train")
            return 1 if any(s["returncode"] != 0 for s in sweeps) else 0
    load_after_train = _load()
    machine = machine_info(load=False)  # the load is reported per phase
    results = []
    problems = False
    all_eval: list[dict[str, Any]] = []
    for sub in subs:
        records = discover_runs(sub.runs_dir)
        if not any(r.ok for r in records):
            log.warning("regime %s: no finished run", sub.regime)
            continue
        if skip_train:
            sub = _spec_from_runs(sub, records)
        t0 = time.perf_counter()
        outcomes_eval = evaluate_all(sub, records)
        phases[f"evaluate ({sub.regime})"] = time.perf_counter() - t0
        eval_errors = [o for o in outcomes_eval if o["error"]]
        all_eval += outcomes_eval
        t0 = time.perf_counter()
        data = load_study(sub, records)
        claims = evaluate_claims(data, spec.jobs)
        phases[f"analyse ({sub.regime})"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        figures = make_figures(data)
        phases[f"figures ({sub.regime})"] = time.perf_counter() - t0
        meta = {
            "command": command,
            "sweep_commands": [c for c in cmds if f"regime={sub.regime} " in c + " "],
            "phases": phases,
            "machine": machine,
            "eval_errors": eval_errors,
            "started": started.isoformat(timespec="seconds"),
            "load_start": load_start,
            "load_after_train": load_after_train,
        }
        report = write_report(data, claims, figures, meta)
        results.append((data, claims))
        print(f"\n[{sub.regime}] report: {report}")
        print(claims_text_table(claims, quick=spec.quick))
        problems = problems or bool(data.failed or eval_errors or any(f.error for f in figures))
    phases["total (report writing excluded)"] = time.perf_counter() - t_all
    if skip_train and isinstance(prev.get("phases", {}).get("train"), int | float):
        phases["total with the earlier training"] = (
            phases["total (report writing excluded)"] + prev["phases"]["train"]
        )
    if not results:
        raise StudyError(f"no regime of {spec.study_dir} has a finished run")
    summary = write_summary(
        spec,
        results,
        {
            "command": command,
            "phases": phases,
            "machine": machine,
            "started": started.isoformat(timespec="seconds"),
            "load_start": load_start,
            "load_after_train": load_after_train,
            "max_train_s": max_train_s,
            "runs_not_started": _not_started(spec, sweeps) if not skip_train else None,
        },
    )
    _write_meta(meta_path, spec, phases, sweeps, command, started, all_eval)
    print(f"\nreport: {summary}")
    for k, v in phases.items():
        print(f"  {k}: {v:.1f} s" if isinstance(v, float) else f"  {k}: {v}")
    if not skip_train:
        problems = problems or any(s["returncode"] != 0 for s in sweeps)
    return 1 if problems else 0


def _not_started(spec: StudySpec, sweeps: list[dict[str, Any]]) -> int:
    return len(train_jobs(spec)) - len(sweeps)


def _load() -> str:
    try:
        return f"{os.getloadavg()[0]:.2f}"
    except OSError:
        return "n/a"


def _write_meta(
    path: Path,
    spec: StudySpec,
    phases: dict[str, Any],
    sweeps: list[dict[str, Any]],
    command: str,
    started: dt.datetime,
    eval_tasks: list[dict[str, Any]],
) -> None:
    prev = json.loads(path.read_text()) if path.is_file() else {}
    if isinstance(phases.get("train"), str) and "phases" in prev:
        phases = dict(phases, train=prev["phases"].get("train", phases["train"]))
    write_json(
        path,
        {
            "spec": {
                "name": spec.name,
                "seeds": spec.seeds,
                "regimes": {
                    sub.regime: {
                        "frames": sub.run_frames,
                        "frames_per_batch": sub.frames_per_batch,
                        "iterations": sub.iterations,
                        "train_overrides": list(sub.train_overrides),
                    }
                    for sub in spec.sub_specs()
                },
                "variants": list(spec.variants),
                "jobs": spec.jobs,
                "quick": spec.quick,
            },
            "command": portable(command, spec.study_dir),
            "started": started.isoformat(timespec="seconds"),
            "finished": dt.datetime.now().astimezone().isoformat(timespec="seconds"),
            "phases": phases,
            "sweeps": sweeps,
            "eval_tasks": eval_tasks,
        },
    )


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        spec = study_spec(args)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=logging.INFO, format="[%(asctime)s][%(name)s][%(levelname)s] %(message)s"
    )
    given = sys.argv[1:] if argv is None else argv
    command = shlex.join(["python", "scripts/reproduce.py", *given])
    try:
        return run_study(
            spec,
            args.skip_train,
            command,
            args.max_train_s,
            args.train_only,
            args.resume_train,
        )
    except StudyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
