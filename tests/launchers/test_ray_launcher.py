"""``hydra/launcher=ray`` for real: a 2-job sweep on a local Ray instance (slow; needs the
``ray`` extra)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_two_job_sweep_on_local_ray(tmp_path):
    pytest.importorskip(
        "hydra_plugins.hydra_ray_launcher", reason="needs the ray extra: pip install -e '.[ray]'"
    )
    sweep = tmp_path / "sweep"
    cmd = [
        sys.executable,
        str(ROOT / "scripts/train.py"),
        "-m",
        "hydra/launcher=ray",
        "seed=0,1",
        "env.num_envs=64",
        "collector.frames_per_batch=1024",
        "collector.total_frames=2048",
        "eval.enabled=false",
        "logger=csv",
        "progress=false",
        f"hydra.sweep.dir={sweep}",
    ]
    env = {**os.environ, "WANDB_MODE": "disabled", "PYTHONPATH": str(ROOT)}
    res = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Ray Launcher is launching 2 jobs" in res.stdout + res.stderr
    for seed in (0, 1):
        runs = sorted(sweep.glob(f"*_seed{seed}"))
        assert len(runs) == 1, sorted(p.name for p in sweep.iterdir())
        run = runs[0]
        assert (run / "checkpoint.pt").is_file()
        assert not (run / "FAILED").exists()
        summary = json.loads((run / "train_summary.json").read_text())
        assert summary["seed"] == seed and summary["frames"] == 2048
