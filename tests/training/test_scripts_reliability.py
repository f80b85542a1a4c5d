"""``scripts/train.py`` as a user runs it: sweeps, concurrent commands, requeue after kill -9.

Subprocess tests, kept small: tiny envs and budgets, ``logger=none``, no evaluation.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch
import yaml

from quadrl.checkpoint import load_checkpoint
from quadrl.training.loop import train
from quadrl.training.run import prepare

ROOT = Path(__file__).resolve().parents[2]
TRAIN = str(ROOT / "scripts" / "train.py")
FAST = [
    "logger=none",
    "progress=false",
    "eval.enabled=false",
    "env.num_envs=64",
    "collector.frames_per_batch=2048",
    "collector.total_frames=4096",
    "checkpoint.every_iters=1",
    "algo=ppo",
]


def _env() -> dict[str, str]:
    env = {**os.environ, "WANDB_MODE": "disabled", "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    env.pop("HYDRA_FULL_ERROR", None)
    return env


def _steps(run_dir: Path) -> list[int]:
    text = (run_dir / "logs/train/scalars/loss_critic.csv").read_text()
    return [int(float(line.split(",")[0])) for line in text.split()]


def test_sweep_jobs_get_their_own_dirs_and_a_bad_job_fails_alone(tmp_path):
    # 6 jobs: env.num_envs=300 does not divide frames_per_batch (3 invalid jobs); the three
    # valid ones sweep optim.lr, a key outside the old subdir name (which made them collide)
    sweep = tmp_path / "sweep"
    proc = subprocess.run(
        [sys.executable, TRAIN, "-m", *FAST, f"hydra.sweep.dir={sweep}"]
        + ["env.num_envs=300,64", "optim.lr=1e-4,3e-4,1e-3"],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=600,
    )
    assert proc.returncode == 3, proc.stdout[-3000:] + proc.stderr[-3000:]  # 3 jobs failed
    rows = list(csv.DictReader((sweep / "summary.csv").open()))
    assert [r["status"] for r in rows] == ["failed"] * 3 + ["finished"] * 3
    lrs = set()
    for row in rows:
        job = sweep / row["job"]
        if row["status"] == "failed":
            reason = (job / "FAILED").read_text().strip()
            assert "env.num_envs=300" in reason and "\n" not in reason
            assert not (job / "checkpoint.pt").exists()
            continue
        cfg = yaml.safe_load((job / "config.yaml").read_text())
        assert any(o.startswith("optim.lr=") for o in row["overrides"].split())
        lrs.add(cfg["optim"]["lr"])
        assert load_checkpoint(job)["iteration"] == 2
        assert load_checkpoint(job)["config"]["optim"]["lr"] == cfg["optim"]["lr"]
        assert _steps(job) == [2048, 4096], "CSV rows of another job in this dir"
    assert lrs == {1e-4, 3e-4, 1e-3}
    assert "3 of 6 jobs" in (sweep / "summary.md").read_text()


def test_concurrent_commands_never_share_a_run_dir(tmp_path):
    shared = tmp_path / "shared"
    longer = [*FAST, "collector.total_frames=20480"]
    same_dir = [[sys.executable, TRAIN, *longer, f"hydra.run.dir={shared}"]] * 2
    default_dir = [[sys.executable, TRAIN, *FAST]] * 2  # the same command twice, same second
    procs = [
        subprocess.Popen(
            cmd, cwd=tmp_path, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        for cmd in same_dir + default_dir
    ]
    results = [(p.wait(timeout=600), *p.communicate()) for p in procs]
    codes = sorted(r[0] for r in results[:2])
    assert codes == [0, 3], results[:2]
    loser = next(r for r in results[:2] if r[0] == 3)
    assert "run dir" in loser[2] and len(loser[2].strip().splitlines()) == 1
    assert _steps(shared) == [2048 * k for k in range(1, 11)], "two runs wrote into one dir"
    assert load_checkpoint(shared)["iteration"] == 10
    assert [r[0] for r in results[2:]] == [0, 0], results[2:]
    dirs = sorted((tmp_path / "outputs").glob("*/*"))
    assert len(dirs) == 2 and all(_steps(d) == [2048, 4096] for d in dirs), dirs


def test_requeue_with_the_original_command_finishes_like_an_uninterrupted_run(
    compose_cfg, tmp_path
):
    run_dir = tmp_path / "job"
    args = [*FAST, "collector.total_frames=40960", "torch_threads=1", "resume=auto"]
    cmd = [sys.executable, TRAIN, *args, f"hydra.run.dir={run_dir}"]
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpt = run_dir / "checkpoint.pt"
    deadline = time.time() + 300
    while not ckpt.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = load_checkpoint(ckpt)["iteration"]
    assert killed_at < 20, "the run finished before it could be killed"
    done = subprocess.run(cmd, capture_output=True, text=True, env=_env(), timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    # the same run, uninterrupted, in this process
    typed, container, _ = prepare(compose_cfg(*args[:-1]))
    train(typed, tmp_path / "full", container)
    full, requeued = load_checkpoint(tmp_path / "full"), load_checkpoint(ckpt)
    assert requeued["iteration"] == full["iteration"] == 20
    for k, v in full["loss"].items():
        assert torch.equal(v, requeued["loss"][k]), k
    assert _steps(run_dir) == _steps(tmp_path / "full")
    csv_name = "logs/train/scalars/loss_critic.csv"
    assert (run_dir / csv_name).read_text() == (tmp_path / "full" / csv_name).read_text()
