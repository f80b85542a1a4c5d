"""Structured config schemas (Hydra ConfigStore) with range validation.

YAML under ``conf/`` holds the values; these dataclasses hold the types, the defaults and the
checks. :func:`to_run_config` turns a composed ``DictConfig`` into typed objects and runs
every check before any work starts; a failure raises :class:`ConfigError` naming the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

LOSSES = ("clip", "dwc")
AGGREGATIONS = ("product", "mean")
DEVICES_PREFIX = ("cpu", "cuda", "mps")


class ConfigError(ValueError):
    """A config value is missing, of the wrong type or out of range."""


def _require(cond: bool, key: str, value: Any, expected: str) -> None:
    if not cond:
        raise ConfigError(f"{key}={value!r} is invalid: expected {expected}")


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


@dataclass
class ParamsConfig:
    """Airframe, SI units (Table 2 plus the PAPER-NOTES decisions); limits in degrees."""

    arm_length: float = 0.31
    thrust_coeff: float = 0.000572
    yaw_coeff: float = 0.000172
    rotor_inertia: float = 0.0073
    inertia_x: float = 0.008
    inertia_y: float = 0.008
    inertia_z: float = 0.03
    drag_x: float = 0.001
    drag_y: float = 0.001
    drag_z: float = 0.001
    omega_max: float = 100.0
    total_lift: float = 2.0
    dt: float = 0.02
    rate_limit_deg: float = 258.0
    angle_limit_deg: float = 45.0
    integrator: str = "euler"
    substeps: int = 1


@dataclass
class EnvConfig:
    num_envs: int = 1024
    params: ParamsConfig = field(default_factory=ParamsConfig)
    alpha: float = 1.0
    beta: float = 0.01
    termination_penalty: float | None = None
    episode_length_s: float = 5.0
    init_attitude_range_deg: float = 40.0
    init_rate_range_deg: float = 0.0
    desired_attitude_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    desired_attitude_range_deg: float | None = None
    randomize_arm_length: list[float] | None = None

    def __post_init__(self) -> None:
        _require(
            isinstance(self.num_envs, int) and self.num_envs >= 1,
            "env.num_envs",
            self.num_envs,
            "an int >= 1",
        )
        for k in ("alpha", "beta", "init_rate_range_deg"):
            v = getattr(self, k)
            _require(_finite(v) and v >= 0, f"env.{k}", v, "a finite number >= 0")
        _require(
            _finite(self.episode_length_s) and self.episode_length_s > 0,
            "env.episode_length_s",
            self.episode_length_s,
            "> 0",
        )
        limit = self.params.angle_limit_deg
        _require(
            _finite(self.init_attitude_range_deg) and 0 <= self.init_attitude_range_deg <= limit,
            "env.init_attitude_range_deg",
            self.init_attitude_range_deg,
            f"in [0, angle_limit_deg={limit}]",
        )
        _require(
            len(self.desired_attitude_deg) == 3,
            "env.desired_attitude_deg",
            self.desired_attitude_deg,
            "three angles in degrees",
        )
        if self.randomize_arm_length is not None:
            r = list(self.randomize_arm_length)
            _require(
                len(r) == 2 and all(_finite(x) for x in r) and 0 < r[0] <= r[1],
                "env.randomize_arm_length",
                r,
                "[low, high] with 0 < low <= high (m)",
            )
        if self.termination_penalty is not None:
            _require(
                _finite(self.termination_penalty) and self.termination_penalty >= 0,
                "env.termination_penalty",
                self.termination_penalty,
                "null or >= 0",
            )


@dataclass
class SasConfig:
    """PD stability augmentation (Table 3); ``name: none`` disables it."""

    name: str = "none"
    k_p: list[float] | None = None
    k_d: list[float] | None = None
    residual_limit: float = 0.5

    def __post_init__(self) -> None:
        if self.name == "none":
            return
        for k in ("k_p", "k_d"):
            v = getattr(self, k)
            _require(
                v is not None and len(v) == 3 and all(_finite(x) for x in v),
                f"sas.{k}",
                v,
                "three finite gains (roll, pitch, yaw)",
            )
        _require(
            _finite(self.residual_limit) and self.residual_limit > 0,
            "sas.residual_limit",
            self.residual_limit,
            "> 0",
        )

    @property
    def enabled(self) -> bool:
        return self.name != "none"


@dataclass
class DwcConfig:
    """Dimension-wise clipping (DISC) options; used when ``algo.loss == "dwc"``."""

    aggregation: str = "product"
    self_normalize: bool = True
    is_loss: bool = True
    alpha_is_init: float = 1.0
    is_target: float = 0.001
    is_factor: float = 2.0
    alpha_is_min: float = 2.0**-10
    alpha_is_max: float = 64.0
    reuse: bool = False
    reuse_capacity: int = 64
    reuse_max_deviation: float = 0.1

    def __post_init__(self) -> None:
        _require(
            self.aggregation in AGGREGATIONS,
            "algo.dwc.aggregation",
            self.aggregation,
            f"one of {AGGREGATIONS}",
        )
        _require(
            _finite(self.is_target) and self.is_target > 0,
            "algo.dwc.is_target",
            self.is_target,
            "> 0",
        )
        _require(
            _finite(self.is_factor) and self.is_factor > 1,
            "algo.dwc.is_factor",
            self.is_factor,
            "> 1",
        )
        _require(
            0 < self.alpha_is_min <= self.alpha_is_init <= self.alpha_is_max,
            "algo.dwc.alpha_is_init",
            self.alpha_is_init,
            "alpha_is_min <= alpha_is_init <= alpha_is_max, all > 0",
        )
        _require(self.reuse_capacity >= 1, "algo.dwc.reuse_capacity", self.reuse_capacity, ">= 1")
        _require(
            _finite(self.reuse_max_deviation) and self.reuse_max_deviation > 0,
            "algo.dwc.reuse_max_deviation",
            self.reuse_max_deviation,
            "> 0",
        )


@dataclass
class AlgoConfig:
    name: str = "ppo_dwc_pd"
    loss: str = "dwc"
    clip_epsilon: float = 0.2
    entropy_coeff: float = 0.01
    critic_coeff: float = 0.5
    gamma: float = 0.99
    lmbda: float = 0.95
    num_epochs: int = 4
    num_minibatches: int = 4
    normalize_advantage: bool = True
    clip_value: float | None = None
    dwc: DwcConfig = field(default_factory=DwcConfig)

    def __post_init__(self) -> None:
        _require(self.loss in LOSSES, "algo.loss", self.loss, f"one of {LOSSES}")
        _require(
            _finite(self.clip_epsilon) and 0 < self.clip_epsilon < 1,
            "algo.clip_epsilon",
            self.clip_epsilon,
            "0 < clip_epsilon < 1",
        )
        for k in ("entropy_coeff", "critic_coeff"):
            v = getattr(self, k)
            _require(_finite(v) and v >= 0, f"algo.{k}", v, ">= 0")
        for k in ("gamma", "lmbda"):
            v = getattr(self, k)
            _require(_finite(v) and 0 <= v <= 1, f"algo.{k}", v, "in [0, 1]")
        for k in ("num_epochs", "num_minibatches"):
            v = getattr(self, k)
            _require(isinstance(v, int) and v >= 1, f"algo.{k}", v, "an int >= 1")


@dataclass
class ModelConfig:
    hidden: int = 64
    depth: int = 2
    per_rotor: bool = False
    init: str = "orthogonal"
    init_std: float = 0.5

    def __post_init__(self) -> None:
        _require(
            self.hidden >= 1 and self.depth >= 1,
            "model.hidden/depth",
            (self.hidden, self.depth),
            ">= 1",
        )
        _require(
            self.init in ("orthogonal", "normal"),
            "model.init",
            self.init,
            "'orthogonal' or 'normal'",
        )
        _require(
            _finite(self.init_std) and self.init_std > 0, "model.init_std", self.init_std, "> 0"
        )


@dataclass
class OptimConfig:
    lr: float = 3e-4
    max_grad_norm: float = 0.5
    anneal_lr: bool = True
    eps: float = 1e-5

    def __post_init__(self) -> None:
        _require(_finite(self.lr) and self.lr > 0, "optim.lr", self.lr, "a finite number > 0")
        _require(
            _finite(self.max_grad_norm) and self.max_grad_norm > 0,
            "optim.max_grad_norm",
            self.max_grad_norm,
            "> 0",
        )
        _require(_finite(self.eps) and self.eps > 0, "optim.eps", self.eps, "> 0")


@dataclass
class CollectorConfig:
    total_frames: int = 3_276_800
    frames_per_batch: int = 32_768

    def __post_init__(self) -> None:
        for k in ("total_frames", "frames_per_batch"):
            v = getattr(self, k)
            _require(isinstance(v, int) and v >= 1, f"collector.{k}", v, "an int >= 1")


@dataclass
class LoggerConfig:
    """``backend``: ``csv`` (always written), ``wandb`` (offline by default, plus CSV) or
    ``none`` (CSV still written)."""

    backend: str = "csv"
    project: str = "quadrl"
    mode: str = "offline"
    log_every: int = 1

    def __post_init__(self) -> None:
        _require(
            self.backend in ("csv", "wandb", "none"),
            "logger.backend",
            self.backend,
            "one of csv, wandb, none",
        )
        _require(
            self.mode in ("offline", "online", "disabled"),
            "logger.mode",
            self.mode,
            "one of offline, online, disabled",
        )


@dataclass
class CheckpointConfig:
    every_iters: int = 8

    def __post_init__(self) -> None:
        _require(self.every_iters >= 1, "checkpoint.every_iters", self.every_iters, ">= 1")


@dataclass
class EvalConfig:
    enabled: bool = True
    plot: bool = True


@dataclass
class TrainConfig:
    seed: int = 0
    device: str = "cpu"
    torch_threads: int | None = 1
    resume: str | None = None
    progress: bool = True
    env: EnvConfig = field(default_factory=EnvConfig)
    sas: SasConfig = field(default_factory=SasConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    def __post_init__(self) -> None:
        _require(
            self.device.split(":")[0] in DEVICES_PREFIX,
            "device",
            self.device,
            "cpu, cuda, cuda:N or mps",
        )
        if self.torch_threads is not None:
            _require(self.torch_threads >= 1, "torch_threads", self.torch_threads, ">= 1 or null")
        _require(
            self.collector.frames_per_batch % self.env.num_envs == 0,
            "collector.frames_per_batch",
            self.collector.frames_per_batch,
            f"a multiple of env.num_envs={self.env.num_envs}",
        )
        _require(
            self.collector.frames_per_batch % self.algo.num_minibatches == 0,
            "algo.num_minibatches",
            self.algo.num_minibatches,
            f"a divisor of collector.frames_per_batch={self.collector.frames_per_batch}",
        )

    @property
    def variant(self) -> str:
        """What is actually trained, e.g. ``ppo_dwc_pd-param_iii`` or ``ppo``."""
        base = "ppo_dwc" if self.algo.loss == "dwc" else "ppo"
        return f"{base}_pd-{self.sas.name}" if self.sas.enabled else base


def register_configs() -> None:
    """Register the schemas so that YAML files are validated against them."""
    cs = ConfigStore.instance()
    cs.store(name="train_schema", node=TrainConfig)
    cs.store(group="env", name="env_schema", node=EnvConfig)
    cs.store(group="sas", name="sas_schema", node=SasConfig)
    cs.store(group="algo", name="algo_schema", node=AlgoConfig)
    cs.store(group="logger", name="logger_schema", node=LoggerConfig)


def to_train_config(cfg: DictConfig) -> TrainConfig:
    """Typed, validated config; raises :class:`ConfigError` naming the first bad key."""
    try:
        obj = OmegaConf.to_object(cfg)
    except ConfigError:
        raise
    except Exception as err:  # OmegaConf validation errors carry the key in their message
        raise ConfigError(str(err)) from None
    if not isinstance(obj, TrainConfig):
        raise ConfigError(f"expected a train config, got {type(obj).__name__}")
    return obj
