"""Train and evaluate phases of the robustness study. Both resume: a finished run or
evaluation (its ``DONE`` marker) is skipped, so a crash never loses finished work."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadrl.apps.robust.spec import BASELINES, VARIANTS, RobustSpec, scenarios
from quadrl.controllers.laws import get_preset
from quadrl.evaluation.controllers import PDBaseline, PIDBaseline, PolicyController
from quadrl.evaluation.rollout import evaluate
from quadrl.policies import load_policy
from quadrl.rundir import RunDir

log = logging.getLogger(__name__)
ROOT = Path(__file__).resolve().parents[3]


@dataclass
class Run:
    """One training run: ``variant`` (study label), ``seed``, its dir and outcome."""

    variant: str
    seed: int
    path: Path
    ok: bool
    info: dict[str, Any]


def train_command(spec: RobustSpec, variant: str, seed: int, run_dir: Path) -> list[str]:
    """The ``scripts/train.py`` command of one run."""
    frames = spec.frames_of(variant)
    return [
        sys.executable,
        str(ROOT / "scripts" / "train.py"),
        *VARIANTS[variant],
        f"seed={seed}",
        "logger=csv",
        "progress=false",
        "eval.enabled=false",
        "torch_threads=1",
        f"hydra.run.dir={run_dir}",
        *([] if frames is None else [f"collector.total_frames={frames}"]),
        *spec.extra,
    ]


def train_phase(spec: RobustSpec) -> list[Run]:
    """Train every (variant, seed) without a ``DONE`` marker, one after the other."""
    runs = []
    for variant in spec.variants:
        for seed in spec.seeds:
            run_dir = spec.runs_dir / variant / f"seed{seed}"
            done = run_dir / "DONE"
            if done.is_file():
                runs.append(Run(variant, seed, run_dir, True, json.loads(done.read_text())))
                continue
            run_dir.mkdir(parents=True, exist_ok=True)
            cmd = train_command(spec, variant, seed, run_dir)
            load0, t0 = os.getloadavg()[0], time.perf_counter()
            budget = spec.frames_of(variant) or "the config's"
            log.info("training %s seed %d (%s frames)", variant, seed, budget)
            with (run_dir / "stdout.log").open("w") as f:
                res = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT)
            info = {
                "wall_s": time.perf_counter() - t0,
                "frames": _frames_trained(run_dir),
                "load_start": load0,
                "load_end": os.getloadavg()[0],
                "returncode": res.returncode,
                "command": cmd[1:],
            }
            ok = res.returncode == 0 and RunDir(run_dir).checkpoint.is_file()
            if ok:
                done.write_text(json.dumps(info, indent=2))
            else:
                log.error("%s seed %d failed (see %s)", variant, seed, run_dir / "stdout.log")
            runs.append(Run(variant, seed, run_dir, ok, info))
    return runs


def _frames_trained(run_dir: Path) -> int | None:
    """Frames the run trained, from its ``train_summary.json`` (None if it wrote none)."""
    summary = RunDir(run_dir).train_summary
    return json.loads(summary.read_text()).get("frames") if summary.is_file() else None


def discover(spec: RobustSpec) -> list[Run]:
    """The finished runs under ``spec.runs_dir`` (any variant, any seed)."""
    out = []
    for done in sorted(spec.runs_dir.glob("*/seed*/DONE")):
        run_dir = done.parent
        seed = int(run_dir.name.removeprefix("seed"))
        out.append(Run(run_dir.parent.name, seed, run_dir, True, json.loads(done.read_text())))
    return out


def _controller(label: str, checkpoint: Path | None):
    if checkpoint is not None:
        return PolicyController(load_policy(checkpoint))
    if label == "pid":
        return PIDBaseline()
    preset = label.removeprefix("pd-")
    return PDBaseline(get_preset(preset), preset)


def eval_phase(spec: RobustSpec, runs: list[Run]) -> list[dict[str, Any]]:
    """Every finished run and baseline on every scenario, into
    ``eval/<label>/<seed or base>/<scenario>/summary.json``; errors are recorded, not
    raised."""
    import torch

    torch.set_num_threads(1)
    tasks: list[tuple[str, str, Path | None]] = [
        (r.variant, f"seed{r.seed}", RunDir(r.path).checkpoint) for r in runs if r.ok
    ]
    tasks += [(b, "base", None) for b in BASELINES]
    scs = scenarios(spec)
    outcomes = []
    for label, tag, ckpt in tasks:
        controller = None
        for name, (sc, env_cfg) in scs.items():
            out = spec.eval_dir / label / tag / name
            if (out / "DONE").is_file():
                continue
            t0 = time.perf_counter()
            try:
                controller = controller or _controller(label, ckpt)
                result = evaluate(controller, sc, env_cfg)
                result.save(out)  # trajectories too: the report penalises exits from them
                (out / "DONE").write_text(f"{time.perf_counter() - t0:.1f}\n")
                error = None
            except Exception as err:  # recorded; the phase goes on
                log.exception("%s %s %s failed", label, tag, name)
                error = f"{type(err).__name__}: {err}"
            outcomes.append({"label": label, "tag": tag, "scenario": name, "error": error})
    return outcomes
