"""Observation normalisation (TorchRL VecNorm) and DISC's return-based reward scaling."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from quadrl.config import EnvConfig, SasConfig
from quadrl.envs.factory import make_env
from quadrl.transforms.normalization import ObservationNormalizer, ReturnScaling


def test_return_scaling_matches_a_hand_rollout():
    # 2 envs, gamma 0.5, rewards r_t; R_t = 0.5 R_{t-1} + r_t (env 1 ends after step 1)
    # and r'_t = clip(r_t / sqrt(var(all R so far) + eps), +-10)
    t = ReturnScaling(2, gamma=0.5, clip=10.0, eps=1e-8)
    rewards = [torch.tensor([[1.0], [2.0]]), torch.tensor([[3.0], [-1.0]])]
    dones = [torch.tensor([[False], [True]]), torch.tensor([[False], [False]])]
    seen, ret = [], np.zeros(2)
    for r, d in zip(rewards, dones, strict=True):
        ret = 0.5 * ret + r.numpy().ravel()
        seen += ret.tolist()
        want = np.clip(r.numpy().ravel() / math.sqrt(np.var(seen) + 1e-8), -10, 10)
        ret = np.where(d.numpy().ravel(), 0.0, ret)
        nxt = TensorDict({"reward": r.clone(), "done": d}, [2])
        out = t._step(TensorDict({}, [2]), nxt)
        np.testing.assert_allclose(out["reward"].numpy().ravel(), want, rtol=1e-6)
    assert float(t.count) == 4 and t.ret[1].item() == pytest.approx(-1.0)


def test_return_scaling_starts_a_reset_episode_at_zero_return():
    # a partial reset (the "_reset" rows) and a full reset zero the tracked return even of
    # envs whose episode had not ended (SB3's VecNormalize does the same)
    t = ReturnScaling(3, gamma=0.5)
    t._step(
        TensorDict({}, [3]),
        TensorDict({"reward": torch.ones(3, 1), "done": torch.zeros(3, 1, dtype=torch.bool)}, [3]),
    )
    assert t.ret.flatten().tolist() == [1.0, 1.0, 1.0]
    mask = torch.tensor([[True], [False], [False]])
    out = t._reset(TensorDict({"_reset": mask}, [3]), TensorDict({}, [3]))
    assert out.batch_size == (3,) and t.ret.flatten().tolist() == [0.0, 1.0, 1.0]
    t._reset(TensorDict({}, [3]), TensorDict({}, [3]))
    assert t.ret.flatten().tolist() == [0.0, 0.0, 0.0]


def test_training_env_normalises_and_the_stats_are_in_the_state_dict():
    cfg = EnvConfig(num_envs=32, obs_norm=True, reward_scaling=True)
    env = make_env(cfg, SasConfig(), seed=0)
    torch.manual_seed(0)  # the random actions
    td = env.rollout(20, break_when_any_done=False)
    obs = td["next", "observation"]
    assert float(obs.abs().max()) <= 10.0
    state = env.transform.state_dict()
    assert any(k.endswith(".ret") for k in state)  # ReturnScaling's per-env returns
    (extra,) = [v for k, v in state.items() if k.endswith("_extra_state")]  # VecNorm's stats
    assert {"loc", "var", "count"} <= {k.split(".")[0] for k in extra}, list(extra)
    # the raw reward is still what RewardSum adds up
    raw_env = make_env(EnvConfig(num_envs=32), SasConfig(), seed=0)
    torch.manual_seed(0)
    raw = raw_env.rollout(20, break_when_any_done=False)
    torch.testing.assert_close(td["next", "episode_reward"], raw["next", "episode_reward"])
    assert not torch.allclose(td["next", "reward"], raw["next", "reward"])


def test_observation_normalizer_rejects_a_zero_scale():
    with pytest.raises(ValueError, match="scale"):
        ObservationNormalizer(torch.zeros(6), torch.zeros(6), 10.0)
