"""``scripts/eval.py`` end to end in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from quadrl.results.io import Trajectories, read_summary

ROOT = Path(__file__).resolve().parents[2]


def _run(args: list[str], out: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env.pop("HYDRA_FULL_ERROR", None)  # Hydra's short error messages, as a user sees them
    return subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "eval.py"), *args, f"hydra.run.dir={out}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


def test_pd_tracking_end_to_end(tmp_path):
    res = _run(["controller=pd", "scenario=tracking"], tmp_path)
    assert res.returncode == 0, res.stderr
    assert "tracking" in res.stdout and "pd-param_iii" in res.stdout and "MAE_ss" in res.stdout
    s = read_summary(tmp_path / "summary.json")
    assert s["controller"] == "pd-param_iii" and s["num_runs"] == 1
    run = s["runs"][0]
    assert run["initial_attitude_deg"] == [-30.0, -20.0, -10.0] and run["arm_length"] == 0.31
    assert max(run["metrics"]["settling_time_s"]) < 0.6
    t = Trajectories.load(tmp_path / "trajectories.npz")
    assert t.attitude_deg.shape == (1, 501, 3) and t.alive.all()
    np.testing.assert_allclose(t.time[-1], 10.0)
    assert (tmp_path / "metrics.csv").read_text().count("\n") == 2
    assert (tmp_path / "attitude_response.png").stat().st_size > 10_000


def test_bad_input_exits_nonzero_without_traceback(tmp_path):
    for args, expected, code in [
        (["controller=pd", "scenario.initial_attitude_deg=[[1,2]]"], "initial_attitude_deg", 2),
        (["checkpoint=/no/such/run"], "checkpoint not found", 4),
        (["controller=pd", "scenario=nope"], "scenario=nope is invalid", 2),  # Hydra's error
        (["controller=pd", "plot=2"], "plot=2 is invalid: plot takes true or false", 2),
    ]:
        res = _run(args, tmp_path / "bad")
        assert res.returncode == code, (args, res.stderr)
        assert "Traceback" not in res.stderr + res.stdout, args
        assert expected in res.stderr, (args, res.stderr)
        assert len(res.stderr.strip().splitlines()) == 1, (args, res.stderr)
    assert not (tmp_path / "bad" / "summary.json").exists()
