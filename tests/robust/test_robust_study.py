"""The robustness study's scenarios, goals and report (quadrl.apps.robust)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadrl.apps.robust.report import fmt, goals
from quadrl.apps.robust.spec import RobustSpec, scenarios
from quadrl.apps.robust.study import train_command
from quadrl.evaluation.scenarios import expand

ROOT = Path(__file__).resolve().parents[2]


def test_scenarios_cover_the_protocol_and_draw_heldout_airframes_in_range(tmp_path):
    scs = scenarios(RobustSpec(out=tmp_path))
    assert {"nominal", "paper_arms", "worst_case", "heldout", "map_tau", "map_delay"} <= set(scs)
    assert {"lag0_noise", "lag0.05_noise"} <= set(scs)
    arms = expand(scs["paper_arms"][0], 0.02, 0.31)
    assert sorted(set(arms.arm_length.round(3))) == [round(0.1 * k, 1) for k in range(1, 13)]
    assert arms.num_runs == 240
    held = expand(scs["heldout"][0], 0.02, 0.31)
    assert held.num_runs == 80
    assert held.arm_length.min() >= 1.35 and held.arm_length.max() <= 1.6
    assert 0.062 <= held.params["motor_tau_rise"].min() <= held.params["motor_tau_rise"].max()
    tau = expand(scs["map_tau"][0], 0.02, 0.31)
    assert np.array_equal(tau.params["motor_tau_rise"], tau.params["motor_tau_fall"])
    lag_env = scs["lag0.05_noise"][1]
    assert lag_env.params.motor_tau_rise == 0.05 and lag_env.params.noise_attitude_deg > 0


def test_goal_verdicts_need_every_seed():
    data = {
        "ppo-robust": {
            "paper_arms": {"settled": [1.0, 0.9], "iae_sum_large": [100.0, 300.0]},
            "nominal": {"iae_mean": [10.0, 10.5]},
            "lag0.05_noise": {"settled": [1.0, 1.0]},
        },
        "pid": {"paper_arms": {"iae_sum_large": [200.0]}},
        "pd-param_iii": {"nominal": {"iae_mean": [10.0]}},
    }
    settles, beats_pid, tracking, with_lag = (v for _, v, _ in goals(data, "ppo-robust"))
    assert settles.startswith("missed (1 of 2")
    assert beats_pid.startswith("missed (1 of 2")
    assert tracking == "met"  # ratios 1.0 and 1.05
    assert with_lag == "met"
    assert fmt([1.0, 2.0, 3.0]) == "2.0 [-0.5, 4.5] (n=3)"


@pytest.mark.slow
def test_quick_study_end_to_end(tmp_path):
    out = tmp_path / "robust"
    cmd = [sys.executable, str(ROOT / "scripts" / "robust_study.py"), "--quick"]
    res = subprocess.run(
        [*cmd, "--out", str(out), "--seeds", "0"], capture_output=True, text=True, cwd=ROOT
    )
    assert res.returncode == 0, res.stderr[-3000:]
    report = (out / "REPORT.md").read_text()
    assert "Goals: ppo-robust" in report and "Quick mode" in report
    data = json.loads((out / "study.json").read_text())
    assert {"ppo-nominal", "ppo-robust", "ppo_dwc_pd-robust", "pid", "pd-param_iii"} <= set(data)
    assert (out / "figures" / "map_tau.png").is_file()


def test_a_variant_trains_for_its_configs_budget_unless_the_study_sets_one(tmp_path):
    spec = RobustSpec(out=tmp_path, frames={"ppo-nominal": 4096})
    robust = train_command(spec, "ppo-robust", 0, tmp_path / "r")
    assert "regime=robust" in robust  # whose collector.total_frames is the budget
    assert not [a for a in robust if a.startswith("collector.total_frames=")]
    assert "collector.total_frames=4096" in train_command(spec, "ppo-nominal", 0, tmp_path / "n")


@pytest.mark.parametrize(("seeds", "needle"), [(["-1"], "seeds >= 0"), (["1", "1"], "distinct")])
def test_bad_seeds_are_refused_before_any_training(tmp_path, seeds, needle):
    out = tmp_path / "robust"
    cmd = [sys.executable, str(ROOT / "scripts" / "robust_study.py"), "--out", str(out)]
    res = subprocess.run(
        [*cmd, "--seeds", *seeds], capture_output=True, text=True, cwd=tmp_path, timeout=300
    )
    assert res.returncode == 2, res.stdout[-2000:] + res.stderr[-2000:]
    assert needle in res.stderr.splitlines()[-1]
    assert not out.exists(), "a refused study wrote its dir"
