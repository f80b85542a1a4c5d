"""The SB3 adapter: terminal observations, truncation flags, seeding; the example (slow)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is in the dev extra")

from quadrl.gym import AttitudeVectorEnv  # noqa: E402
from quadrl.gym.sb3 import SB3VecEnv, sb3_vec_env  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def test_infos_carry_terminal_observation_and_truncation_flag():
    task = {"episode_length_s": 0.1, "init_attitude_range_deg": 44.0, "init_rate_range_deg": 200}
    venv = sb3_vec_env(8, symmetric=False, **task)
    ref = AttitudeVectorEnv(8, autoreset_mode="SameStep", **task)
    venv.seed(11)
    np.testing.assert_array_equal(venv.reset(), ref.reset(seed=11)[0])
    rng = np.random.default_rng(0)
    kinds = set()
    for _ in range(12):
        a = rng.uniform(0, 1, (8, 4)).astype(np.float32)
        venv.step_async(a)
        obs, reward, done, infos = venv.step_wait()
        r_obs, r_rew, r_term, r_trunc, r_info = ref.step(a)
        np.testing.assert_array_equal(obs, r_obs)
        np.testing.assert_array_equal(reward, r_rew)
        np.testing.assert_array_equal(done, r_term | r_trunc)
        for i, info in enumerate(infos):
            if not done[i]:
                assert info == {}
                continue
            np.testing.assert_array_equal(info["terminal_observation"], r_info["final_obs"][i])
            assert info["TimeLimit.truncated"] == bool(r_trunc[i] and not r_term[i])
            kinds.add(info["TimeLimit.truncated"])
    assert kinds == {True, False}  # both a time limit and a crash were seen


def test_symmetric_actions_map_to_throttle():
    venv = sb3_vec_env(2, init_attitude_range_deg=0.0)
    assert venv.action_space.low.tolist() == [-1.0] * 4 and venv.action_space.dtype == np.float32
    venv.reset()
    venv.step_async(np.array([[-1, -1, 1, 1], [0, 0, 0, 0]], np.float32))
    venv.step_wait()
    raw = venv.env.unwrapped.tensordict["applied_action"].numpy()
    np.testing.assert_allclose(raw, [[0, 0, 1, 1], [0.5] * 4])


def test_needs_same_step_autoreset():
    with pytest.raises(ValueError, match="SameStep"):
        SB3VecEnv(AttitudeVectorEnv(2))


def test_ppo_learns_a_few_updates_on_it():
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", sb3_vec_env(64), n_steps=8, batch_size=128, n_epochs=1, seed=0)
    model.learn(total_timesteps=2 * 64 * 8)
    assert model.num_timesteps == 1024


@pytest.mark.slow
def test_example_reaches_benchmark_threshold():
    spec = importlib.util.spec_from_file_location("sb3_example", ROOT / "examples/sb3_ppo.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["sb3_example"] = module
    spec.loader.exec_module(module)
    result = module.main(["--max-frames", "3000000"])
    assert result["passed"], result["last"]
