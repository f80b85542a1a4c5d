"""Training phase: the Hydra multiruns of ``scripts/train.py`` with the local (joblib)
launcher, run as subprocesses, and the discovery of the runs they wrote."""

from __future__ import annotations

import logging
import os
import re
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from quadrl.reproduce.spec import SWEEPS, StudySpec

log = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parents[2]
TRAIN_SCRIPT = ROOT / "scripts" / "train.py"
_HYDRA_UNSAFE = set(",=[]{}()'\" \t\n\\:$")


def hydra_path(path: Path) -> str:
    """``path`` as a Hydra override value; raises ValueError for characters Hydra's
    override grammar would read as syntax."""
    text = str(path.resolve())
    bad = sorted(set(text) & _HYDRA_UNSAFE - {"/"})
    if bad:
        raise ValueError(
            f"study path {text!r} contains {bad}, which Hydra overrides cannot hold: "
            "choose another --out or --name"
        )
    return text


def portable(text: str, study_dir: Path, python: str = sys.executable) -> str:
    """``text`` (a command line, a path) with the machine's paths taken out, for reports.

    The study dir and its parent (``--out``) become repo-relative when they lie in the
    checkout, else ``<out>/<name>`` and ``<out>``; the repo root and the Python executable
    become ``scripts/...`` and ``python``, so a committed report names no absolute path.
    """
    study = Path(study_dir).resolve()
    for path, label in ((study, f"<out>/{study.name}"), (study.parent, "<out>")):
        try:
            shown = path.relative_to(ROOT).as_posix()
        except ValueError:
            shown = label
        text = _replace_path(text, str(path), shown)
    text = _replace_path(text, python, "python")
    return _replace_path(_replace_path(text, str(ROOT) + "/", ""), str(ROOT), ".")


def _replace_path(text: str, path: str, shown: str) -> str:
    # whole path components only: /tmp/x must not rewrite /tmp/xy
    end = "" if path.endswith("/") else r"(?=$|[/\s'\",;:)\]])"
    return re.sub(re.escape(path) + end, lambda _: shown, text)


def split_jobs(jobs: int) -> tuple[int, int]:
    """Parallel jobs of each of the two sweeps. With ``jobs >= 2`` they run side by side
    with ``ceil`` and ``floor`` of half the jobs; with 1 one after the other, 1 job each."""
    return (1, 1) if jobs == 1 else ((jobs + 1) // 2, jobs // 2)


def sweep_commands(spec: StudySpec, python: str = sys.executable) -> list[list[str]]:
    """One ``python scripts/train.py -m hydra/launcher=local ...`` command per sweep."""
    seeds = ",".join(str(s) for s in range(spec.seeds))
    cmds = []
    for n_jobs, (tag, overrides) in zip(split_jobs(spec.jobs), SWEEPS, strict=True):
        cmds.append(
            [
                python,
                str(TRAIN_SCRIPT),
                "-m",
                "hydra/launcher=local",
                f"hydra.launcher.n_jobs={n_jobs}",
                f"hydra.sweep.dir={hydra_path(spec.runs_dir / tag)}",
                *overrides,
                f"seed={seeds}",
                f"collector.total_frames={spec.run_frames}",  # whole iterations: no rounding
                *spec.train_overrides,
            ]
        )
    return cmds


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        OMP_NUM_THREADS="1",
        MKL_NUM_THREADS="1",
        WANDB_MODE="disabled",
        WANDB_SILENT="true",
        MPLBACKEND="Agg",
        HYDRA_FULL_ERROR="1",
        PYTHONUNBUFFERED="1",
    )
    return env


@dataclass
class SweepOutcome:
    command: str
    returncode: int
    log: Path
    wall_time_s: float


def run_sweeps(spec: StudySpec, python: str = sys.executable) -> list[SweepOutcome]:
    """Run the training sweeps (side by side when ``spec.jobs >= 2``) and wait for them.

    Each sweep's output goes to ``<study>/logs/<sweep>.log``. A sweep that exits non-zero
    is reported in the outcome, not raised: the runs it finished are still used. If this
    process is interrupted, the sweeps it started are terminated.
    """
    logs = spec.study_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    groups = [list(zip(sweep_commands(spec, python), SWEEPS, strict=True))]
    if spec.jobs < 2:
        groups = [[item] for item in groups[0]]  # one after the other
    outcomes: list[SweepOutcome] = []
    for group in groups:
        running = []
        try:
            for cmd, (tag, _) in group:
                path = logs / f"{tag}.log"
                log.info("training: %s", shlex.join(cmd))
                with path.open("wb") as f:
                    proc = subprocess.Popen(
                        cmd, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT, env=_child_env()
                    )
                running.append((proc, cmd, path, time.perf_counter()))
            for proc, cmd, path, t0 in running:
                rc = proc.wait()
                outcomes.append(SweepOutcome(shlex.join(cmd), rc, path, time.perf_counter() - t0))
                if rc != 0:
                    log.error("sweep exited with %d, see %s", rc, path)
        finally:
            for proc, *_ in running:
                if proc.poll() is None:
                    proc.terminate()
                    proc.wait()
    return outcomes


@dataclass(frozen=True)
class RunRecord:
    """One training run dir.

    Attributes:
        variant: the trained variant (from its ``config.yaml``).
        seed: its seed.
        path: the run dir.
        ok: it finished (``train_summary.json`` and ``checkpoint.pt``, no ``FAILED``).
        reason: why not, if not ok.
    """

    variant: str
    seed: int
    path: Path
    ok: bool
    reason: str = ""


def discover_runs(runs_dir: Path) -> list[RunRecord]:
    """Every run dir under ``runs_dir/<sweep>/`` (one holding a ``config.yaml``)."""
    from omegaconf import OmegaConf

    from quadrl.config import TrainConfig

    out = []
    for cfg_path in sorted(Path(runs_dir).glob("*/*/config.yaml")):
        run = cfg_path.parent
        merged = OmegaConf.merge(OmegaConf.structured(TrainConfig), OmegaConf.load(cfg_path))
        cfg = OmegaConf.to_object(merged)
        assert isinstance(cfg, TrainConfig)
        reason = ""
        if (run / "FAILED").is_file():
            lines = (run / "FAILED").read_text().strip().splitlines()
            reason = "FAILED: " + (lines[-1] if lines else "no traceback")
        elif not (run / "train_summary.json").is_file() or not (run / "checkpoint.pt").is_file():
            reason = "incomplete: no train_summary.json / checkpoint.pt"
        out.append(RunRecord(cfg.variant, int(cfg.seed), run, not reason, reason))
    return out
