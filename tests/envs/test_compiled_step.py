"""``compile_step``: the compiled step kernel against the eager one (issue 8)."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from quadrl import keys
from quadrl.config import ConfigError, EnvConfig
from quadrl.envs import QuadrotorAttitudeEnv
from quadrl.envs.attitude import transition


def test_compile_step_must_be_a_bool():
    with pytest.raises(TypeError, match="compile_step"):
        QuadrotorAttitudeEnv(4, compile_step="yes")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="env.compile"):
        EnvConfig(compile="yes")  # type: ignore[arg-type]


def test_env_compile_reaches_the_env_the_factory_builds():
    from quadrl.envs.factory import make_base_env

    assert make_base_env(EnvConfig(compile=True), num_envs=2).compile_step is True
    assert make_base_env(EnvConfig(), num_envs=2).compile_step is False


def test_the_eager_step_is_the_transition_function():
    # the env's step arithmetic is transition() itself (the function compile_step compiles)
    env = QuadrotorAttitudeEnv(8, seed=0)
    td = env.reset()
    action = torch.rand(8, 4, generator=torch.Generator().manual_seed(0))
    out = env.step(td.set("action", action))["next"]
    p = env.params
    ref = transition(
        td[keys.ATTITUDE],
        td[keys.RATES],
        action.clamp(0, 1),
        td[keys.DESIRED_ATTITUDE],
        td[keys.STEP_COUNT],
        env.coefficients,
        None,
        env._obs_scale,
        dt=p.dt,
        rate_limit=p.rate_limit,
        integrator=p.integrator,
        substeps=p.substeps,
        alpha=env.alpha,
        beta=env.beta,
        angle_limit=p.angle_limit,
        max_steps=env.max_steps,
    )
    assert torch.equal(out[keys.ATTITUDE], ref[0]) and torch.equal(out[keys.RATES], ref[1])
    assert torch.equal(out[keys.OBSERVATION], ref[7])


def _run(env: QuadrotorAttitudeEnv, steps: int, seed: int) -> list[TensorDict]:
    gen = torch.Generator().manual_seed(seed)
    td, outs = env.reset(), []
    for _ in range(steps):
        # throttles past [0, 1] on both sides: saturation, crashes and partial resets
        td.set("action", torch.rand(env.num_envs, 4, generator=gen) * 1.4 - 0.2)
        out, td = env.step_and_maybe_reset(td)
        outs.append(out["next"].clone())
    return outs


@pytest.mark.slow
@pytest.mark.parametrize(
    "kwargs",
    [
        {},  # the paper's model: the observation is in the kernel
        {"randomize": {"arm_length": (0.2, 0.6)}, "observe_action": True},
    ],
    ids=["paper", "randomised-observe-action"],
)
def test_compiled_step_gives_the_eager_outputs(kwargs):
    n, steps = 256, 40
    eager = QuadrotorAttitudeEnv(n, seed=3, **kwargs)
    compiled = QuadrotorAttitudeEnv(n, seed=3, compile_step=True, **kwargs)
    crashed = 0
    for a, b in zip(_run(eager, steps, 1), _run(compiled, steps, 1), strict=True):
        for key in ("done", "terminated", "truncated", keys.STEP_COUNT):
            assert torch.equal(a[key], b[key]), key
        # fused float kernels round differently: equal to a few float32 ulp, not bitwise
        for key in (keys.ATTITUDE, keys.RATES, keys.OBSERVATION, "reward"):
            torch.testing.assert_close(b[key], a[key], rtol=1e-5, atol=1e-5)
        crashed += int(a["terminated"].sum())
        # the states are carried from each env's own outputs: rounding must not build up
        # into different trajectories over the steps (they stay within float noise)
    assert crashed > 0  # the penalty and partial resets were exercised
    assert compiled._transition is not transition  # it ran compiled
