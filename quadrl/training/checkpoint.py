"""Atomic checkpoints and loading of trained policies for evaluation."""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.envs import TransformedEnv

from quadrl import keys
from quadrl.config import TrainConfig, load_train_config
from quadrl.errors import CheckpointError, CheckpointNotFoundError
from quadrl.models import build_actor, input_dims
from quadrl.training.factory import make_env, model_kwargs
from quadrl.transforms.normalization import ObservationNormalizer

CHECKPOINT_NAME = "checkpoint.pt"

CHECKPOINT_FORMAT = 2
"""Layout version of the training checkpoints this quadrl writes (the ``"format"`` entry;
none in format 1, before :class:`~quadrl.training.state.TrainState`). Formats 1 and 2 are
read; a newer one is refused with a one-line error."""


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` to ``path`` atomically: a crash leaves the old file or the new one,
    never a partial file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(payload, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file, or a run dir holding ``checkpoint.pt``; clear error if missing."""
    p = Path(path).expanduser()
    if p.is_dir():
        p = p / CHECKPOINT_NAME
    if not p.is_file():
        raise CheckpointNotFoundError(
            f"checkpoint not found: {path!s} (expected a file or a run dir "
            f"containing {CHECKPOINT_NAME})"
        )
    return p


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read a training checkpoint (file or run dir).

    Raises:
        CheckpointError: missing, truncated, unreadable or not a quadrl checkpoint (one line).
    """
    p = resolve_checkpoint(path)
    try:
        payload = torch.load(p, map_location=map_location, weights_only=False)
    except Exception as err:
        detail = " ".join(str(err).split())[:200]
        raise CheckpointError(
            f"checkpoint {p} could not be read (truncated or not a torch file?): {detail}"
        ) from None
    needed = ("config", "loss")
    if not isinstance(payload, dict) or any(k not in payload for k in needed):
        raise CheckpointError(f"{p} is not a quadrl training checkpoint")
    check_format(payload, p)
    return payload


def check_format(payload: dict[str, Any], source: str | Path) -> int:
    """The payload's layout version; a version this quadrl cannot read raises.

    Raises:
        CheckpointError: ``"format"`` is not an int from 1 to :data:`CHECKPOINT_FORMAT`.
    """
    fmt = payload.get("format", 1)
    if isinstance(fmt, bool) or not isinstance(fmt, int) or not 1 <= fmt <= CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"checkpoint {source} has format {fmt!r}; this quadrl reads formats 1 to "
            f"{CHECKPOINT_FORMAT} (written by a newer quadrl?)"
        )
    return fmt


def config_from_checkpoint(payload: dict[str, Any]) -> TrainConfig:
    """The run's typed config; a config this version cannot load raises CheckpointError."""
    try:
        return load_train_config(dict(payload["config"]))
    except Exception as err:
        detail = " ".join(str(err).split())[:300]
        raise CheckpointError(f"the checkpoint's config cannot be loaded: {detail}") from None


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
        """An env with the same SAS as in training; ``kwargs`` go to ``make_base_env``."""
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
