"""``scripts/eval.py -m``: every job on its own, ``FAILED`` for a bad one, a sweep summary.

The same machinery as training sweeps (:mod:`quadrl.sweeps`).
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

import quadrl.evaluation.api as api
from quadrl.apps.evaluate import evaluate_into
from quadrl.errors import RunDirError
from quadrl.evaluation.config import register_eval_configs
from quadrl.rundir import RunDir
from quadrl.sweeps import run_isolated, write_summary

ROOT = Path(__file__).resolve().parents[2]


def test_eval_sweep_over_checkpoints_isolates_the_bad_job(checkpoint_pd, tmp_path):
    sweep = tmp_path / "sweep"
    missing = tmp_path / "no_such_run"
    env = {**os.environ, "WANDB_MODE": "disabled", "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    env.pop("HYDRA_FULL_ERROR", None)
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts/eval.py"), "-m"]
        + [f"checkpoint={missing},{checkpoint_pd}", "scenario=tracking,stability"]
        + ["scenario.duration_s=2.0", "metrics.steady_state_window_s=1.0", "plot=false"]
        + [f"hydra.sweep.dir={sweep}"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 2, proc.stderr[-3000:]  # two jobs failed, the others ran
    rows = list(csv.DictReader((sweep / "summary.csv").open()))
    assert [r["status"] for r in rows] == ["failed", "failed", "finished", "finished"]
    for row in rows:
        job = sweep / row["job"]
        assert row["overrides"].count("checkpoint=") == 1
        if row["status"] == "failed":
            reason = (job / "FAILED").read_text().strip()
            assert "checkpoint not found" in reason and str(missing) in reason
            assert "\n" not in reason and row["reason"] == reason
            assert not (job / "summary.json").exists()
            continue
        summary = json.loads((job / "summary.json").read_text())
        assert row["scenario"] == summary["scenario"]["name"] in ("tracking", "stability")
        assert int(row["runs"]) == len(summary["runs"]) > 0
        assert json.loads((job / "status.json").read_text())["status"] == "finished"
    assert {r["scenario"] for r in rows if r["status"] == "finished"} == {"tracking", "stability"}
    assert "2 of 4 jobs" in (sweep / "summary.md").read_text()


def test_an_eval_job_failing_after_it_took_its_dir_records_why(tmp_path, monkeypatch):
    register_eval_configs()
    overrides = ["controller=pd", "scenario=tracking", "scenario.duration_s=2.0"]
    overrides += ["metrics.steady_state_window_s=1.0", "plot=false"]
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("eval", overrides=overrides)
    real = api.write_outputs

    def disk_full(result, out_dir, plot=True):
        real(result, out_dir, plot)  # the outputs are written, then the disk fills up
        raise OSError(28, "No space left on device", str(Path(out_dir) / "metrics.csv"))

    monkeypatch.setattr(api, "write_outputs", disk_full)
    job = tmp_path / "sweep" / "0_job"
    assert (
        run_isolated(
            lambda: evaluate_into(cfg, job, overrides), job, overrides, RunDir.EVAL_ARTEFACTS
        )
        is None
    )
    assert (job / "FAILED").read_text().strip().startswith("No space left on device")
    status = json.loads((job / "status.json").read_text())
    assert status["status"] == "failed" and status["overrides"] == overrides
    monkeypatch.undo()
    ok = tmp_path / "sweep" / "1_job"
    assert "tracking" in run_isolated(
        lambda: evaluate_into(cfg, ok, overrides), ok, overrides, RunDir.EVAL_ARTEFACTS
    )
    rows, bad = write_summary(tmp_path / "sweep", ["scenario", "runs"])
    assert [r["status"] for r in rows] == ["failed", "finished"] and bad == 1
    assert rows[1]["scenario"] == "tracking" and rows[1]["runs"] > 0
    with pytest.raises(RunDirError, match="already holds an evaluation"):  # never overwritten
        evaluate_into(cfg, ok, overrides)


def test_a_job_refused_its_dir_is_reported_as_refused_not_as_the_other_run(tmp_path):
    from omegaconf import OmegaConf

    from quadrl.sweeps import SweepSummary

    sweep = tmp_path / "sweep"
    job = sweep / "0_job"
    with RunDir(job, RunDir.TRAIN_ARTEFACTS) as rd:  # a previous sweep's finished job
        rd.write_json(RunDir.STATUS, {"status": "finished", "overrides": ["seed=0"]})
    before = (job / "status.json").read_bytes()

    def refused():
        raise RunDirError(f"run dir {job} already holds a run")

    # the same sweep again: its job 0 is refused that dir, and must not pass for finished
    assert run_isolated(refused, job, ["seed=0"], RunDir.TRAIN_ARTEFACTS) is None
    assert (job / "status.json").read_bytes() == before and not (job / "FAILED").exists()
    rows, bad = write_summary(sweep)
    assert [r["status"] for r in rows] == ["refused"] and bad == 1
    assert rows[0]["reason"].startswith("run dir") and rows[0]["overrides"] == "seed=0"
    # the next sweep into that dir starts with no refusal of its own
    SweepSummary().on_multirun_start(OmegaConf.create({"hydra": {"sweep": {"dir": str(sweep)}}}))
    rows, bad = write_summary(sweep)
    assert [r["status"] for r in rows] == ["finished"] and bad == 0
