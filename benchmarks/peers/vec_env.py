"""The attitude task as a plain batched torch env, for the peer PPO implementations.

Same dynamics as :class:`quadrl.envs.QuadrotorAttitudeEnv` (``quadrl.dynamics.integrate``
with the run's airframe) and the same semantics: observation
``[(attitude - desired) / angle_limit, rates / rate_limit]``, throttle clipped to [0, 1],
Eq. (18) reward, termination when any angle leaves the envelope with the env's automatic
penalty (:mod:`quadrl.envs.penalty`, imported), truncation after ``max_steps``, and
uniform random starts. No TensorDict: one call per step returns plain tensors, and done envs
are reset in place (the pre-reset observation is returned for value bootstrapping).
``check_against_quadrl`` asserts that a step matches the quadrl env's.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict
from torch import Tensor

from quadrl.config import EnvConfig
from quadrl.dynamics import DynamicsCoefficients, integrate
from quadrl.envs.factory import make_base_env, make_params
from quadrl.envs.penalty import automatic_penalty, worst_step_reward


class BatchedAttitudeEnv:
    """``num_envs`` quadrotors; ``step(throttle)`` -> (obs, reward, terminated, truncated,
    final_obs), all ``(N, ...)``; ``final_obs`` is the observation before auto-reset.

    Args:
        cfg: the run's env config (airframe, reward weights, episode length, start range).
        num_envs: batch size N (defaults to ``cfg.num_envs``).
        seed: seed of the env's own generator (starts).
    """

    def __init__(self, cfg: EnvConfig, num_envs: int | None = None, seed: int = 0) -> None:
        if cfg.termination_penalty is not None or cfg.desired_attitude_range_deg is not None:
            raise ValueError(
                "the peer env supports only the default automatic penalty and a fixed target"
            )
        if cfg.randomize_arm_length is not None or cfg.init_rate_range_deg != 0:
            raise ValueError("the peer env supports neither randomised airframes nor initial rates")
        if cfg.action_rate_penalty != 0 or cfg.hover_penalty != 0 or cfg.randomize is not None:
            raise ValueError(
                "the peer env supports neither env.action_rate_penalty, env.hover_penalty "
                "nor env.randomize"
            )
        self.n = num_envs or cfg.num_envs
        self.p = make_params(cfg.params)
        self.c = DynamicsCoefficients.from_params(self.p)
        self.alpha, self.beta = cfg.alpha, cfg.beta
        self.max_steps = max(1, round(cfg.episode_length_s / self.p.dt))
        self.init_range = math.radians(cfg.init_attitude_range_deg)
        self.desired = torch.deg2rad(torch.tensor(cfg.desired_attitude_deg)).expand(self.n, 3)
        max_desired = float(self.desired.abs().max())
        self.worst_step_reward = worst_step_reward(
            self.alpha, self.beta, self.p.angle_limit, self.p.rate_limit, max_desired
        )
        self.gen = torch.Generator().manual_seed(seed)
        self.attitude = torch.zeros(self.n, 3)
        self.rates = torch.zeros(self.n, 3)
        self.steps = torch.zeros(self.n, dtype=torch.int64)

    def observe(self, attitude: Tensor, rates: Tensor) -> Tensor:
        return torch.cat(
            ((attitude - self.desired) / self.p.angle_limit, rates / self.p.rate_limit), -1
        )

    def _draw(self, k: int) -> Tensor:
        return (2.0 * torch.rand(k, 3, generator=self.gen) - 1.0) * self.init_range

    def reset(self) -> Tensor:
        self.attitude = self._draw(self.n)
        self.rates = torch.zeros(self.n, 3)
        self.steps.zero_()
        return self.observe(self.attitude, self.rates)

    def transition(self, attitude: Tensor, rates: Tensor, steps: Tensor, throttle: Tensor):
        """One step without reset: (attitude, rates, steps, reward, terminated, truncated)."""
        p = self.p
        attitude, rates = integrate(
            attitude,
            rates,
            throttle.clamp(0.0, 1.0),
            self.c,
            p.dt,
            p.rate_limit,
            p.integrator,
            p.substeps,
        )
        error = attitude - self.desired
        reward = -self.alpha * error.norm(dim=-1) - self.beta * rates.square().sum(-1)  # Eq. 18
        steps = steps + 1
        terminated = (attitude.abs() > p.angle_limit).any(-1)
        truncated = steps >= self.max_steps
        penalty = automatic_penalty(self.worst_step_reward, self.max_steps, steps, reward.dtype)
        reward = reward - terminated * penalty
        return attitude, rates, steps, reward, terminated, truncated

    def step(self, throttle: Tensor):
        self.attitude, self.rates, self.steps, reward, term, trunc = self.transition(
            self.attitude, self.rates, self.steps, throttle
        )
        final_obs = self.observe(self.attitude, self.rates)
        done = term | trunc
        obs = final_obs
        if bool(done.any()):
            d = done.unsqueeze(-1)
            self.attitude = torch.where(d, self._draw(self.n), self.attitude)
            self.rates = torch.where(d, 0.0, self.rates)
            self.steps = torch.where(done, 0, self.steps)
            obs = self.observe(self.attitude, self.rates)
        return obs, reward, term, trunc, final_obs


def check_against_quadrl(cfg: EnvConfig, n: int = 256, steps: int = 300, seed: int = 0) -> None:
    """Assert that rewards, terminations, truncations and observations match
    ``QuadrotorAttitudeEnv`` on the same starts and random throttles (no resets involved)."""
    g = torch.Generator().manual_seed(seed)
    start_deg = (2 * torch.rand(n, 3, generator=g) - 1) * cfg.init_attitude_range_deg
    ref = make_base_env(cfg, num_envs=n, seed=seed, initial_attitude_deg=start_deg)
    peer = BatchedAttitudeEnv(cfg, num_envs=n, seed=seed)
    td = ref.reset()
    att, rates = torch.deg2rad(start_deg), torch.zeros(n, 3)
    count = torch.zeros(n, dtype=torch.int64)
    if not torch.allclose(td["observation"], peer.observe(att, rates), atol=1e-6):
        raise AssertionError("peer env: initial observations differ from quadrl's")
    for _ in range(steps):
        action = torch.rand(n, 4, generator=g) * 1.2 - 0.1  # also outside [0, 1]
        out = ref.step(TensorDict({**td.to_dict(), "action": action}, batch_size=[n]))["next"]
        att, rates, count, reward, term, trunc = peer.transition(att, rates, count, action)
        for name, a, b in (
            ("reward", out["reward"].squeeze(-1), reward),
            ("terminated", out["terminated"].squeeze(-1), term),
            ("truncated", out["truncated"].squeeze(-1), trunc),
            ("observation", out["observation"], peer.observe(att, rates)),
        ):
            if not torch.allclose(a.float(), b.float(), rtol=1e-5, atol=1e-4):
                raise AssertionError(f"peer env: {name} differs from quadrl's")
        td = out
