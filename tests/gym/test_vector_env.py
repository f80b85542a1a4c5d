"""AttitudeVectorEnv: equals the torch env's rollout, autoreset modes, config keys, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode

from quadrl import keys
from quadrl.config import ConfigError, EnvConfig, SasConfig
from quadrl.envs.factory import make_env
from quadrl.gym import AttitudeVectorEnv, sas_config

N, T = 16, 40
# 8-step episodes from wide starts under random throttles: both truncations and
# terminations happen, at different steps in different envs
TASK = {"episode_length_s": 0.16, "init_attitude_range_deg": 44.0, "init_rate_range_deg": 200.0}


def random_actions(space_low: float, space_high: float, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    # also outside the box, to check that both sides saturate alike
    span = space_high - space_low
    return rng.uniform(space_low - 0.1 * span, space_high + 0.1 * span, (T, N, 4)).astype(
        np.float32
    )


def torch_rollout(sas: str | None, actions: np.ndarray, seed: int):
    env = make_env(EnvConfig(num_envs=N, **TASK), sas_config(sas), seed=seed, track_returns=False)
    it = iter(torch.from_numpy(actions))

    def policy(td):
        return td.set("action", next(it))

    with torch.no_grad():
        return env.rollout(T, policy, break_when_any_done=False)


@pytest.mark.parametrize("sas", [None, "param_iii"], ids=["bare", "sas"])
def test_same_step_batch_equals_torch_rollout(sas):
    envs = AttitudeVectorEnv(N, sas=sas, autoreset_mode="SameStep", **TASK)
    low, high = float(envs.single_action_space.low[0]), float(envs.single_action_space.high[0])
    actions = random_actions(low, high)
    ref = torch_rollout(sas, actions, seed=7)
    obs, _ = envs.reset(seed=7)
    np.testing.assert_array_equal(obs, ref[:, 0]["observation"].numpy())
    ends = 0
    for t in range(T):
        obs, reward, term, trunc, info = envs.step(actions[t])
        nxt = ref[:, t]["next"]
        np.testing.assert_array_equal(reward, nxt["reward"].squeeze(-1).double().numpy())
        np.testing.assert_array_equal(term, nxt["terminated"].squeeze(-1).numpy())
        np.testing.assert_array_equal(trunc, nxt["truncated"].squeeze(-1).numpy())
        done = term | trunc
        if t + 1 < T:  # the observation the next step starts from (reset where done)
            np.testing.assert_array_equal(obs, ref[:, t + 1]["observation"].numpy())
        np.testing.assert_array_equal(info[keys.ATTITUDE][~done], nxt["attitude"].numpy()[~done])
        if done.any():
            ends += int(done.sum())
            np.testing.assert_array_equal(info["_final_obs"], done)
            np.testing.assert_array_equal(info["final_obs"][done], nxt["observation"].numpy()[done])
            np.testing.assert_array_equal(
                info["final_info"][keys.RATES][done], nxt["rates"].numpy()[done]
            )
        else:
            assert "final_obs" not in info
    assert ends >= N and ref["next", "terminated"].any() and ref["next", "truncated"].any()


def test_next_step_autoreset_on_termination_and_truncation():
    same = AttitudeVectorEnv(N, autoreset_mode=AutoresetMode.SAME_STEP, **TASK)
    nxt = AttitudeVectorEnv(N, **TASK)
    assert nxt.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    actions = random_actions(0.0, 1.0)
    same.reset(seed=3)
    nxt.reset(seed=3)
    pending = np.zeros(N, bool)  # ended on the previous step of `nxt`
    fresh = np.ones(N, bool)  # no episode of this env has ended in either env yet
    seen = {"terminated": 0, "truncated": 0}
    for t in range(T):
        a = actions[t].copy()
        a[pending] = np.nan  # the action of an env being reset must be ignored
        o2, r2, te2, tr2, i2 = nxt.step(a)
        o1, r1, te1, tr1, i1 = same.step(actions[t])
        if pending.any():
            assert (r2[pending] == 0).all() and not te2[pending].any() and not tr2[pending].any()
            # a reset state: inside the start range, step count restarted
            start = np.deg2rad(TASK["init_attitude_range_deg"])
            assert (np.abs(i2[keys.ATTITUDE][pending]) <= start + 1e-6).all()
        # until an env's first end both modes run the same episode (the ending step
        # shows the final observation in NEXT_STEP, the reset one in SAME_STEP)
        done1 = te1 | tr1
        expect = o1.copy()
        if done1.any():
            expect[done1] = i1["final_obs"][done1]
        np.testing.assert_array_equal(o2[fresh], expect[fresh])
        np.testing.assert_array_equal(r2[fresh], r1[fresh])
        np.testing.assert_array_equal((te2 | tr2)[fresh], done1[fresh])
        seen["terminated"] += int(te2.sum())
        seen["truncated"] += int(tr2.sum())
        fresh &= ~(te1 | tr1)
        pending = te2 | tr2
    assert seen["terminated"] > 0 and seen["truncated"] > 0


def test_next_step_shows_final_then_reset_observation():
    # hover throttle from small starts: all envs truncate together after 5 steps
    task = {"episode_length_s": 0.1, "init_attitude_range_deg": 5.0, "init_rate_range_deg": 20.0}
    same = AttitudeVectorEnv(4, autoreset_mode="SameStep", **task)
    nxt = AttitudeVectorEnv(4, autoreset_mode="NextStep", **task)
    same.reset(seed=0)
    nxt.reset(seed=0)
    hover = np.full((4, 4), 0.5, np.float32)
    for _ in range(4):
        np.testing.assert_array_equal(same.step(hover)[0], nxt.step(hover)[0])
    o1, _, _, tr1, i1 = same.step(hover)
    o2, _, _, tr2, _ = nxt.step(hover)
    assert tr1.all() and tr2.all()
    np.testing.assert_array_equal(o2, i1["final_obs"])  # NEXT_STEP: the final observation
    o3, r3, te3, tr3, _ = nxt.step(np.full((4, 4), np.nan, np.float32))  # ignored
    np.testing.assert_array_equal(o3, o1)  # ... then the reset one, with reward 0
    assert (r3 == 0).all() and not te3.any() and not tr3.any()
    for t in range(5):  # the next episode starts from the reset state, not one step on
        o1, _, _, tr1, i1 = same.step(hover)
        o2, _, _, tr2, _ = nxt.step(hover)
        np.testing.assert_array_equal(o2, o1 if t < 4 else i1["final_obs"])
        np.testing.assert_array_equal(tr2, tr1)
    assert tr2.all()


def test_disabled_mode_needs_masked_reset():
    envs = AttitudeVectorEnv(3, autoreset_mode="Disabled", episode_length_s=0.04)
    obs0, _ = envs.reset(seed=0)
    hover = np.full((3, 4), 0.5, np.float32)
    envs.step(hover)
    *_, trunc, _ = envs.step(hover)
    assert trunc.all()
    with pytest.raises(RuntimeError, match="reset_mask"):
        envs.step(hover)
    mask = np.array([True, False, True])
    obs, info = envs.reset(options={"reset_mask": mask})
    with pytest.raises(RuntimeError, match=r"envs \[1\] ended"):
        envs.step(hover)
    envs.reset(options={"reset_mask": ~mask})
    envs.step(hover)
    with pytest.raises(TypeError, match="reset_mask"):
        envs.reset(options={"reset_mask": [True, False, True]})
    with pytest.raises(ValueError, match="at least one"):
        envs.reset(options={"reset_mask": np.zeros(3, bool)})


def test_every_env_config_key_passes_through():
    envs = AttitudeVectorEnv(
        2,
        desired_attitude_deg=[10.0, -5.0, 0.0],
        init_attitude_range_deg=0.0,
        params={"arm_length": 0.6, "angle_limit_deg": 30.0},
        alpha=0.0,
        beta=0.0,
        termination_penalty=0.0,
    )
    obs, info = envs.reset(seed=0)
    limit = np.deg2rad(30.0)
    np.testing.assert_allclose(obs[:, :3], -np.deg2rad([[10.0, -5.0, 0.0]] * 2) / limit, 1e-6)
    base = envs.torch_env.base_env
    assert float(base.arm_length[0]) == pytest.approx(0.6)
    _, reward, *_ = envs.step(np.full((2, 4), 0.5, np.float32))
    assert (reward == 0).all()  # alpha = beta = 0
    # a whole EnvConfig as the starting point, keys on top of it
    cfg = EnvConfig(num_envs=5, episode_length_s=1.0)
    e2 = AttitudeVectorEnv(2, env_cfg=cfg, beta=0.5)
    assert e2.env_cfg.episode_length_s == 1.0 and e2.env_cfg.beta == 0.5
    assert e2.env_cfg.num_envs == 2


def test_sas_option_sets_residual_action_space():
    envs = AttitudeVectorEnv(2, sas="param_ii")
    assert envs.action_space.shape == (2, 4)
    np.testing.assert_array_equal(envs.single_action_space.low, [-0.5] * 4)
    custom = AttitudeVectorEnv(
        2, sas={"name": "mine", "k_p": [-1.0, -1.0, -1.0], "k_d": [0, 0, 0], "residual_limit": 0.2}
    )
    np.testing.assert_allclose(custom.single_action_space.high, [0.2] * 4)
    assert AttitudeVectorEnv(1, sas=SasConfig()).single_action_space.low[0] == 0.0


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"episode_lenght_s": 1.0}, ConfigError, "episode_lenght_s"),
        ({"params": {"arm_lenght": 1.0}}, ConfigError, "arm_lenght"),
        ({"alpha": -1.0}, ConfigError, "env.alpha"),
        ({"sas": "param_iv"}, ConfigError, "param_iv"),
        ({"sas": {"name": "x", "k_p": [1.0]}}, ConfigError, "sas.k_p"),
        ({"autoreset_mode": "sometimes"}, ValueError, "autoreset_mode"),
    ],
)
def test_bad_config_is_one_line_error(kwargs, error, match):
    with pytest.raises(error, match=match) as err:
        AttitudeVectorEnv(2, **kwargs)
    assert "\n" not in str(err.value)


def test_bad_step_input():
    envs = AttitudeVectorEnv(2)
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.zeros((2, 4), np.float32))
    with pytest.raises(ValueError, match="one int"):
        envs.reset(seed=[1, 2])
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(2, 4\)"):
        envs.step(np.zeros((2, 3), np.float32))
    bad = np.zeros((2, 4), np.float32)
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"NaN or inf \(env indices \[1\]\)"):
        envs.step(bad)
    with pytest.raises(ValueError, match="num_envs"):
        AttitudeVectorEnv(0)


@pytest.mark.parametrize("extra", [{"history": 3}, {"history": 2, "observe_action": True}])
def test_next_step_keeps_the_frame_history_of_the_fresh_episode(extra):
    # NEXT_STEP steps an ended env once more and drops the result: CatFrames' buffer used
    # to keep that dropped frame, so every later episode began with a wrong history
    task = {"episode_length_s": 0.1, "init_attitude_range_deg": 5.0, **extra}
    task["init_rate_range_deg"] = 20.0
    same = AttitudeVectorEnv(3, autoreset_mode="SameStep", **task)
    nxt = AttitudeVectorEnv(3, autoreset_mode="NextStep", **task)
    same.reset(seed=0)
    nxt.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(3):  # episodes of 5 steps, all envs together
        for t in range(5):
            a = rng.uniform(0.4, 0.6, (3, 4)).astype(np.float32)
            o1, r1, _, tr1, i1 = same.step(a)
            o2, r2, _, tr2, _ = nxt.step(a)
            np.testing.assert_array_equal(o2, i1["final_obs"] if t == 4 else o1)
            np.testing.assert_array_equal(r2, r1)
        assert tr2.all()
        o3, r3, *_ = nxt.step(a)  # the ignored step: the reset observation
        np.testing.assert_array_equal(o3, o1)


def test_next_step_ignored_step_that_ends_does_not_reset_the_env_again():
    # One-step episodes: every step ends, so the ignored step after an end ends as well.
    # That step's env must not be reset a second time: the redraw put another randomised
    # arm length (the physics' own) under the state of the reset shown.
    from quadrl.envs.attitude import QuadrotorParams

    n = 8
    env = AttitudeVectorEnv(
        n,
        autoreset_mode="NextStep",
        episode_length_s=QuadrotorParams().dt,
        randomize_arm_length=[0.2, 1.0],
    )
    env.reset(seed=0)
    base = env.torch_env.base_env
    action = np.full((n, 4), 0.5, np.float32)
    for t in range(6):
        _, _, terminated, truncated, _ = env.step(action)
        if t % 2 == 0:  # the ending step: every env truncates
            assert truncated.all()
            continue
        assert not (terminated | truncated).any()  # the ignored step
        shown = env._td.get(keys.ARM_LENGTH).squeeze(-1)
        torch.testing.assert_close(shown, base.arm_length.to(shown.dtype))
