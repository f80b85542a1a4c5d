"""Training phase: one Hydra run of ``scripts/train.py`` (local launcher) per regime,
variant and seed, run as subprocesses a few at a time, and the discovery of the runs they
wrote."""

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

from quadrl.apps.reproduce.spec import VARIANTS, StudySpec
from quadrl.config import load_train_config
from quadrl.rundir import RunDir

log = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parents[3]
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


@dataclass(frozen=True)
class TrainJob:
    """One training run of the study: a cell (regime, variant) and a seed."""

    regime: str
    variant: str
    seed: int
    command: list[str]

    @property
    def tag(self) -> str:
        return f"{self.regime}-{self.variant}-seed{self.seed}"


def train_jobs(spec: StudySpec, python: str = sys.executable) -> list[TrainJob]:
    """One ``python scripts/train.py -m hydra/launcher=local ...`` run per regime, variant
    and seed, seed-major (every cell's seed 0 first, then seed 1...), so that a study cut
    short by ``max_train_s`` still has about as many seeds in every cell. Runs go to
    ``<study>/<regime>/runs/<variant>/<run>/``."""
    by_key = {v.key: v for v in VARIANTS}
    jobs = []
    for seed in range(spec.seeds):
        for sub in spec.sub_specs():
            for key in spec.variants:
                cmd = [
                    python,
                    str(TRAIN_SCRIPT),
                    "-m",
                    "hydra/launcher=local",
                    "hydra.launcher.n_jobs=1",
                    f"hydra.sweep.dir={hydra_path(sub.runs_dir / key)}",
                    *by_key[key].overrides,
                    f"seed={seed}",
                    f"collector.total_frames={sub.run_frames}",
                    *sub.train_overrides,
                ]
                jobs.append(TrainJob(str(sub.regime), key, seed, cmd))
    return jobs


def sweep_commands(spec: StudySpec, python: str = sys.executable) -> list[list[str]]:
    """The command lines of :func:`train_jobs`."""
    return [j.command for j in train_jobs(spec, python)]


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


def finished(spec: StudySpec, job: TrainJob) -> bool:
    """The job's run already finished (a ``train_summary.json`` in its run dir)."""
    runs = spec.for_regime(job.regime).runs_dir / job.variant
    return any(runs.glob(f"*_seed{job.seed}/{RunDir.TRAIN_SUMMARY}"))


def run_sweeps(
    spec: StudySpec,
    python: str = sys.executable,
    max_train_s: float | None = None,
    resume: bool = False,
) -> list[SweepOutcome]:
    """Run the training jobs, ``spec.jobs`` at a time, and wait for them.

    Each job's output goes to ``<study>/logs/<tag>.log``. A job that exits non-zero is
    reported in the outcome, not raised: the runs that finished are still used. With
    ``max_train_s``, no job starts after that many seconds (the running ones finish); the
    ones not started are left out (returncode ``None`` is not recorded). If this process is
    interrupted, the jobs it started are terminated. With ``resume``, jobs whose run
    finished earlier are skipped.
    """
    logs = spec.study_dir / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    pending = [j for j in train_jobs(spec, python) if not (resume and finished(spec, j))]
    outcomes: list[SweepOutcome] = []
    running: list[tuple[subprocess.Popen, TrainJob, Path, float]] = []
    t_start = time.perf_counter()
    try:
        while pending or running:
            late = max_train_s is not None and time.perf_counter() - t_start > max_train_s
            if late and pending:
                log.warning("max_train_s reached: %d runs not started", len(pending))
                pending = []
            while pending and len(running) < spec.jobs:
                job = pending.pop(0)
                path = logs / f"{job.tag}.log"
                log.info("training: %s", shlex.join(job.command))
                with path.open("wb") as f:
                    proc = subprocess.Popen(
                        job.command, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT, env=_child_env()
                    )
                running.append((proc, job, path, time.perf_counter()))
            time.sleep(0.2)
            for item in list(running):
                proc, job, path, t0 = item
                rc = proc.poll()
                if rc is None:
                    continue
                running.remove(item)
                outcomes.append(
                    SweepOutcome(shlex.join(job.command), rc, path, time.perf_counter() - t0)
                )
                if rc != 0:
                    log.error("training job exited with %d, see %s", rc, path)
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
    out = []
    for cfg_path in sorted(Path(runs_dir).glob("*/*/config.yaml")):
        run = cfg_path.parent
        cfg = load_train_config(cfg_path)
        reason = ""
        if RunDir(run).failed.is_file():
            lines = RunDir(run).failed.read_text().strip().splitlines()
            reason = "FAILED: " + (lines[-1] if lines else "no traceback")
        elif not RunDir(run).train_summary.is_file() or not RunDir(run).checkpoint.is_file():
            reason = "incomplete: no train_summary.json / checkpoint.pt"
        out.append(RunRecord(cfg.variant, int(cfg.seed), run, not reason, reason))
    return out
