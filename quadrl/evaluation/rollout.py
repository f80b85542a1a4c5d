"""One batched, deterministic rollout per (controller, scenario).

All R runs of a scenario are one env with ``num_envs = R`` and a per-env arm-length tensor.
Runs are never reset: a run that leaves the +-45 deg envelope keeps being simulated to the
end (the env's ``terminated`` flag is only recorded), and its ``alive`` mask is False from
the first sample outside the envelope on; metrics then ignore or reject those samples
(:mod:`quadrl.results.metrics`). Initial rates are zero, the target is fixed, and neither
the arm length nor the target is randomised, whatever the env config says.

The rollout runs in float64 by default (the env state and a trained policy's weights), so
that a run's numbers do not depend on which other runs share its batch: in float32 the
batched MLP's round-off differs with the batch size (about 1e-7 relative), which an
unstable or uncontrolled run amplifies. ``dtype=torch.float32`` reproduces the training
numerics instead.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from quadrl import keys
from quadrl.config import EnvConfig
from quadrl.evaluation.controllers import EvalController
from quadrl.evaluation.scenarios import ScenarioConfig, ScenarioRuns, expand
from quadrl.results.io import Trajectories
from quadrl.results.scoring import EvalResult, MetricOptions, compute_metrics


def rollout(env: EnvBase, policy: TensorDictModuleBase, num_steps: int) -> dict[str, torch.Tensor]:
    """Step ``env`` with ``policy`` for ``num_steps`` steps from one reset, never resetting.

    Runs under ``torch.no_grad()`` and ``ExplorationType.DETERMINISTIC`` (a stochastic actor
    acts with its mean).

    Returns:
        ``attitude``, ``rates``, ``desired_attitude`` ``(N, num_steps + 1, 3)`` rad and
        rad/s; ``applied_action`` ``(N, num_steps, 4)`` and, where the env has a delay
        or lag, ``commanded_action`` ``(N, num_steps, 4)``; ``alive``
        ``(N, num_steps + 1)`` bool (False from the first sample outside the envelope on).
    """
    state_keys = (keys.ATTITUDE, keys.RATES, keys.DESIRED_ATTITUDE)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td: TensorDictBase = env.reset()
        states = {k: [td.get(k)] for k in state_keys}
        applied, commanded = [], []
        alive = [torch.ones(env.batch_size, dtype=torch.bool, device=env.device)]
        for _ in range(num_steps):
            td = env.step(policy(td))
            nxt = td.get("next")
            for k in state_keys:
                states[k].append(nxt.get(k))
            applied.append(nxt.get(keys.APPLIED_ACTION))
            cmd = nxt.get(keys.COMMANDED_ACTION, None)
            if cmd is not None:
                commanded.append(cmd)
            alive.append(alive[-1] & ~nxt.get("terminated").reshape(env.batch_size))
            td = nxt  # the next state; no reset, whatever "done" says
    out = {k: torch.stack(v, dim=1) for k, v in states.items()}
    out[keys.APPLIED_ACTION] = torch.stack(applied, dim=1)
    if commanded:
        out[keys.COMMANDED_ACTION] = torch.stack(commanded, dim=1)
    out["alive"] = torch.stack(alive, dim=1)
    return out


def build_env(
    controller: EvalController,
    env_cfg: EnvConfig,
    runs: ScenarioRuns,
    device: str | torch.device = "cpu",
    seed: int = 0,
    dtype: torch.dtype = torch.float64,
) -> EnvBase:
    """The controller's env with one env per run of the expanded scenario."""
    overrides: dict[str, Any] = {
        "dtype": dtype,
        "initial_attitude_deg": torch.as_tensor(runs.initial_attitude_deg, dtype=dtype),
        "desired_attitude_deg": runs.desired_attitude_deg.tolist(),
        "desired_attitude_range_deg": None,
        "init_rate_range_deg": 0.0,
        "randomize": None,
        "stagger_start": False,
        "episode_length_s": runs.num_steps * env_cfg.params.dt,
    }
    per_run = {"arm_length": runs.arm_length, **runs.params}
    return controller.make_env(
        env_cfg,
        runs.num_runs,
        device,
        seed=seed,
        params_overrides={
            k: torch.as_tensor(v, dtype=torch.float64, device=device) for k, v in per_run.items()
        },
        **overrides,
    )


def evaluate(
    controller: EvalController,
    scenario: ScenarioConfig,
    env_cfg: EnvConfig | None = None,
    device: str | torch.device = "cpu",
    options: MetricOptions | None = None,
    dtype: torch.dtype = torch.float64,
) -> EvalResult:
    """Run every run of ``scenario`` for ``controller`` in one batched rollout and score it.

    Args:
        controller: a :class:`~quadrl.evaluation.controllers.EvalController`.
        scenario: the scenario (validated here; bad values raise
            :class:`~quadrl.evaluation.scenarios.ScenarioError`).
        env_cfg: airframe and env settings (default :class:`~quadrl.config.EnvConfig`).
        device: torch device of the rollout.
        options: metric settings.
        dtype: floating dtype of the simulation (and of a trained policy's copy).
    """
    env_cfg = env_cfg or EnvConfig()
    p = env_cfg.params
    runs = expand(scenario, p.dt, p.arm_length, p.angle_limit_deg)
    env = build_env(controller, env_cfg, runs, device, seed=scenario.seed, dtype=dtype)
    policy = controller.make_policy(env)
    raw = rollout(env, policy, runs.num_steps)
    deg = {
        k: np.rad2deg(raw[k].double().cpu().numpy())
        for k in (keys.ATTITUDE, keys.RATES, keys.DESIRED_ATTITUDE)
    }
    base = env.base_env if hasattr(env, "base_env") else env
    traj = Trajectories(
        controller=controller.label,
        scenario=scenario.name,
        dt=float(p.dt),
        angle_limit_deg=float(p.angle_limit_deg),
        time=np.arange(runs.num_steps + 1, dtype=np.float64) * p.dt,
        attitude_deg=deg[keys.ATTITUDE],
        desired_deg=deg[keys.DESIRED_ATTITUDE],
        rates_deg=deg[keys.RATES],
        applied_action=raw[keys.APPLIED_ACTION].double().cpu().numpy(),
        alive=raw["alive"].cpu().numpy(),
        arm_length=runs.arm_length.copy(),
        initial_attitude_deg=runs.initial_attitude_deg.copy(),
        hover_throttle=(base.total_lift.double().cpu().numpy() / 4.0),
        commanded_action=(
            raw[keys.COMMANDED_ACTION].double().cpu().numpy()
            if keys.COMMANDED_ACTION in raw
            else None
        ),
        params={k: v.copy() for k, v in runs.params.items()},
    )
    if not math.isfinite(float(np.abs(traj.attitude_deg).max())):
        raise FloatingPointError(f"{controller.label} on {scenario.name}: non-finite attitude")
    airframe = dict(asdict(p), dtype=str(dtype).removeprefix("torch."))
    return EvalResult(
        traj,
        compute_metrics(traj, options),
        scenario.to_dict(),
        options or MetricOptions(),
        airframe,
    )
