"""Build the learner from the typed config: the env (:mod:`quadrl.envs.factory`), actor,
critic, loss, GAE and optimiser, and DISC's batch-reuse buffer."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from torchrl.envs import TransformedEnv
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.objectives import LossModule
from torchrl.objectives.value import GAE

from quadrl.config import AlgoConfig, TrainConfig
from quadrl.envs.factory import make_env
from quadrl.models import build_actor, build_critic, input_dims, model_kwargs
from quadrl.objectives import BatchReuseBuffer, DimensionWiseClipPPOLoss
from quadrl.objectives.ppo import ClipPPOLossWithDiagnostics


def make_loss(algo: AlgoConfig, actor, critic) -> LossModule:
    """:class:`~quadrl.objectives.ppo.ClipPPOLossWithDiagnostics` (TorchRL's ``ClipPPOLoss``
    on the lean path, joint ratio, plus the binding clip fraction) or
    :class:`DimensionWiseClipPPOLoss` (DISC, at ``algo.dwc_clip_epsilon``)."""
    common: dict[str, Any] = {
        "entropy_bonus": algo.entropy_coeff > 0,
        "entropy_coeff": algo.entropy_coeff,
        "critic_coeff": algo.critic_coeff,
        "loss_critic_type": "l2",
        "normalize_advantage": algo.normalize_advantage,
        "clip_value": algo.clip_value,
        # the networks' own parameters, not a functional copy swapped into them at every
        # call (the same tensors: the same training bit for bit; the update 3-7 % faster,
        # docs/benchmarks.md)
        "functional": False,
    }
    if algo.loss == "clip":
        return ClipPPOLossWithDiagnostics(actor, critic, clip_epsilon=algo.clip_epsilon, **common)
    d = algo.dwc
    return DimensionWiseClipPPOLoss(
        actor,
        critic,
        clip_epsilon=algo.dwc_clip_epsilon,
        aggregation=d.aggregation,
        self_normalize=d.self_normalize,
        is_loss=d.is_loss,
        alpha_is_init=d.alpha_is_init,
        is_target=d.is_target,
        is_factor=d.is_factor,
        alpha_is_bounds=(d.alpha_is_min, d.alpha_is_max),
        **common,
    )


@dataclass
class Learner:
    """One training run's env and learning pieces, built by :func:`build_learner`.

    Attributes:
        env: the training env (:func:`quadrl.envs.factory.make_env`); ``env.base_env`` is the
            :class:`~quadrl.envs.QuadrotorAttitudeEnv`.
        actor: Gaussian actor (:func:`quadrl.models.build_actor`).
        critic: value network (asymmetric when the env writes ``"privileged"``).
        loss: :func:`make_loss`'s module over ``actor`` and ``critic``.
        advantage: TorchRL's GAE over ``critic`` (once per collected batch).
        optim: Adam over ``loss``'s parameters.
    """

    env: TransformedEnv
    actor: ProbabilisticActor
    critic: ValueOperator
    loss: LossModule
    advantage: GAE
    optim: torch.optim.Optimizer


def build_learner(cfg: TrainConfig, device: torch.device) -> Learner:
    """The env, actor, critic, loss, GAE and optimiser of ``cfg``, as both quadrl's loop and
    :func:`quadrl.integrations.make_ppo_trainer` train them.

    The networks' initial weights come from torch's global RNG in this construction order
    (env reset draws use the env's own generator), so a caller that seeds torch first gets
    the same weights on every path.
    """
    # info_keys=False: the collector neither copies nor merges "arm_length",
    # "applied_action" and a fixed "desired_attitude": nothing in training reads them
    env = make_env(cfg.env, cfg.sas, device, seed=cfg.seed, gamma=cfg.algo.gamma, info_keys=False)
    obs_dim, privileged_dim = input_dims(env)
    actor = build_actor(env.action_spec, obs_dim, **model_kwargs(cfg.model)).to(device)
    critic = build_critic(
        obs_dim,
        hidden=cfg.model.hidden,
        depth=cfg.model.depth,
        init=cfg.model.init,
        privileged_dim=privileged_dim,
    ).to(device)
    loss = make_loss(cfg.algo, actor, critic)
    # the loop hands GAE its values from one critic pass (loop.compute_advantages); where
    # GAE computes them itself (make_ppo_trainer's hook), num_chunks=1 makes that two
    # direct critic calls instead of deactivate_vmap's pseudo-vmap, which stacks both
    # inputs and both outputs first (the same values bit for bit, 1.10x faster GAE)
    advantage = GAE(
        gamma=cfg.algo.gamma,
        lmbda=cfg.algo.lmbda,
        value_network=critic,
        average_gae=False,
        num_chunks=1,
    )
    optim = torch.optim.Adam(loss.parameters(), lr=cfg.optim.lr, eps=cfg.optim.eps)
    return Learner(env, actor, critic, loss, advantage, optim)


def make_reuse_buffer(algo: AlgoConfig) -> BatchReuseBuffer | None:
    """DISC's batch reuse buffer when ``algo`` asks for it (``loss=dwc``, ``dwc.reuse``)."""
    if algo.loss != "dwc" or not algo.dwc.reuse:
        return None
    return BatchReuseBuffer(
        capacity=algo.dwc.reuse_capacity,
        max_ratio_deviation=algo.dwc.reuse_max_deviation,
        gamma=algo.gamma,
        lmbda=algo.lmbda,
    )
