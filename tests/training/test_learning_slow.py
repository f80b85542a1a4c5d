"""Learning to a threshold (slow: minutes on 2 cores). Run with ``pytest -m slow``."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from quadrl.policies import load_policy
from quadrl.training.loop import train
from quadrl.training.run import prepare


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0])
def test_ppo_reaches_tracking_mae_below_one_degree(compose_cfg, tmp_path, seed):
    cfg = compose_cfg(
        "algo=ppo",
        "logger=csv",
        "progress=false",
        "eval.enabled=false",
        "collector.total_frames=3_014_656",  # 92 iterations
        f"seed={seed}",
    )
    typed, container, _ = prepare(cfg)
    train(typed, tmp_path, container)
    loaded = load_policy(tmp_path)
    env = loaded.make_env(1, initial_attitude_deg=[-30.0, -20.0, -10.0], episode_length_s=10.0)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(500, loaded.policy, break_when_any_done=False)
    assert not bool(td["next", "terminated"].any())
    error_deg = torch.rad2deg(td["next", "attitude"] - td["next", "desired_attitude"])[0]
    mae = error_deg[-100:].abs().mean(0)  # last 2 s, per axis
    assert bool((mae < 1.0).all()), mae
