"""Leaving the envelope must never pay (docs/deviations.md, row 8).

Every reward of Eq. (18) is negative, so without a penalty an early crash ends the stream
of negative rewards and beats staying in. From the same state, a trajectory that crashes
at step k must return less than the worst trajectory that stays in the envelope until
truncation. The worst in-envelope step reward is computed here by hand, independently of
the env: every error component at its largest, every rate at the 258 deg/s clamp.
"""

from __future__ import annotations

import math

import pytest
import torch
from torchrl.envs.utils import step_mdp

from quadrl import keys
from quadrl.envs import QuadrotorAttitudeEnv

HOVER = torch.full((1, 4), 0.5)
RATE_LIMIT = math.radians(258.0)


def worst_in_envelope_reward(desired_deg=(0.0, 0.0, 0.0), alpha=1.0, beta=0.01) -> float:
    """Most negative Eq. (18) reward with every |angle| <= 45 deg, every |rate| <= 258 deg/s."""
    err = math.radians(math.hypot(*(45.0 + abs(d) for d in desired_deg)))
    return -(alpha * err + beta * 3 * RATE_LIMIT**2)


def crash_at(k: int, env: QuadrotorAttitudeEnv) -> tuple[list[float], dict[str, bool]]:
    """Hover at 44 deg roll for k - 1 steps, then cross the 45 deg limit on step k.

    Returns the rewards of steps 1..k and the done flags of step k. On steps before k the
    rates are zero and the throttles equal, so the attitude stays at 44 deg; before step k
    the roll rate is set to 4 rad/s, which (explicit Euler) carries the angle to 48.6 deg.
    """
    td = env.reset()
    rewards = []
    for step in range(1, k + 1):
        if step == k:
            td.set(keys.RATES, torch.tensor([[4.0, 0.0, 0.0]]))
        td.set("action", HOVER.clone())
        td = env.step(td)
        rewards.append(float(td["next", "reward"]))
        flags = {f: bool(td["next", f]) for f in ("terminated", "truncated", "done")}
        if step < k:
            assert not flags["done"], f"left the envelope early, at step {step}"
        td = step_mdp(td)
    return rewards, flags


def discounted(rewards, gamma: float) -> float:
    return sum(gamma**j * r for j, r in enumerate(rewards))


def make_env(**kwargs) -> QuadrotorAttitudeEnv:
    defaults = {"initial_attitude_deg": (44.0, 0.0, 0.0), "episode_length_s": 5.0, "seed": 0}
    return QuadrotorAttitudeEnv(1, **{**defaults, **kwargs})


@pytest.mark.parametrize("gamma", [1.0, 0.99])
@pytest.mark.parametrize("k", [1, 2, 60, 249, 250])
def test_crashing_is_worse_than_the_worst_in_envelope_trajectory(k, gamma):
    env = make_env()
    horizon = env.max_steps
    assert horizon == 250  # 5 s at dt = 0.02 s
    rewards, flags = crash_at(k, env)
    assert flags["terminated"] and flags["done"]
    assert flags["truncated"] == (k == horizon)
    prefix = rewards[:-1]
    # Same prefix, then the worst reward allowed inside the envelope at every step left.
    stay = prefix + [worst_in_envelope_reward()] * (horizon - k + 1)
    assert discounted(rewards, gamma) < discounted(stay, gamma)
    # and worse than the actual alternative of hovering on to the end
    hover = prefix + [-math.radians(44.0)] * (horizon - k + 1)
    assert discounted(rewards, gamma) < discounted(hover, gamma)


@pytest.mark.parametrize("k", [1, 100])
def test_penalty_covers_a_nonzero_desired_attitude(k):
    desired = (10.0, -20.0, 5.0)
    env = make_env(desired_attitude_deg=desired)
    rewards, _ = crash_at(k, env)
    stay = rewards[:-1] + [worst_in_envelope_reward(desired)] * (env.max_steps - k + 1)
    for gamma in (1.0, 0.99):
        assert discounted(rewards, gamma) < discounted(stay, gamma)


def test_without_a_penalty_crashing_early_pays():
    # The pitfall the penalty exists for; shows that the comparison above can fail.
    rewards, _ = crash_at(1, make_env(termination_penalty=0.0))
    hover = [-math.radians(44.0)] * 250
    assert discounted(rewards, 0.99) > discounted(hover, 0.99)


def test_fixed_penalty_is_subtracted_once_on_the_crash_step():
    base, _ = crash_at(3, make_env(termination_penalty=0.0))
    fixed, _ = crash_at(3, make_env(termination_penalty=100.0))
    assert fixed[:2] == base[:2]
    assert fixed[2] == pytest.approx(base[2] - 100.0)


def test_automatic_penalty_value():
    # worst step reward (env's own bound, with max |desired| per axis) times the steps
    # left including the crash step
    env = make_env()
    base, _ = crash_at(10, make_env(termination_penalty=0.0))
    auto, _ = crash_at(10, env)
    w = math.sqrt(3) * math.radians(45.0) + 0.01 * 3 * RATE_LIMIT**2
    assert env.termination_penalty_per_step() == pytest.approx(w)
    assert auto[-1] == pytest.approx(base[-1] - w * (250 - 10 + 1), rel=1e-5)
