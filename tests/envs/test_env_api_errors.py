"""Env API misuse gives a clear error instead of a silent cast or a KeyError."""

from __future__ import annotations

import pytest
import torch

from quadrl.envs import QuadrotorAttitudeEnv


@pytest.mark.parametrize("dtype", [torch.int64, torch.bool, torch.uint8])
def test_integer_and_bool_actions_are_rejected(dtype):
    env = QuadrotorAttitudeEnv(num_envs=3, seed=0)
    td = env.reset()
    td["action"] = torch.ones(3, 4, dtype=dtype)  # 1 as int would have meant full throttle
    with pytest.raises(TypeError, match="floating tensor"):
        env.step(td)


def test_step_before_reset_says_so():
    env = QuadrotorAttitudeEnv(num_envs=2, seed=0)
    with pytest.raises(RuntimeError, match=r"step\(\) before reset\(\)"):
        env.step(env.full_action_spec.zero().set("action", torch.full((2, 4), 0.5)))


def test_float_actions_still_step():
    env = QuadrotorAttitudeEnv(num_envs=2, seed=0)
    td = env.reset()
    td["action"] = torch.full((2, 4), 0.5)
    assert env.step(td)["next", "observation"].shape == (2, 6)
