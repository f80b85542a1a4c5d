"""Hydra config nodes for TorchRL's config system (``torchrl.trainers.algorithms.configs``).

quadrl's env, SAS transform, actor/critic, DWC loss and per-iteration DWC hooks as
dataclass nodes that compose with TorchRL's own ``trainer``, ``collector``, ``logger``,
``optimizer`` and ``env`` (``transformed_env``) nodes and instantiate through
:func:`torchrl.trainers.algorithms.configs.instantiate_trainer`.

One source of truth: every node's fields, types and defaults are generated from quadrl's
own schema (:mod:`quadrl.config`) or from the constructor they configure, never written
out again here. Instantiation goes through the same schema, so a bad value fails with the
same one-line :class:`~quadrl.config.ConfigError` naming the key, before any work starts.

Nodes (ConfigStore group / name, after :func:`register_torchrl_configs`):

- ``env/quadrotor``: :class:`~quadrl.envs.QuadrotorAttitudeEnv`, every field of
  :class:`quadrl.config.EnvConfig` plus ``device``, ``seed``, ``initial_attitude_deg`` and
  ``validate_actions``;
- ``transform/quadrl_sas``: :class:`~quadrl.transforms.StabilityAugmentationTransform`
  (fields of :class:`quadrl.config.SasConfig`; gains of the named Table 3 preset unless
  ``k_p``/``k_d`` are given);
- ``model/quadrl_actor``, ``model/quadrl_critic``: quadrl's Gaussian actor and critic
  (fields of :class:`quadrl.config.ModelConfig`);
- ``loss/quadrl_dwc``: :class:`~quadrl.objectives.DimensionWiseClipPPOLoss` (the loss
  fields of :class:`quadrl.config.AlgoConfig` and :class:`quadrl.config.DwcConfig`);
- ``hook/quadrl_dwc``: :class:`quadrl.integrations.torchrl_trainer.DWCHooks`, the
  per-iteration hooks (Eq. 12 ``alpha_IS`` update, GAE once per batch, behaviour-policy
  weights synchronised before the first batch, episode statistics, exact-resume state);
- ``postproc/quadrl_behaviour_log_prob``: stores the behaviour policy's per-dimension
  log-probs in the collected batch (the collector's ``postproc``);
- ``logger/torchrl_csv``, ``logger/torchrl_wandb``, ``torchrl_checkpoint/base``: TorchRL's
  own nodes under names that do not clash with quadrl's ``conf/`` (see
  :func:`quadrl.config.register_configs`).
"""

from __future__ import annotations

import dataclasses
import inspect
import typing
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf
from torchrl.trainers.algorithms.configs.common import ConfigBase
from torchrl.trainers.algorithms.configs.envs import EnvConfig as TorchRLEnvConfig
from torchrl.trainers.algorithms.configs.objectives import LossConfig

from quadrl import config as qc
from quadrl.controllers.laws import PRESETS
from quadrl.envs import QuadrotorAttitudeEnv
from quadrl.envs.factory import make_base_env, make_sas
from quadrl.models import build_actor, build_critic, model_kwargs
from quadrl.training.factory import make_loss

__all__ = [
    "QuadrotorActorConfig",
    "QuadrotorCriticConfig",
    "QuadrotorEnvConfig",
    "DWCHooksConfig",
    "DWCLossConfig",
    "BehaviourLogProbConfig",
    "SasTransformConfig",
    "register_torchrl_configs",
]


def _fields_of(
    schema: type,
    exclude: tuple[str, ...] = (),
    prefix: str = "",
    only: tuple[str, ...] | None = None,
) -> list[tuple]:
    """``make_dataclass`` field specs copying ``schema``'s names, types and defaults."""
    hints = typing.get_type_hints(schema)
    specs = []
    for f in dataclasses.fields(schema):
        if f.name in exclude or (only is not None and f.name not in only):
            continue
        # metadata: the schema's help text (quadrl.config.doc) travels with the field
        if f.default_factory is not dataclasses.MISSING:
            spec = field(default_factory=f.default_factory, metadata=f.metadata)
        else:
            spec = field(default=f.default, metadata=f.metadata)
        specs.append((prefix + f.name, hints[f.name], spec))
    return specs


def _signature_fields(fn: Any, names: tuple[str, ...], types: dict[str, Any]) -> list[tuple]:
    """Field specs for keyword arguments of ``fn`` that quadrl's schema does not hold,
    with ``fn``'s own defaults."""
    params = inspect.signature(fn).parameters
    return [(n, types[n], field(default=params[n].default)) for n in names]


def _validated(schema: type, values: dict[str, Any], section: str) -> Any:
    """``values`` merged into ``schema`` and checked by its ``__post_init__``."""
    try:
        merged = OmegaConf.merge(OmegaConf.structured(schema), _plain(values))
        return OmegaConf.to_object(merged)
    except qc.ConfigError:
        raise
    except Exception as err:  # OmegaConf type errors name the key in their message
        raise qc.ConfigError(f"{section}: {err}") from None


def _plain(values: dict[str, Any]) -> dict[str, Any]:
    return {
        k: OmegaConf.to_container(v, resolve=True) if OmegaConf.is_config(v) else v
        for k, v in values.items()
    }


# ---------------------------------------------------------------- factories (the _target_s)
_ENV_EXTRA = ("initial_attitude_deg", "validate_actions")


def make_quadrotor_env(
    device: str = "cpu", seed: int | None = None, **kwargs: Any
) -> QuadrotorAttitudeEnv:
    """The bare env from :class:`QuadrotorEnvConfig`'s fields (validated as ``env.*``)."""
    extra = {k: kwargs.pop(k) for k in _ENV_EXTRA if k in kwargs}
    if extra.get("initial_attitude_deg") is not None:
        extra["initial_attitude_deg"] = list(extra["initial_attitude_deg"])
    cfg = _validated(qc.EnvConfig, kwargs, "env")
    return make_base_env(cfg, device, seed, **extra)


def make_sas_transform(**kwargs: Any):
    """A :class:`~quadrl.transforms.StabilityAugmentationTransform`; the gains of the
    Table 3 preset ``name`` when ``k_p`` and ``k_d`` are not given."""
    name = kwargs.get("name")
    if name == "none":
        raise qc.ConfigError(
            "sas.name='none' is invalid for a transform node: leave the transform out instead"
        )
    if kwargs.get("k_p") is None and kwargs.get("k_d") is None:
        if name not in PRESETS:
            raise qc.ConfigError(
                f"sas.name={name!r} is invalid without k_p/k_d: expected one of "
                f"{sorted(PRESETS)} or explicit gains"
            )
        kwargs = {**kwargs, "k_p": list(PRESETS[name].k_p), "k_d": list(PRESETS[name].k_d)}
    return make_sas(_validated(qc.SasConfig, kwargs, "sas"))


def make_actor(env: Any, **kwargs: Any):
    """quadrl's Gaussian actor for ``env``'s (possibly SAS-transformed) action spec."""
    return build_actor(env.action_spec, **model_kwargs(_validated(qc.ModelConfig, kwargs, "model")))


def make_critic(**kwargs: Any):
    """quadrl's state-value network."""
    m = _validated(qc.ModelConfig, kwargs, "model")
    return build_critic(hidden=m.hidden, depth=m.depth, init=m.init)


_DWC_PREFIX = "dwc_"


def make_dwc_loss(actor_network: Any, critic_network: Any, **kwargs: Any):
    """:func:`quadrl.training.factory.make_loss` from :class:`DWCLossConfig`'s fields."""
    dwc = {k[len(_DWC_PREFIX) :]: kwargs.pop(k) for k in list(kwargs) if k.startswith(_DWC_PREFIX)}
    algo = _validated(qc.AlgoConfig, {**kwargs, "dwc": dwc}, "algo")
    return make_loss(algo, actor_network, critic_network)


# ---------------------------------------------------------------- nodes
QuadrotorEnvConfig = dataclasses.make_dataclass(
    "QuadrotorEnvConfig",
    [
        *_fields_of(qc.EnvConfig),
        *_fields_of(qc.TrainConfig, only=("device",)),
        ("seed", int | None, field(default=None)),
        *_signature_fields(
            QuadrotorAttitudeEnv.__init__,
            _ENV_EXTRA,
            {"initial_attitude_deg": list[float] | None, "validate_actions": bool},
        ),
        ("_target_", str, field(default=f"{__name__}.make_quadrotor_env")),
    ],
    bases=(TorchRLEnvConfig,),
)
QuadrotorEnvConfig.__doc__ = (
    "``env/quadrotor``: :class:`~quadrl.envs.QuadrotorAttitudeEnv` with every option of "
    ":class:`quadrl.config.EnvConfig` (same defaults) plus ``device``, ``seed``, "
    "``initial_attitude_deg`` and ``validate_actions``."
)


@dataclass
class _NodeBase(ConfigBase):
    _partial_: bool = False

    def __post_init__(self) -> None:
        pass


# the transform's default is the SAS PPO-DWC-PD trains with (conf/algo/ppo_dwc_pd.yaml)
_SAS_FIELDS = [
    (n, t, field(default="param_iii") if n == "name" else s) for n, t, s in _fields_of(qc.SasConfig)
]
SasTransformConfig = dataclasses.make_dataclass(
    "SasTransformConfig",
    [*_SAS_FIELDS, ("_target_", str, field(default=f"{__name__}.make_sas_transform"))],
    bases=(_NodeBase,),
)
SasTransformConfig.__doc__ = (
    "``transform/quadrl_sas``: the PD stability augmentation (Eqs. 14-17), fields of "
    ":class:`quadrl.config.SasConfig`; ``k_p``/``k_d`` default to the preset ``name``."
)

QuadrotorActorConfig = dataclasses.make_dataclass(
    "QuadrotorActorConfig",
    [
        ("env", Any, field(default=None)),
        *_fields_of(qc.ModelConfig),
        ("_target_", str, field(default=f"{__name__}.make_actor")),
    ],
    bases=(_NodeBase,),
)
QuadrotorActorConfig.__doc__ = (
    "``model/quadrl_actor``: quadrl's Gaussian actor; ``env`` (an env node) sets the action "
    "units; the other fields are :class:`quadrl.config.ModelConfig`'s."
)

QuadrotorCriticConfig = dataclasses.make_dataclass(
    "QuadrotorCriticConfig",
    [
        *_fields_of(qc.ModelConfig, exclude=("per_rotor", "init_std")),
        ("_target_", str, field(default=f"{__name__}.make_critic")),
    ],
    bases=(_NodeBase,),
)
QuadrotorCriticConfig.__doc__ = "``model/quadrl_critic``: quadrl's state-value network."

# loss-side fields of AlgoConfig; GAE, epochs and minibatches belong to the trainer nodes
_ALGO_NOT_LOSS = ("name", "gamma", "lmbda", "num_epochs", "num_minibatches", "dwc")
_DWC_NOT_LOSS = ("reuse", "reuse_capacity", "reuse_max_deviation")
DWCLossConfig = dataclasses.make_dataclass(
    "DWCLossConfig",
    [
        ("actor_network", Any, field(default=None)),
        ("critic_network", Any, field(default=None)),
        *_fields_of(qc.AlgoConfig, exclude=_ALGO_NOT_LOSS),
        *_fields_of(qc.DwcConfig, exclude=_DWC_NOT_LOSS, prefix=_DWC_PREFIX),
        ("_target_", str, field(default=f"{__name__}.make_dwc_loss")),
        ("_partial_", bool, field(default=True)),
    ],
    bases=(LossConfig,),
)
DWCLossConfig.__doc__ = (
    "``loss/quadrl_dwc``: :class:`~quadrl.objectives.DimensionWiseClipPPOLoss` (``loss: "
    "clip`` gives ``ClipPPOLoss``), the loss fields of :class:`quadrl.config.AlgoConfig` and "
    "``dwc_*`` for those of :class:`quadrl.config.DwcConfig`. Leave ``_partial_`` True under "
    "a trainer node: the trainer passes ``actor_network`` and ``critic_network``."
)


@dataclass
class DWCHooksConfig(ConfigBase):
    """``hook/quadrl_dwc``: :class:`~quadrl.integrations.torchrl_trainer.DWCHooks` for a
    trainer node's ``hooks`` list; ``gamma``/``lmbda`` of the once-per-batch GAE (set the
    trainer's ``add_gae: false``), defaults from :class:`quadrl.config.AlgoConfig`."""

    gamma: float = qc.AlgoConfig.gamma
    lmbda: float = qc.AlgoConfig.lmbda
    exact_resume: bool = True
    _target_: str = "quadrl.integrations.torchrl_trainer.DWCHooks"

    def __post_init__(self) -> None:
        pass


@dataclass
class BehaviourLogProbConfig(ConfigBase):
    """``postproc/quadrl_behaviour_log_prob``: a collector ``postproc`` storing the
    behaviour policy's per-dimension log-probs (what DWC's ratios are taken against)."""

    _target_: str = "quadrl.models.behaviour_log_prob_module"

    def __post_init__(self) -> None:
        pass


def register_torchrl_configs() -> None:
    """Store the nodes in Hydra's ConfigStore next to TorchRL's own (registered here too)."""
    from torchrl.trainers.algorithms.configs import (
        CheckpointConfig,
        CSVLoggerConfig,
        WandbLoggerConfig,
        _register_configs,
    )

    _register_configs()  # again: quadrl.config.register_configs may have dropped some
    cs = ConfigStore.instance()
    # quadrl.config.register_configs drops TorchRL's logger/csv, logger/wandb and
    # checkpoint/* (they break quadrl's own conf/): TorchRL's are also stored under these
    cs.store(group="logger", name="torchrl_csv", node=CSVLoggerConfig)
    cs.store(group="logger", name="torchrl_wandb", node=WandbLoggerConfig)
    cs.store(group="torchrl_checkpoint", name="base", node=CheckpointConfig)
    cs.store(group="env", name="quadrotor", node=QuadrotorEnvConfig)
    cs.store(group="transform", name="quadrl_sas", node=SasTransformConfig)
    cs.store(group="model", name="quadrl_actor", node=QuadrotorActorConfig)
    cs.store(group="model", name="quadrl_critic", node=QuadrotorCriticConfig)
    cs.store(group="loss", name="quadrl_dwc", node=DWCLossConfig)
    cs.store(group="hook", name="quadrl_dwc", node=DWCHooksConfig)
    cs.store(group="postproc", name="quadrl_behaviour_log_prob", node=BehaviourLogProbConfig)
    if not OmegaConf.has_resolver("quadrl"):
        # ${quadrl:optim.lr}: a default of quadrl's schema, so YAML need not copy it
        OmegaConf.register_new_resolver("quadrl", _schema_default)
    if not OmegaConf.has_resolver("quadrl_div"):
        # sizes derived from others: ${quadrl_div:${frames_per_batch},${num_minibatches}}
        OmegaConf.register_new_resolver("quadrl_div", lambda a, b: int(a) // int(b))
        OmegaConf.register_new_resolver("quadrl_mul", lambda a, b: int(a) * int(b))


def _schema_default(key: str) -> Any:
    """The default of ``key`` (e.g. ``"optim.eps"``) in :class:`quadrl.config.TrainConfig`."""
    value = OmegaConf.select(OmegaConf.structured(qc.TrainConfig), key, throw_on_missing=True)
    if value is None and key.rsplit(".", 1)[-1] not in _NULLABLE:
        raise qc.ConfigError(f"${{quadrl:{key}}} is invalid: no such key in quadrl's schema")
    return OmegaConf.to_container(value) if OmegaConf.is_config(value) else value


_NULLABLE = {
    f.name
    for schema in (qc.TrainConfig, qc.EnvConfig, qc.AlgoConfig, qc.SasConfig)
    for f in dataclasses.fields(schema)
    if f.default is None
}
