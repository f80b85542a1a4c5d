"""Evaluation of trained policies checked against controllers whose answer is known.

A SAS policy whose residual is exactly zero *is* its PD law (Eq. 14 with ``a' = 0``), and a
pure policy that computes a PD law *is* that law: evaluated through the policy path on any
airframe they must give the PD baseline's numbers exactly. This pins down what the policy
path does with the scenario (arm lengths, starts, duration) and with the checkpoint (its
SAS, its airframe), which the batched-vs-single tests cannot: those compare the policy
path with itself.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from quadrl.config import EnvConfig, ParamsConfig, TrainConfig
from quadrl.controllers.laws import get_preset
from quadrl.controllers.pd import PDController
from quadrl.envs.factory import make_base_env
from quadrl.evaluation import (
    SCENARIOS,
    PDBaseline,
    PolicyController,
    end_of_training,
    evaluate,
)
from quadrl.evaluation.rollout import rollout
from quadrl.policies import LoadedPolicy, load_policy
from quadrl.results.io import to_jsonable

PD1 = PDBaseline(get_preset("param_i"), "param_i")
PD3 = PDBaseline(get_preset("param_iii"), "param_iii")
# arm lengths on both sides of PD-III's limit (it oscillates from 0.7 m on), 4 s each
SIZES = replace(SCENARIOS["robustness_size"], arm_length=[0.1, 0.31, 0.6, 0.9, 1.5], duration_s=4.0)
AIRFRAME_SCENARIOS = {"sizes": SIZES, "worst_case": SCENARIOS["worst_case"]}


def _assert_same_result(a, b) -> None:
    """Same trajectories and same metrics, bit for bit."""
    ta, tb = a.trajectories, b.trajectories
    np.testing.assert_array_equal(ta.arm_length, tb.arm_length)
    for k in ("attitude_deg", "rates_deg", "applied_action", "alive"):
        np.testing.assert_array_equal(getattr(ta, k), getattr(tb, k), err_msg=k)
    assert a.metrics.keys() == b.metrics.keys()
    for k in a.metrics:
        np.testing.assert_array_equal(a.metrics[k], b.metrics[k], err_msg=k)


def test_pd_baseline_runs_each_scenario_airframe():
    # the reference itself: run k of the baseline equals a one-env rollout of the PD law on
    # a bare env built with that arm length (not through the evaluation code)
    res = evaluate(PD3, SIZES)
    t = res.trajectories
    for k, arm in enumerate(SIZES.arm_length):
        env = make_base_env(
            EnvConfig(),
            num_envs=1,
            dtype=torch.float64,
            params_overrides={"arm_length": arm},
            initial_attitude_deg=torch.tensor([SIZES.initial_attitude_deg[0]], dtype=torch.float64),
            desired_attitude_range_deg=None,
            init_rate_range_deg=0.0,
            randomize=None,
            episode_length_s=SIZES.duration_s,
        )
        raw = rollout(env, PDController("param_iii", env.total_lift), t.attitude_deg.shape[1] - 1)
        np.testing.assert_allclose(
            t.attitude_deg[k], np.rad2deg(raw["attitude"][0].numpy()), rtol=0, atol=1e-9
        )
    # and the arm length matters, so a path that ignored it could not pass the tests below
    iae = res.metrics["iae_deg_s"].sum(axis=1)
    assert len(set(np.round(iae, 6))) == len(SIZES.arm_length)


@pytest.mark.parametrize("scenario", list(AIRFRAME_SCENARIOS))
def test_zero_residual_policy_is_exactly_pd3_on_every_airframe(checkpoint_zero_residual, scenario):
    sc = AIRFRAME_SCENARIOS[scenario]
    policy = PolicyController(load_policy(checkpoint_zero_residual))
    _assert_same_result(evaluate(policy, sc), evaluate(PD3, sc))


def test_zero_residual_policy_uses_the_sas_of_its_checkpoint(checkpoint_zero_residual_pd1):
    # trained with PD-I as SAS: evaluated with PD-I, not with the default PD-III
    policy = PolicyController(load_policy(checkpoint_zero_residual_pd1))
    res = evaluate(policy, SIZES)
    _assert_same_result(res, evaluate(PD1, SIZES))
    assert not np.array_equal(
        res.trajectories.attitude_deg, evaluate(PD3, SIZES).trajectories.attitude_deg
    )


def _pd_as_policy(gains: str, env_cfg: EnvConfig | None = None) -> LoadedPolicy:
    """A 'trained' policy without SAS whose network is the PD law (it commands throttles)."""
    env_cfg = env_cfg or EnvConfig()
    lift = make_base_env(env_cfg, num_envs=1, dtype=torch.float64).total_lift
    cfg = TrainConfig(env=env_cfg)
    assert not cfg.sas.enabled
    return LoadedPolicy(PDController(gains, lift), cfg, "pd-as-policy", 0)


@pytest.mark.parametrize("gains", ["param_i", "param_iii"])
@pytest.mark.parametrize("scenario", list(AIRFRAME_SCENARIOS))
def test_pure_policy_reproducing_a_pd_law_gives_its_metrics(gains, scenario):
    sc = AIRFRAME_SCENARIOS[scenario]
    pd = PDBaseline(get_preset(gains), gains)
    _assert_same_result(evaluate(PolicyController(_pd_as_policy(gains)), sc), evaluate(pd, sc))


def test_end_of_training_scores_the_policy_on_the_training_airframe(checkpoint_writer, tmp_path):
    # a run trained on a larger airframe with more inertia and lift: the zero-residual
    # policy and the PD-III baseline of eval.json are both scored on that airframe, and agree
    env_cfg = EnvConfig(
        params=ParamsConfig(arm_length=0.8, inertia_x=0.012, inertia_y=0.012, total_lift=2.2)
    )
    ckpt = checkpoint_writer(tmp_path / "run" / "checkpoint.pt", scale=0.0, env=env_cfg)
    end_of_training(load_policy(ckpt), tmp_path / "run", plot=False)
    report = json.loads((tmp_path / "run" / "eval.json").read_text())
    for name, by_ctrl in report["scenarios"].items():
        policy, baseline = by_ctrl["ppo_dwc_pd-param_iii"], by_ctrl["pd-param_iii"]
        expected = to_jsonable(evaluate(PD3, SCENARIOS[name], env_cfg).summary())
        nominal = to_jsonable(evaluate(PD3, SCENARIOS[name]).summary())
        assert json.dumps(baseline, sort_keys=True) == json.dumps(expected, sort_keys=True)
        assert policy["aggregate"] == baseline["aggregate"], name
        assert baseline["aggregate"] != nominal["aggregate"], name


def test_control_effort_is_measured_from_the_airframes_hover_throttle():
    # hover = total_lift / 4 of the evaluated airframe (here 2.2 / 4 = 0.55, not Table 2's
    # 0.5); the effort is the mean squared deviation of the applied throttles from it
    env_cfg = EnvConfig(params=ParamsConfig(total_lift=2.2))
    res = evaluate(PD3, SCENARIOS["worst_case"], env_cfg)
    t = res.trajectories
    np.testing.assert_allclose(t.hover_throttle, 0.55, rtol=1e-6)
    assert t.alive.all()
    expected = ((t.applied_action - 0.55) ** 2).mean(axis=(1, 2))
    np.testing.assert_allclose(res.metrics["control_effort"], expected, rtol=1e-6)
