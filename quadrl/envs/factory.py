"""Build the env from its typed config: the airframe (Table 2), the non-ideal models, the
randomisation ranges, the SAS transform (Eqs. 14-17) and the env's transform stack.

One builder for every consumer: training (:func:`quadrl.training.factory.build_learner`),
evaluation, export, the Gymnasium envs, the TorchRL integration and the benchmarks.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torchrl.envs import CatFrames, Compose, EnvBase, RewardSum, TransformedEnv

from quadrl import keys
from quadrl.config import EnvConfig, ParamsConfig, SasConfig
from quadrl.controllers.laws import PDGains
from quadrl.dynamics import NonidealParams, QuadrotorParams
from quadrl.envs.attitude import QuadrotorAttitudeEnv
from quadrl.errors import ConfigError
from quadrl.transforms import StabilityAugmentationTransform
from quadrl.transforms.normalization import ReturnScaling, observation_normalization


def make_params(cfg: ParamsConfig, **overrides: Any) -> QuadrotorParams:
    """QuadrotorParams from the config (degrees converted to rad); ``overrides`` may hold
    per-env tensors, e.g. ``arm_length=torch.tensor([...])``."""
    values = {
        k: getattr(cfg, k)
        for k in QuadrotorParams.physical_fields() + ("dt", "integrator", "substeps")
    }
    values["rate_limit"] = math.radians(cfg.rate_limit_deg)
    values["angle_limit"] = math.radians(cfg.angle_limit_deg)
    values.update(overrides)
    return QuadrotorParams(**values)


def make_nonideal(cfg: ParamsConfig, **overrides: Any) -> NonidealParams:
    """NonidealParams (actuator, sensor, disturbance models) from the config; ``overrides``
    may hold per-env tensors."""
    values = {k: getattr(cfg, k) for k in NonidealParams.fields()}
    values.update(overrides)
    return NonidealParams(**values)


def randomization(cfg: EnvConfig, name: str | None = None) -> dict[str, Any] | None:
    """The ranges drawn at reset: distribution ``name`` of ``env.distributions`` (default
    ``env.randomize``), plus ``env.randomize_arm_length``."""
    name = cfg.randomize if name is None else name
    if name is not None and name not in cfg.distributions:
        raise ConfigError(
            f"distribution {name!r} is not in env.distributions {sorted(cfg.distributions)}"
        )
    ranges: dict[str, Any] = dict(cfg.distributions[name]) if name is not None else {}
    if cfg.randomize_arm_length:
        if "arm_length" in ranges:
            raise ConfigError(
                f"env.randomize_arm_length and env.distributions.{name}.arm_length both set "
                "the arm-length range: keep one"
            )
        ranges["arm_length"] = tuple(cfg.randomize_arm_length)
    return ranges or None


def make_sas(cfg: SasConfig) -> StabilityAugmentationTransform | None:
    if not cfg.enabled:
        return None
    assert cfg.k_p is not None and cfg.k_d is not None
    gains = PDGains(k_p=tuple(cfg.k_p), k_d=tuple(cfg.k_d))  # type: ignore[arg-type]
    return StabilityAugmentationTransform(gains, residual_limit=cfg.residual_limit)


def make_base_env(
    cfg: EnvConfig,
    device: str | torch.device = "cpu",
    seed: int | None = None,
    num_envs: int | None = None,
    params_overrides: dict[str, Any] | None = None,
    **env_overrides: Any,
) -> QuadrotorAttitudeEnv:
    """The bare env from the config. ``env_overrides`` replace constructor arguments (e.g.
    ``initial_attitude_deg``, ``episode_length_s``); ``params_overrides`` replace airframe
    fields (scalars or per-env tensors)."""
    kwargs: dict[str, Any] = {
        "alpha": cfg.alpha,
        "beta": cfg.beta,
        "termination_penalty": cfg.termination_penalty,
        "episode_length_s": cfg.episode_length_s,
        "init_attitude_range_deg": cfg.init_attitude_range_deg,
        "init_rate_range_deg": cfg.init_rate_range_deg,
        "desired_attitude_deg": list(cfg.desired_attitude_deg),
        "desired_attitude_range_deg": cfg.desired_attitude_range_deg,
        "randomize": randomization(cfg),
        "observe_action": cfg.observe_action,
        "privileged": cfg.privileged_critic,
        "action_rate_penalty": cfg.action_rate_penalty,
        "hover_penalty": cfg.hover_penalty,
        "stagger_start": cfg.stagger_start,
        "compile_step": cfg.compile,
    }
    kwargs.update(env_overrides)
    overrides = dict(params_overrides or {})
    models = {k: overrides.pop(k) for k in NonidealParams.fields() if k in overrides}
    return QuadrotorAttitudeEnv(
        num_envs=num_envs if num_envs is not None else cfg.num_envs,
        device=device,
        params=make_params(cfg.params, **overrides),
        nonideal=make_nonideal(cfg.params, **models),
        seed=seed,
        **kwargs,
    )


def make_env(
    env_cfg: EnvConfig,
    sas_cfg: SasConfig,
    device: str | torch.device = "cpu",
    seed: int | None = None,
    track_returns: bool = True,
    normalize: bool = True,
    gamma: float = 0.99,
    **kwargs: Any,
) -> TransformedEnv:
    """Training/evaluation env: the bare env, the SAS transform if enabled (fused into the
    env step when ``sas_cfg.fused``: the same numbers, less per-step work), the observation
    history (``CatFrames`` of ``env.history`` frames) if asked for, a ``RewardSum`` that
    writes ``"episode_reward"`` (of the raw reward; when it is the only transform, summed
    inside the env step instead, the same numbers:
    :meth:`~quadrl.envs.QuadrotorAttitudeEnv.fuse_reward_sum`), then, with ``normalize``
    and as the config asks, observation normalisation and return scaling of the reward
    (:mod:`quadrl.transforms.normalization`; ``gamma`` is the tracked return's discount).
    Evaluation passes ``normalize=False``: the loaded policy normalises its own input."""
    base = make_base_env(env_cfg, device, seed, **kwargs)
    transforms: list[Any] = []
    sas = make_sas(sas_cfg)
    if sas is not None and sas_cfg.fused:
        base.fuse_sas(sas)
    elif sas is not None:
        transforms.append(sas)
    if env_cfg.history > 1:
        # padding "same": the first frame of an episode fills the history
        transforms.append(
            CatFrames(N=env_cfg.history, dim=-1, in_keys=[keys.OBSERVATION], padding="same")
        )
    if track_returns:
        transforms.append(RewardSum())
    if normalize and env_cfg.obs_norm:
        transforms += observation_normalization(env_cfg.obs_norm_clip)
    if normalize and env_cfg.reward_scaling:
        transforms.append(ReturnScaling(base.num_envs, gamma, env_cfg.reward_scaling_clip))
    if len(transforms) == 1 and isinstance(transforms[0], RewardSum):
        # alone in the chain (the default training env): summed inside the env step, the
        # same numbers; with other transforms it stays where it is, so the transforms'
        # state_dict (checkpoints) keeps its layout
        base.fuse_reward_sum(transforms.pop())
    return TransformedEnv(base, Compose(*transforms))


def collection_env(env: TransformedEnv) -> EnvBase:
    """The env a collector steps for :func:`make_env`'s ``env``: its base env itself when
    no transform is left around it (the SAS law and the reward sum fused into the step:
    the default training env), else ``env``.

    The same batches bit for bit (tested): an empty ``Compose`` changes no number, and the
    bare env skips ``TransformedEnv``'s per-step dispatch and resets through its own
    :meth:`~quadrl.envs.QuadrotorAttitudeEnv.maybe_reset`. ``env`` stays the object that
    owns the transforms' state (checkpoints, evaluation).
    """
    empty = isinstance(env.transform, Compose) and len(env.transform) == 0
    return env.base_env if empty else env
