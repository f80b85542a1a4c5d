"""AttitudeEnv and the registration: Gymnasium's checker, make/make_vec, determinism."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from quadrl.gym import ENV_ID, AttitudeEnv, AttitudeVectorEnv

# an unbounded Box is honest here (the error of a terminated step leaves the envelope,
# and noise models may come): the checker's only complaint
INF_BOUNDS = "Box observation space m"


@pytest.mark.parametrize("sas", [None, "param_iii"], ids=["bare", "sas"])
def test_check_env_passes(sas):
    env = gym.make(ENV_ID, sas=sas, episode_length_s=0.2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    other = [str(w.message) for w in caught if INF_BOUNDS not in str(w.message)]
    assert not other, other


def test_make_and_make_vec_pass_keys_through():
    env = gym.make(f"quadrl.gym:{ENV_ID}", params={"arm_length": 0.5}, sas="param_i")
    assert isinstance(env.unwrapped, AttitudeEnv)
    assert env.unwrapped.vector.env_cfg.params.arm_length == 0.5
    np.testing.assert_array_equal(env.action_space.low, [-0.5] * 4)
    envs = gym.make_vec(ENV_ID, num_envs=3, episode_length_s=2.0, autoreset_mode="SameStep")
    assert isinstance(envs, AttitudeVectorEnv)
    assert envs.num_envs == 3 and envs.observation_space.shape == (3, 6)
    assert envs.env_cfg.episode_length_s == 2.0
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    with pytest.raises(ValueError, match="make_vec"):
        AttitudeEnv(num_envs=4)


def test_episode_matches_vector_env_and_ends_itself():
    env = AttitudeEnv(episode_length_s=0.1)
    vec = AttitudeVectorEnv(1, episode_length_s=0.1, autoreset_mode="Disabled")
    obs, info = env.reset(seed=5)
    vobs, _ = vec.reset(seed=5)
    np.testing.assert_array_equal(obs, vobs[0])
    assert info["attitude"].shape == (3,)
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = rng.uniform(0, 1, 4).astype(np.float32)
        obs, reward, term, trunc, info = env.step(a)
        vobs, vrew, vterm, vtrunc, _ = vec.step(a[None])
        assert isinstance(reward, float) and reward == vrew[0]
        np.testing.assert_array_equal(obs, vobs[0])
        assert (term, trunc) == (bool(vterm[0]), bool(vtrunc[0]))
    assert trunc  # 5 steps of 0.02 s
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        env.step(np.zeros(3, np.float32))


def test_stepping_an_ended_episode_asks_for_reset():
    # the message used to be the vector env's, naming its reset_mask option
    env = AttitudeEnv(episode_length_s=0.04)
    env.reset(seed=0)
    hover = np.full(4, 0.5, np.float32)
    env.step(hover)
    assert env.step(hover)[3]  # truncated after 2 steps
    with pytest.raises(RuntimeError, match=r"episode has ended .*: call reset\(\)$"):
        env.step(hover)
    env.reset()
    env.step(hover)
