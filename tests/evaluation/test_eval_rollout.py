"""Batched evaluation rollouts for PD, PID and trained policies."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from quadrl.config import EnvConfig
from quadrl.controllers.laws import get_preset
from quadrl.envs.factory import make_env
from quadrl.errors import CheckpointError
from quadrl.evaluation import end_of_training
from quadrl.evaluation.controllers import PDBaseline, PIDBaseline, PolicyController
from quadrl.evaluation.rollout import evaluate
from quadrl.evaluation.scenarios import SCENARIOS, ScenarioConfig
from quadrl.models import build_actor, model_kwargs
from quadrl.policies import load_policy
from quadrl.results.io import PER_AXIS_METRICS, PER_RUN_METRICS, Trajectories, read_summary

PD3 = PDBaseline(get_preset("param_iii"), "param_iii")


def _controllers(checkpoint: Path):
    return {"pd": PD3, "pid": PIDBaseline(), "policy": PolicyController(load_policy(checkpoint))}


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_every_scenario_runs_for_pd_pid_and_policy(name, checkpoint_pd):
    # every start and arm length of the scenario, cut to 2 s to keep the suite fast (the
    # full-length tracking, robustness_size and worst_case runs are checked below)
    sc = replace(SCENARIOS[name], duration_s=2.0)
    for kind, ctrl in _controllers(checkpoint_pd).items():
        res = evaluate(ctrl, sc, EnvConfig())
        t = res.trajectories
        r = t.num_runs
        steps = round(sc.duration_s / 0.02)
        assert t.attitude_deg.shape == (r, steps + 1, 3), kind
        assert t.applied_action.shape == (r, steps, 4)
        assert ((t.applied_action >= 0) & (t.applied_action <= 1)).all()
        np.testing.assert_allclose(t.attitude_deg[:, 0], t.initial_attitude_deg, atol=1e-4)
        for k in PER_AXIS_METRICS:
            assert res.metrics[k].shape == (r, 3)
        for k in PER_RUN_METRICS:
            assert res.metrics[k].shape == (r,)
        assert len(res.records()) == r


def test_tracking_numbers_pd3_and_pid():
    pd = evaluate(PD3, SCENARIOS["tracking"]).metrics
    # PD-III settles every axis in well under a second with no steady-state error
    assert (pd["settling_time_s"] < 0.6).all()
    assert (pd["steady_state_mae_deg"] < 1e-3).all()
    pid = evaluate(PIDBaseline(), SCENARIOS["tracking"]).metrics
    assert np.isfinite(pid["settling_time_s"]).all()
    assert (pid["steady_state_mae_deg"] < 0.1).all()
    # the controllers differ: this is not the same rollout twice
    assert not np.allclose(pd["iae_deg_s"], pid["iae_deg_s"])


def test_robustness_size_pd3_oscillates_from_07m():
    # docs/deviations.md (findings): PD-III alone settles up to 0.6 m and oscillates from 0.7 m on
    m = evaluate(PD3, SCENARIOS["robustness_size"]).metrics
    settled = np.isfinite(m["settling_time_s"][:, :2]).all(axis=1)
    assert settled[:6].all() and not settled[6:].any()


MIXED = ScenarioConfig(
    name="mixed",
    initial_attitude_deg=[[-15.0, -10.0, -10.0], [-30.0, -20.0, -10.0]],
    arm_length=[0.1, 0.9],
    duration_s=2.0,
)
"""4 runs: PD-I leaves the envelope at L = 0.1 m, PD-III oscillates at 0.9 m."""


@pytest.mark.parametrize("kind", ["pd1", "pd3", "pid", "policy", "raw_policy"])
def test_batched_equals_one_run_at_a_time(kind, checkpoint_pd, checkpoint_raw):
    ctrl = {
        "pd1": PDBaseline(get_preset("param_i"), "param_i"),
        "pd3": PD3,
        "pid": PIDBaseline(),
        "policy": PolicyController(load_policy(checkpoint_pd)),
        "raw_policy": PolicyController(load_policy(checkpoint_raw)),
    }[kind]
    batched = evaluate(ctrl, MIXED)
    starts = MIXED.initial_attitude_deg
    arms = MIXED.arm_length
    singles = [
        evaluate(ctrl, replace(MIXED, initial_attitude_deg=[s], arm_length=[a]))
        for s in starts
        for a in arms
    ]
    for key in PER_AXIS_METRICS + PER_RUN_METRICS + ("left_envelope",):
        loop = np.concatenate([s.metrics[key] for s in singles])
        np.testing.assert_allclose(
            batched.metrics[key], loop, rtol=1e-5, atol=1e-5, err_msg=f"{kind}: {key}"
        )
    # trajectories inside the envelope (outside it, float32 round-off of the batched MLP
    # grows without feedback)
    alive = batched.trajectories.alive
    np.testing.assert_array_equal(alive, np.concatenate([s.trajectories.alive for s in singles]))
    loop_att = np.concatenate([s.trajectories.attitude_deg for s in singles])
    np.testing.assert_allclose(batched.trajectories.attitude_deg[alive], loop_att[alive], atol=1e-4)


def test_leaving_the_envelope_is_recorded_and_masked():
    # PD-I (no damping) at L = 0.1 m leaves the +-45 deg envelope within a second
    sc = ScenarioConfig(
        name="exit",
        initial_attitude_deg=[[-15.0, -10.0, -10.0]],
        arm_length=[0.1, 0.31],
        duration_s=4.0,
    )
    res = evaluate(PDBaseline(get_preset("param_i"), "param_i"), sc)
    t, m = res.trajectories, res.metrics
    assert t.left_envelope.tolist() == [True, False]
    k = int(np.argmax(~t.alive[0]))
    assert np.abs(t.attitude_deg[0, k]).max() > 45.0  # first sample outside
    assert np.abs(t.attitude_deg[0, :k]).max() <= 45.0
    assert t.time_left_envelope_s[0] == pytest.approx(k * 0.02)
    assert np.isinf(m["settling_time_s"][0]).all()
    assert np.isnan(m["steady_state_mae_deg"][0]).all() and np.isnan(m["iae_deg_s"][0]).all()
    assert np.isfinite(m["iae_deg_s"][1]).all()
    # the rollout went on to the end: the stored trajectory has every step
    assert t.attitude_deg.shape[1] == 201 and np.isfinite(t.attitude_deg).all()


class _StochasticActor:
    """The raw ProbabilisticActor (samples unless the exploration type says otherwise)."""

    def __init__(self, loaded):
        self.loaded = loaded
        self.label = "stochastic"

    def make_env(self, env_cfg, num_envs, device, **kwargs):
        return PolicyController(self.loaded).make_env(env_cfg, num_envs, device, **kwargs)

    def make_policy(self, env):
        cfg = self.loaded.config
        torch.manual_seed(1)
        actor = build_actor(
            make_env(cfg.env, cfg.sas, num_envs=1).action_spec, **model_kwargs(cfg.model)
        )
        actor.module[0].load_state_dict(self.loaded.policy[0].state_dict())
        return actor.to(env.base_env.state_dtype)


def test_stochastic_actor_acts_with_its_mean(checkpoint_pd):
    loaded = load_policy(checkpoint_pd)
    det = evaluate(PolicyController(loaded), MIXED)
    sto = evaluate(_StochasticActor(loaded), MIXED)
    np.testing.assert_allclose(
        sto.trajectories.attitude_deg, det.trajectories.attitude_deg, atol=1e-5
    )


def test_saved_files_round_trip(tmp_path):
    res = evaluate(PIDBaseline(), MIXED)
    paths = res.save(tmp_path)
    t = Trajectories.load(paths["trajectories"])
    np.testing.assert_array_equal(t.attitude_deg, res.trajectories.attitude_deg)
    assert t.controller == "pid" and t.scenario == "mixed" and t.dt == 0.02
    s = read_summary(paths["summary"])
    assert s["num_runs"] == 4 and len(s["runs"]) == 4
    rec = s["runs"][3]
    assert rec["initial_attitude_deg"] == [-30.0, -20.0, -10.0] and rec["arm_length"] == 0.9
    np.testing.assert_allclose(rec["metrics"]["iae_deg_s"], res.metrics["iae_deg_s"][3])
    json.loads(paths["summary"].read_text())  # strict JSON (no NaN/Infinity literals)
    rows = paths["csv"].read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("run,controller,scenario,init_roll_deg")


def test_end_of_training_writes_json_png_and_table(checkpoint_pd, tmp_path):
    loaded = load_policy(checkpoint_pd)
    table = end_of_training(loaded, tmp_path)
    data = read_summary(tmp_path / "eval.json")
    assert data["policy"] == "ppo_dwc_pd-param_iii" and data["baseline"] == "pd-param_iii"
    assert set(data["scenarios"]) == {"tracking", "worst_case"}
    for scen in data["scenarios"].values():
        assert set(scen) == {"ppo_dwc_pd-param_iii", "pd-param_iii"}
    png = tmp_path / "attitude_response.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    lines = table.splitlines()
    assert any(line.startswith("tracking") and "ppo_dwc_pd-param_iii" in line for line in lines)
    assert any(line.startswith("worst_case") and "pd-param_iii" in line for line in lines)
    assert "MAE_ss [deg]" in table and "t_settle [s]" in table and "IAE [deg s]" in table
    mae = data["scenarios"]["tracking"]["pd-param_iii"]["aggregate"]["steady_state_mae_deg"]["mean"]
    assert all(math.isfinite(x) and x < 1e-3 for x in mae)


@pytest.mark.gpu
def test_cuda_rollout_matches_cpu(cuda_device, checkpoint_pd):
    for ctrl in (PD3, PIDBaseline(), PolicyController(load_policy(checkpoint_pd))):
        cpu = evaluate(ctrl, MIXED, device="cpu")
        gpu = evaluate(ctrl, MIXED, device=cuda_device)
        alive = cpu.trajectories.alive
        np.testing.assert_array_equal(gpu.trajectories.alive, alive)
        np.testing.assert_allclose(
            gpu.trajectories.attitude_deg[alive], cpu.trajectories.attitude_deg[alive], atol=1e-6
        )


def test_a_checkpoint_without_actor_weights_is_refused_in_one_line(checkpoint_raw, tmp_path):
    payload = torch.load(checkpoint_raw, weights_only=False)
    del payload["actor"]
    path = tmp_path / "checkpoint.pt"
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match="holds no actor weights") as err:
        load_policy(path)
    assert "\n" not in str(err.value)
