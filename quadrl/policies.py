"""Trained policies from training checkpoints, for evaluation and export: the actor's mean
as a deterministic policy, with the observation normalisation it was trained with."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.envs import TransformedEnv

from quadrl import keys
from quadrl.checkpoint import config_from_checkpoint, load_checkpoint
from quadrl.config import TrainConfig
from quadrl.envs.factory import make_env
from quadrl.errors import CheckpointError
from quadrl.models import build_actor, input_dims, model_kwargs
from quadrl.transforms.normalization import ObservationNormalizer


@dataclass
class LoadedPolicy:
    """A trained policy ready for evaluation.

    Attributes:
        policy: deterministic actor (the Gaussian mean) writing ``"action"``; for a SAS variant
            its action is the residual, so run it in :meth:`make_env`'s env.
        config: the training run's config.
        name: the variant trained, e.g. ``ppo_dwc_pd-param_iii``.
        frames: frames the policy was trained on.

    A policy trained with observation normalisation carries it (frozen at the
    checkpoint's statistics): it reads the env's raw ``"observation"``.
    """

    policy: TensorDictSequential
    config: TrainConfig
    name: str
    frames: int

    def make_env(
        self, num_envs: int, device: str | torch.device = "cpu", **kwargs: Any
    ) -> TransformedEnv:
        """An env with the same SAS as in training; ``kwargs`` go to
        :func:`quadrl.envs.factory.make_base_env`."""
        return make_env(
            self.config.env,
            self.config.sas,
            device,
            num_envs=num_envs,
            track_returns=False,
            normalize=False,
            **kwargs,
        )


def deterministic_policy(actor, obs_norm: dict[str, Any] | None = None) -> TensorDictSequential:
    """The actor's mean as a deterministic policy: ``"observation" -> "action"``.

    Args:
        actor: the trained actor.
        obs_norm: the checkpoint's ``"obs_norm"`` entry (see
            :func:`quadrl.transforms.normalization.observation_norm_state`); when given, the
            raw ``"observation"`` is normalised first (into ``"observation_norm"``, which
            the actor's head reads instead).
    """
    head = actor.module[0] if hasattr(actor, "module") else actor
    mean = TensorDictModule(nn.Identity(), in_keys=[keys.LOC], out_keys=["action"])
    if obs_norm is None:
        return TensorDictSequential(head, mean)
    norm = TensorDictModule(
        ObservationNormalizer.from_state(obs_norm),
        in_keys=[keys.OBSERVATION],
        out_keys=[OBSERVATION_NORM],
    )
    inner = head.module if isinstance(head, TensorDictModule) else head
    net = TensorDictModule(inner, in_keys=[OBSERVATION_NORM], out_keys=[keys.LOC, keys.SCALE])
    return TensorDictSequential(norm, net, mean)


OBSERVATION_NORM = "observation_norm"
"""(*B, 6) the normalised observation a policy trained with ``env.obs_norm`` reads."""


def load_policy(path: str | Path, device: str | torch.device = "cpu") -> LoadedPolicy:
    """Load a training checkpoint (file or run dir) as a deterministic policy."""
    payload = load_checkpoint(path, map_location=device)
    cfg = config_from_checkpoint(payload)
    env = make_env(cfg.env, cfg.sas, "cpu", num_envs=1, track_returns=False, normalize=False)
    actor = build_actor(env.action_spec, input_dims(env)[0], **model_kwargs(cfg.model))
    if not isinstance(payload.get("actor"), dict):
        raise CheckpointError(f"checkpoint {path} holds no actor weights (no 'actor' entry)")
    try:
        actor.load_state_dict(payload["actor"])
    except RuntimeError as err:
        detail = " ".join(str(err).split())[:300]
        raise CheckpointError(f"checkpoint {path} does not match its config: {detail}") from None
    actor.to(device)
    obs_norm = payload.get("obs_norm")
    if cfg.env.obs_norm and obs_norm is None:
        raise ValueError(f"{path}: trained with env.obs_norm but the checkpoint has no obs_norm")
    policy = deterministic_policy(actor, obs_norm).to(device)
    policy.eval()
    return LoadedPolicy(policy=policy, config=cfg, name=cfg.variant, frames=int(payload["frames"]))
