"""Env API misuse gives a clear error instead of a silent cast or a KeyError."""

from __future__ import annotations

import numpy as np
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


@pytest.mark.parametrize("seed", [1.5, "1", True, 2**64, -(2**63) - 1])
def test_a_seed_torch_would_truncate_or_overflow_is_refused(seed):
    # 1.5 used to seed as 1 (silently), 2**64 to fail inside torch's manual_seed
    with pytest.raises(ValueError, match=r"seed=.* is invalid: expected None or an int"):
        QuadrotorAttitudeEnv(num_envs=2, seed=seed)
    env = QuadrotorAttitudeEnv(num_envs=2, seed=0)
    with pytest.raises(ValueError, match=r"seed=.* is invalid"):
        env.set_seed(seed)


def test_seeds_at_the_ends_of_torchs_range_are_taken():
    for seed in (2**64 - 1, -(2**63), np.int64(7)):
        QuadrotorAttitudeEnv(num_envs=2, seed=seed).reset()


@pytest.mark.parametrize("dtype", [torch.int64, torch.bool, "float32"])
def test_a_non_floating_state_dtype_is_refused_at_construction(dtype):
    # int64 used to build and then fail in the first reset's uniform draw
    with pytest.raises(TypeError, match="dtype must be a floating torch.dtype"):
        QuadrotorAttitudeEnv(num_envs=2, dtype=dtype)


def test_params_of_the_wrong_type_are_refused():
    with pytest.raises(TypeError, match="params must be a QuadrotorParams"):
        QuadrotorAttitudeEnv(num_envs=2, params={"arm_length": 0.5})
    with pytest.raises(TypeError, match="nonideal must be a NonidealParams"):
        QuadrotorAttitudeEnv(num_envs=2, nonideal={"command_delay": 1})


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("initial_attitude_deg", "level"),
        ("initial_attitude_deg", [None, 0.0, 0.0]),
        ("initial_attitude_deg", [[1.0, 2.0, 3.0], [1.0]]),
        ("desired_attitude_deg", "abc"),
        ("init_attitude_range_deg", None),
    ],
)
def test_angles_that_are_not_numbers_are_refused_by_name(name, value):
    with pytest.raises(ValueError, match=rf"{name}=.* is invalid: expected"):
        QuadrotorAttitudeEnv(num_envs=2, **{name: value})
