"""The training benchmark's threshold is quadrl's evaluation of a scenario, scored by the
results core; the peer env pays the env's own termination penalty."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from tensordict.nn import TensorDictModule

from benchmarks import threshold
from benchmarks.peers.vec_env import BatchedAttitudeEnv, check_against_quadrl
from quadrl.controllers.laws import get_preset
from quadrl.envs.factory import make_base_env
from quadrl.evaluation.controllers import PDBaseline
from quadrl.evaluation.rollout import evaluate
from quadrl.evaluation.scenarios import expand, get_scenario
from quadrl.results import metrics


def _constant(throttle: list[float]) -> TensorDictModule:
    """A policy that always commands ``throttle`` (no feedback)."""
    t = torch.tensor(throttle)
    return TensorDictModule(
        lambda obs: t.to(obs.dtype).expand(*obs.shape[:-1], 4),
        in_keys=["observation"],
        out_keys=["action"],
    )


def test_scenario_holds_the_tracking_test_the_random_starts_and_the_arms(bench_cfg):
    cfg = bench_cfg()
    runs = expand(threshold.threshold_scenario(cfg.env), cfg.env.params.dt, 0.31)
    assert runs.num_runs == 1 + threshold.N_RANDOM + len(threshold.ARM_LENGTHS)
    assert runs.num_steps == round(threshold.HORIZON_S / cfg.env.params.dt)
    assert runs.initial_attitude_deg[0].tolist() == list(threshold.TRACK_START_DEG)
    rand = runs.initial_attitude_deg[1 : 1 + threshold.N_RANDOM]
    assert np.abs(rand).max() <= threshold.RANDOM_RANGE_DEG and np.unique(rand).size == rand.size
    assert runs.arm_length[-4:].tolist() == list(threshold.ARM_LENGTHS)
    assert set(runs.arm_length[:-4].tolist()) == {cfg.env.params.arm_length}


def test_pd_reference_is_the_evaluation_of_pd_iii(bench_cfg):
    """The benchmark's PD-III numbers are those of ``scripts/eval.py``'s tracking scenario
    (float32 here, float64 there): benchmark and reports cannot disagree."""
    cfg = bench_cfg()
    pd = threshold.pd_reference(cfg)
    assert threshold.base_pass(pd) and pd["settled"] == threshold.N_RANDOM
    assert pd["arm_settled"] == 0  # PD-III oscillates from L = 0.7 m (docs/pid_tuning.md)
    res = evaluate(PDBaseline(get_preset("param_iii"), "param_iii"), get_scenario("tracking"))
    assert pd["track_iae"] == pytest.approx(float(res.metrics["iae_deg_s"][0].sum()), rel=1e-5)
    mae = res.metrics["steady_state_mae_deg"][0]
    assert np.allclose(pd["track_mae"], mae, atol=1e-5)


def test_a_policy_without_feedback_keeps_its_start_error(bench_cfg):
    cfg = bench_cfg("sas=none")
    m = threshold.Evaluator(cfg)(_constant([0.5] * 4))  # hover: no torque, the error stays
    assert m["track_mae"] == pytest.approx([30.0, 20.0, 10.0], abs=1e-4)
    # IAE of a constant error over 10 s: 60 deg x 10 s
    assert m["track_iae"] == pytest.approx(600.0, rel=1e-4)
    assert not m["track_ok"] and m["settled"] == 0 and not threshold.base_pass(m)


def test_a_run_that_leaves_the_envelope_scores_at_the_limit(bench_cfg):
    cfg = bench_cfg("sas=none")
    m = threshold.Evaluator(cfg)(_constant([1.0, 0.0, 0.0, 1.0]))  # full roll/pitch torque
    assert m["track_mae"] == [45.0, 45.0, 45.0]  # penalised from the exit on
    assert math.isinf(m["track_iae"]) and m["settled"] == 0 and m["arm_mae_max"] == 45.0


def test_sas_variants_must_beat_pd_iii(bench_cfg):
    pd = {"track_iae": 7.0}
    ok = {"track_ok": True, "settled": threshold.N_RANDOM}
    assert threshold.passes_for("ppo", pd)({**ok, "track_iae": 9.0})
    assert not threshold.passes_for("ppo_pd", pd)({**ok, "track_iae": 9.0})
    assert threshold.passes_for("ppo_dwc_pd", pd)({**ok, "track_iae": 6.0})


def test_peer_env_pays_the_envs_own_termination_penalty(bench_cfg):
    cfg = bench_cfg()
    peer = BatchedAttitudeEnv(cfg.env, num_envs=8)
    ref = make_base_env(cfg.env, num_envs=8)
    assert peer.worst_step_reward == ref.termination_penalty_per_step()
    check_against_quadrl(cfg.env, n=32, steps=120)  # raises on any difference
    # a crash on the first step pays the worst step reward for the whole episode
    att, rates = torch.full((1, 3), 0.8), torch.zeros(1, 3)  # 0.8 rad > 45 deg
    one = BatchedAttitudeEnv(cfg.env, num_envs=1)
    _, _, _, reward, term, _ = one.transition(
        att, rates, torch.zeros(1, dtype=torch.int64), torch.tensor([[1.0, 0.0, 0.0, 1.0]])
    )
    assert bool(term) and float(reward) < -one.worst_step_reward * one.max_steps
    bad = dataclasses.replace(cfg.env, action_rate_penalty=0.1)
    with pytest.raises(ValueError, match="action_rate_penalty"):
        BatchedAttitudeEnv(bad)


def test_penalised_mae_is_the_results_core_rule(bench_cfg):
    """Evaluator's MAE of a left run is ``steady_state_mae`` of ``penalise_after_exit``."""
    e = np.full((1, 501, 3), 10.0)
    alive = np.ones((1, 501), bool)
    alive[0, 450:] = False
    pen = metrics.penalise_after_exit(e, alive, 45.0)
    # window = samples 400..500: 50 at 10 deg, 51 at 45 deg
    assert metrics.steady_state_mae(pen, 0.02, 2.0)[0, 0] == pytest.approx(
        (50 * 10 + 51 * 45) / 101
    )
