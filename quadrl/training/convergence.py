"""A deterministic convergence evaluation run from inside training.

The training return moves in steps when episodes end in waves and mixes exploration noise
into the curve; this evaluation flies the policy's mean from a fixed set of start attitudes
(the same set in every run and at every call) for one full episode each, so two runs are
compared on the same task at every point of their curves.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from quadrl import keys
from quadrl.config import EnvConfig, SasConfig
from quadrl.envs.factory import make_env
from quadrl.policies import deterministic_policy


def fixed_starts(num: int, range_deg: float, seed: int) -> torch.Tensor:
    """``(num, 3)`` start attitudes (deg), uniform in ``+-range_deg`` per axis, drawn from
    a generator seeded with ``seed`` (independent of the run's seed)."""
    if num < 1:
        raise ValueError(f"eval.convergence_starts must be >= 1, got {num!r}")
    gen = torch.Generator().manual_seed(int(seed))
    return (2.0 * torch.rand(num, 3, generator=gen, dtype=torch.float64) - 1.0) * range_deg


class ConvergenceEvaluator:
    """Return and attitude error of the deterministic policy from fixed starts.

    Args:
        env_cfg: the training env's config (airframe, reward, episode length, start range);
            arm-length randomisation, staggering and normalisation are left out.
        sas_cfg: the training SAS.
        starts: number of start attitudes (>= 1).
        seed: seed of the start attitudes.
        device: torch device.

    Each call rolls every start for one episode (``episode_length_s``) without resets; a run
    that leaves the envelope gets the env's termination reward (penalty included) and
    nothing after. Returns ``eval_return`` (mean over starts of the episode return, Eq. 18
    with the training penalty) and ``eval_error_deg`` (mean over starts and steps of the
    attitude-error norm, counted as the envelope limit after leaving it).
    """

    def __init__(
        self,
        env_cfg: EnvConfig,
        sas_cfg: SasConfig,
        starts: int = 64,
        seed: int = 12345,
        device: str | torch.device = "cpu",
    ) -> None:
        cfg = replace(env_cfg, randomize_arm_length=None, randomize=None, stagger_start=False)
        self.attitudes = fixed_starts(starts, env_cfg.init_attitude_range_deg, seed)
        self.env = make_env(
            cfg,
            sas_cfg,
            device,
            seed=seed,
            track_returns=False,
            normalize=False,
            num_envs=starts,
            initial_attitude_deg=self.attitudes.float(),
            init_rate_range_deg=0.0,
            desired_attitude_range_deg=None,
        )
        self.num_steps = self.env.base_env.max_steps
        self.limit = math.radians(env_cfg.params.angle_limit_deg)

    @torch.no_grad()
    def __call__(self, actor: Any, obs_norm: dict[str, Any] | None = None) -> dict[str, float]:
        """Evaluate ``actor`` (its mean), with the observation normalisation ``obs_norm``
        of the training env (see :func:`quadrl.policies.deterministic_policy`)."""
        policy = deterministic_policy(actor, obs_norm)
        n = self.env.batch_size[0]
        alive = torch.ones(n, dtype=torch.bool, device=self.env.device)
        ret = torch.zeros(n, dtype=torch.float64, device=self.env.device)
        err = torch.zeros(n, dtype=torch.float64, device=self.env.device)
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            td = self.env.reset()
            for _ in range(self.num_steps):
                td = self.env.step(policy(td))
                nxt = td.get("next")
                ret += torch.where(alive, nxt.get("reward").reshape(n).double(), 0.0)
                e = (nxt.get(keys.ATTITUDE) - nxt.get(keys.DESIRED_ATTITUDE)).norm(dim=-1)
                alive = alive & ~nxt.get("terminated").reshape(n)
                err += torch.where(alive, e.double(), self.limit * math.sqrt(3.0))
                td = nxt
        return {
            "eval_return": float(ret.mean()),
            "eval_error_deg": math.degrees(float(err.mean()) / self.num_steps),
            "eval_crash_fraction": float((~alive).double().mean()),
        }
