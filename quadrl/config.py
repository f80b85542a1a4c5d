"""Structured config schemas (Hydra ConfigStore) with range validation.

These dataclasses hold the types, the defaults and the checks (the airframe's defaults come
from :mod:`quadrl.dynamics`); the YAML group files under ``conf/`` hold only how a preset
differs from them. :func:`to_train_config` turns a composed ``DictConfig`` into typed
objects and runs every check before any work starts; a failure raises :class:`ConfigError`
naming the key. :func:`load_train_config` does the same for a stored run's config.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, ListConfig, OmegaConf

from quadrl import bounds
from quadrl.cli import one_line
from quadrl.dynamics.nonideal import NonidealParams, check_value
from quadrl.dynamics.params import ANGLE_LIMIT_DEG, RATE_LIMIT_DEG, QuadrotorParams
from quadrl.dynamics.randomization import parse_distribution
from quadrl.errors import ConfigError
from quadrl.rundir import RunDir
from quadrl.schema import did_you_mean, doc

__all__ = [
    "ConfigError",
    "TrainConfig",
    "check_device_available",
    "check_keys",
    "load_train_config",
    "register_configs",
    "to_train_config",
]

LOSSES = ("clip", "dwc")
DEVICE_PATTERN = re.compile(r"cpu|mps|cuda(:\d+)?")
DEVICE_EXPECTED = "cpu, cuda, cuda:N (N a GPU index) or mps"


def _require(cond: bool, key: str, value: Any, expected: str) -> None:
    if not cond:
        raise ConfigError(f"{key}={value!r} is invalid: expected {expected}")


def _bound(check: Any, *args: Any, **kwargs: Any) -> None:
    """A :mod:`quadrl.bounds` check (the one definition, shared with the constructors),
    reported as :class:`ConfigError` under the config key passed in ``args``."""
    try:
        check(*args, **kwargs)
    except ValueError as err:
        raise ConfigError(str(err)) from None


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def check_device(value: Any, key: str = "device") -> None:
    """``cpu``, ``cuda``, ``cuda:N`` or ``mps`` (availability is checked where it is used)."""
    _require(
        isinstance(value, str) and DEVICE_PATTERN.fullmatch(value) is not None,
        key,
        value,
        DEVICE_EXPECTED,
    )


def check_device_available(value: Any, key: str = "device") -> None:
    """:func:`check_device`, and the device exists here: CUDA (and, for ``cuda:N``, a GPU
    of index N) or MPS available, so that a run fails before it takes a dir rather than at
    its first tensor."""
    check_device(value, key)
    import torch

    kind, _, index = value.partition(":")
    if kind == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError(f"{key}={value!r} is invalid: CUDA is not available on this machine")
        count = torch.cuda.device_count()
        if index and int(index) >= count:
            raise ConfigError(
                f"{key}={value!r} is invalid: this machine has {count} CUDA device(s) "
                f"(cuda:0 to cuda:{count - 1})"
            )
    if kind == "mps" and not torch.backends.mps.is_available():
        raise ConfigError(f"{key}={value!r} is invalid: MPS is not available on this machine")


_QP = {f.name: f.default for f in dataclasses.fields(QuadrotorParams)}
_NI = {f.name: f.default for f in dataclasses.fields(NonidealParams)}

_PARAMS_ERROR = re.compile(r"QuadrotorParams\.(\w+) must be (.*?)(?:, got .*)?$")


@dataclass
class ParamsConfig:
    """Airframe, SI units (Table 2 plus the decisions of docs/deviations.md); limits in degrees.

    The defaults are those of :class:`~quadrl.dynamics.params.QuadrotorParams` and
    :class:`~quadrl.dynamics.nonideal.NonidealParams` (one source); this class adds the
    config's documentation and reports their checks by config key.
    """

    arm_length: float = doc(
        _QP["arm_length"],
        help="L, rotor-to-centre distance",
        unit="m",
        valid="> 0",
        source="Table 2",
    )
    thrust_coeff: float = doc(
        _QP["thrust_coeff"],
        help="b, thrust per unit Omega^2",
        unit="N s^2",
        valid="> 0",
        source="Table 2",
    )
    yaw_coeff: float = doc(
        _QP["yaw_coeff"],
        help="K_psi = c * b, rotor reaction (yaw) torque per unit Omega^2",
        unit="N m s^2",
        valid="> 0",
        source="Table 2, decision 3",
    )
    rotor_inertia: float = doc(
        _QP["rotor_inertia"],
        help="I_p, rotor inertia in the gyroscopic term",
        unit="kg m^2",
        valid=">= 0",
        source="Table 2",
    )
    inertia_x: float = doc(
        _QP["inertia_x"], help="I_x, roll inertia", unit="kg m^2", valid="> 0", source="Table 2"
    )
    inertia_y: float = doc(
        _QP["inertia_y"], help="I_y, pitch inertia", unit="kg m^2", valid="> 0", source="Table 2"
    )
    inertia_z: float = doc(
        _QP["inertia_z"], help="I_z, yaw inertia", unit="kg m^2", valid="> 0", source="Table 2"
    )
    drag_x: float = doc(
        _QP["drag_x"],
        help="d_phi, roll rotational drag",
        unit="N m s",
        valid=">= 0",
        source="Table 2",
    )
    drag_y: float = doc(
        _QP["drag_y"],
        help="d_theta, pitch rotational drag",
        unit="N m s",
        valid=">= 0",
        source="Table 2",
    )
    drag_z: float = doc(
        _QP["drag_z"],
        help="d_psi, yaw rotational drag",
        unit="N m s",
        valid=">= 0",
        source="Table 2",
    )
    omega_max: float = doc(
        _QP["omega_max"],
        help="Omega_m, rotor speed at full throttle (throttle a = Omega^2 / Omega_m^2)",
        unit="rad/s",
        valid="> 0",
        source="decision 1",
    )
    total_lift: float = doc(
        _QP["total_lift"],
        help="T of Eq. 17: summed throttle of the four rotors when level",
        unit="throttle",
        valid="(0, 4]",
        source="decision 2",
    )
    dt: float = doc(_QP["dt"], help="control step", unit="s", valid="> 0", source="Table 1")
    rate_limit_deg: float = doc(
        RATE_LIMIT_DEG,
        help="body rates are clamped to +-this after every (sub-)step",
        unit="deg/s",
        valid="> 0",
        source="Sec. IV, decision 6",
    )
    angle_limit_deg: float = doc(
        ANGLE_LIMIT_DEG,
        help="flight envelope: an episode terminates when any angle leaves +-this",
        unit="deg",
        valid="(0, 90)",
        source="Sec. IV",
    )
    integrator: str = doc(
        _QP["integrator"],
        help="integration scheme of Eqs. 1-4",
        valid="euler, rk4",
        source="decision 5",
    )
    substeps: int = doc(
        _QP["substeps"],
        help="integration sub-steps per control step",
        valid="int >= 1",
        source="decision 5",
    )
    # actuator, sensor and disturbance models (quadrl.dynamics.NonidealParams); 0 = off
    motor_tau_rise: float = doc(
        _NI["motor_tau_rise"],
        help="time constant of the first-order rotor-speed lag while the rotor speeds up; "
        "0 = no lag (the paper)",
        unit="s",
        valid=">= 0",
        source="quadrl (docs/robust.md)",
    )
    motor_tau_fall: float = doc(
        _NI["motor_tau_fall"],
        help="rotor-speed lag time constant while the rotor slows down; 0 = no lag",
        unit="s",
        valid=">= 0",
        source="quadrl (docs/robust.md)",
    )
    command_delay: int = doc(
        _NI["command_delay"],
        help="whole control steps between a command and its application",
        unit="steps",
        valid="int >= 0",
        source="quadrl (docs/robust.md)",
    )
    noise_attitude_deg: float = doc(
        _NI["noise_attitude_deg"],
        help="std of the white noise on the observed attitude",
        unit="deg",
        valid=">= 0",
        source="quadrl (docs/robust.md)",
    )
    noise_rates_deg: float = doc(
        _NI["noise_rates_deg"],
        help="std of the white noise on the observed rates",
        unit="deg/s",
        valid=">= 0",
        source="quadrl (docs/robust.md)",
    )
    bias_attitude_deg: float = doc(
        _NI["bias_attitude_deg"],
        help="per-episode attitude bias, uniform in +-this per axis",
        unit="deg",
        valid=">= 0",
        source="quadrl (docs/robust.md)",
    )
    bias_rates_deg: float = doc(
        _NI["bias_rates_deg"],
        help="per-episode rate bias, uniform in +-this per axis",
        unit="deg/s",
        valid=">= 0",
        source="quadrl (docs/robust.md)",
    )
    disturbance_torque: float = doc(
        _NI["disturbance_torque"],
        help="constant external torque per episode, uniform in +-this x the control "
        "authority per axis",
        unit="fraction",
        valid=">= 0",
        source="quadrl (docs/robust.md)",
    )
    impulse_prob: float = doc(
        _NI["impulse_prob"],
        help="probability per env and step of a one-step torque impulse",
        valid="[0, 1]",
        source="quadrl (docs/robust.md)",
    )
    impulse_torque: float = doc(
        _NI["impulse_torque"],
        help="impulse torque, uniform in +-this x the control authority per axis",
        unit="fraction",
        valid=">= 0",
        source="quadrl (docs/robust.md)",
    )

    def __post_init__(self) -> None:
        # the dynamics' own checks (one definition of each bound), reported by config key
        values = {k: getattr(self, k) for k in QuadrotorParams.physical_fields()}
        for k in ("rate_limit_deg", "angle_limit_deg"):
            v = getattr(self, k)
            _require(_finite(v) and v > 0, f"env.params.{k}", v, "a finite angle > 0 (deg)")
        try:
            QuadrotorParams(
                **values,
                dt=self.dt,
                rate_limit=math.radians(self.rate_limit_deg),
                angle_limit=math.radians(self.angle_limit_deg),
                integrator=self.integrator,
                substeps=self.substeps,
            )
        except (TypeError, ValueError) as err:
            match = _PARAMS_ERROR.search(" ".join(str(err).split()))
            if match is None:
                raise ConfigError(f"env.params is invalid: {err}") from None
            name, expected = match.groups()
            if name in ("rate_limit", "angle_limit"):
                name, expected = f"{name}_deg", expected.replace("pi/2 rad", "90 deg")
            raise ConfigError(
                f"env.params.{name}={getattr(self, name)!r} is invalid: expected {expected}"
            ) from None


@dataclass
class EnvConfig:
    """The training task: batch, airframe, reward (Eq. 18), episodes, starts and targets."""

    num_envs: int = doc(
        1024,
        help="parallel simulated quadrotors (training batch width)",
        valid="int >= 1, divides collector.frames_per_batch",
        source="decision 15",
    )
    params: ParamsConfig = field(default_factory=ParamsConfig)
    alpha: float = doc(
        1.0,
        help="weight of the attitude-error norm in the reward -alpha |e| - beta |rates|^2",
        unit="1/rad",
        valid=">= 0",
        source="Table 1, Eq. 18, decision 24",
    )
    beta: float = doc(
        0.01,
        help="weight of the squared rate norm in the reward",
        unit="s^2/rad^2",
        valid=">= 0",
        source="Table 1, Eq. 18, decision 24",
    )
    termination_penalty: float | None = doc(
        None,
        help="penalty added when an episode leaves the envelope; null = automatic (worst "
        "in-envelope step reward x (steps left + 1)), 0 = none",
        unit="reward",
        valid="null or >= 0",
        source="decision 8",
    )
    episode_length_s: float = doc(
        5.0,
        help="training episodes are truncated after this",
        unit="s",
        valid="a whole number (>= 1) of params.dt steps",
        source="decision 19",
    )
    init_attitude_range_deg: float = doc(
        40.0,
        help="training starts: each angle uniform in +-this",
        unit="deg",
        valid="[0, params.angle_limit_deg]",
        source="decision 18",
    )
    init_rate_range_deg: float = doc(
        0.0,
        help="training starts: each body rate uniform in +-this (capped at the rate limit)",
        unit="deg/s",
        valid=">= 0",
        source="decision 18",
    )
    desired_attitude_deg: list[float] = doc(
        factory=lambda: [0.0, 0.0, 0.0],
        help="training target [roll, pitch, yaw]",
        unit="deg",
        valid="3 angles inside the envelope",
        source="decision 20",
    )
    desired_attitude_range_deg: float | None = doc(
        None,
        help="if set, a new target uniform in +-this at every reset (replaces "
        "desired_attitude_deg)",
        unit="deg",
        valid="null or [0, params.angle_limit_deg]",
        source="quadrl",
    )
    randomize_arm_length: list[float] | None = doc(
        None,
        help="if set, [low, high]: each env draws its arm length uniformly at every reset",
        unit="m",
        valid="null or [low, high], 0 < low <= high",
        source="quadrl",
    )
    distributions: dict[str, dict[str, Any]] = doc(
        factory=dict,
        help="named domain-randomisation distributions {name: {field: [low, high] or "
        "[low, high, log_uniform]}} over env.params fields (physical and actuator/sensor)",
        valid="fields of env.params except dt, limits, integrator, substeps; low <= high",
        source="quadrl (docs/robust.md)",
    )
    randomize: str | None = doc(
        None,
        help="the distribution each env draws from at every reset; null = none",
        valid="null or a key of env.distributions",
        source="quadrl (docs/robust.md)",
    )
    observe_action: bool = doc(
        False,
        help="append the commanded throttle (2 a - 1) to the observation",
        valid="true, false",
        source="quadrl (docs/robust.md)",
    )
    history: int = doc(
        1,
        help="observation frames stacked by TorchRL's CatFrames (1 = the current one only)",
        unit="frames",
        valid="int >= 1",
        source="quadrl (docs/robust.md)",
    )
    action_rate_penalty: float = doc(
        0.0,
        help="reward term -lambda sum_i |a_i(t) - a_i(t-1)| on the commanded throttles; "
        "0 = the paper's reward (Eq. 18)",
        valid=">= 0",
        source="quadrl (docs/robust.md; SimpleFlight)",
    )
    hover_penalty: float = doc(
        0.0,
        help="reward term -mu |mean_i a_i - hover throttle| on the commanded throttles: keeps "
        "the collective, which the attitude model leaves free, at the hover thrust; 0 = the "
        "paper's reward (Eq. 18)",
        valid=">= 0",
        source="quadrl (docs/robust.md)",
    )
    privileged_critic: bool = doc(
        False,
        help="asymmetric critic: it also reads the true parameters and state ('privileged')",
        valid="true, false",
        source="quadrl (docs/robust.md)",
    )
    stagger_start: bool = doc(
        False,
        help="first episode of each env starts at a random step count, so that episode ends "
        "are spread over time (later episodes stay spread)",
        source="docs/deviations.md row 37 (convergence measure)",
    )
    compile: bool = doc(
        False,
        help="torch.compile the env step's arithmetic (integration, reward, termination, "
        "observation); compiled at the first step (tens of seconds on a CPU), equal to the "
        "eager step to float rounding, not bit for bit",
        valid="bool",
        source="issue 8 (docs/benchmarks.md)",
    )
    obs_norm: bool = doc(
        False,
        help="normalise observations by their running mean and std (TorchRL VecNorm), "
        "clipped to +-obs_norm_clip; saved in checkpoints, applied by loaded policies",
        source="DISC (DISC.py l. 151-157)",
    )
    obs_norm_clip: float = doc(
        10.0, help="bound of the normalised observation", valid="> 0", source="DISC"
    )
    reward_scaling: bool = doc(
        False,
        help="divide the reward by the running std of the discounted return, then clip",
        source="DISC (DISC.py l. 159-161)",
    )
    reward_scaling_clip: float = doc(
        10.0, help="bound of the scaled reward", valid="> 0", source="DISC"
    )

    def __post_init__(self) -> None:
        _bound(bounds.count, self.num_envs, "env.num_envs")
        for k in ("alpha", "beta", "init_rate_range_deg", "action_rate_penalty", "hover_penalty"):
            _bound(bounds.nonnegative, getattr(self, k), f"env.{k}")
        _bound(bounds.whole_steps, self.episode_length_s, self.params.dt, "env.episode_length_s")
        limit = self.params.angle_limit_deg
        _bound(
            bounds.angle_range, self.init_attitude_range_deg, limit, "env.init_attitude_range_deg"
        )
        target = list(self.desired_attitude_deg)
        _bound(bounds.angles, target, limit, "env.desired_attitude_deg", size=3)
        if self.desired_attitude_range_deg is not None:
            d = self.desired_attitude_range_deg
            _bound(bounds.angle_range, d, limit, "env.desired_attitude_range_deg")
        if self.randomize_arm_length is not None:
            r = list(self.randomize_arm_length)
            _require(
                len(r) == 2 and all(_finite(x) for x in r) and 0 < r[0] <= r[1],
                "env.randomize_arm_length",
                r,
                "[low, high] with 0 < low <= high (m)",
            )
        for k in ("obs_norm_clip", "reward_scaling_clip"):
            v = getattr(self, k)
            _require(_finite(v) and v > 0, f"env.{k}", v, "a finite number > 0")
        if self.termination_penalty is not None:
            _bound(bounds.nonnegative, self.termination_penalty, "env.termination_penalty")
        _require(isinstance(self.compile, bool), "env.compile", self.compile, "true or false")
        _check_env_models(self)


def _check_env_models(cfg: EnvConfig) -> None:
    """The actuator/sensor fields, the distributions and the observation options."""

    for name in NonidealParams.fields():
        try:
            check_value(name, getattr(cfg.params, name))
        except (TypeError, ValueError) as err:
            raise ConfigError(f"env.params.{name}={getattr(cfg.params, name)!r}: {err}") from None
    for dist_name, spec in cfg.distributions.items():
        try:
            parse_distribution(spec, where=f"env.distributions.{dist_name}")
        except ValueError as err:
            raise ConfigError(str(err)) from None
    _require(
        cfg.randomize is None or cfg.randomize in cfg.distributions,
        "env.randomize",
        cfg.randomize,
        f"null or one of env.distributions {sorted(cfg.distributions)}",
    )
    _require(
        isinstance(cfg.history, int) and not isinstance(cfg.history, bool) and cfg.history >= 1,
        "env.history",
        cfg.history,
        "an int >= 1 (observation frames)",
    )


@dataclass
class SasConfig:
    """PD stability augmentation (Table 3); ``name: none`` disables it."""

    name: str = doc(
        "none",
        help="preset name (param_i, param_ii, param_iii: Table 3); none disables the SAS",
        valid="none, or any label with k_p and k_d set",
        source="Table 3",
    )
    k_p: list[float] | None = doc(
        None,
        help="proportional gains (roll, pitch, yaw) of tau = k_p e + k_d rate (Eq. 16)",
        unit="throttle/rad",
        valid="3 finite numbers (negative = stabilising)",
        source="Table 3, decision 7",
    )
    k_d: list[float] | None = doc(
        None,
        help="rate gains (roll, pitch, yaw) of Eq. 16",
        unit="throttle s/rad",
        valid="3 finite numbers (negative = stabilising)",
        source="Table 3, decision 7",
    )
    residual_limit: float = doc(
        0.5,
        help="the agent's residual a' (Eq. 14) lies in +-this per rotor; the applied "
        "throttle is clip(k(s) + a', 0, 1)",
        unit="throttle",
        valid="> 0",
        source="decision 17",
    )
    fused: bool = doc(
        True,
        help="apply the law inside the env step (QuadrotorAttitudeEnv.fuse_sas: the same "
        "numbers as TransformedEnv + StabilityAugmentationTransform, less per-step work)",
        valid="bool",
        source="docs/benchmarks.md",
    )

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
        _bound(bounds.residual_limit, self.residual_limit, "sas.residual_limit")

    @property
    def enabled(self) -> bool:
        return self.name != "none"


@dataclass
class DwcConfig:
    """Dimension-wise clipping (DISC) options; used when ``algo.loss == "dwc"``."""

    aggregation: str = doc(
        "product",
        help="how the clipped per-dimension ratios combine: product (DISC) or mean (ablation)",
        valid="product, mean",
        source="DISC, decision 10",
    )
    self_normalize: bool = doc(
        True,
        help="divide the surrogate by stop-gradient(mean ratio) over the minibatch",
        source="DISC",
    )
    is_loss: bool = doc(
        True, help="add the IS loss alpha_IS * J_IS (Eq. 11)", source="Eq. 11, DISC"
    )
    alpha_is_init: float = doc(
        1.0,
        help="initial alpha_IS, the weight of J_IS",
        valid="[alpha_is_min, alpha_is_max]",
        source="DISC",
    )
    is_target: float = doc(0.001, help="J_target of Eq. 12", valid="> 0", source="Eq. 12, DISC")
    is_factor: float = doc(
        2.0,
        help="k of Eq. 12: alpha_IS doubles above k J_target and halves below J_target / k",
        valid="> 1",
        source="Eq. 12, decision 11",
    )
    alpha_is_min: float = doc(
        2.0**-10, help="lower clamp of alpha_IS", valid="> 0, <= alpha_is_init", source="DISC"
    )
    alpha_is_max: float = doc(
        64.0, help="upper clamp of alpha_IS", valid=">= alpha_is_init", source="DISC"
    )
    clip_epsilon: float | None = doc(
        None,
        help="DWC's own clip eps (DISC: 0.4); null = algo.clip_epsilon",
        valid="null or (0, 1)",
        source="DISC",
    )
    reuse: bool = doc(
        False,
        help="reuse recent batches (Algorithm 1 line 9) with truncated-IS GAE",
        source="DISC, decision 12",
    )
    reuse_capacity: int = doc(
        64, help="batches kept for reuse", unit="batches", valid="int >= 1", source="DISC"
    )
    reuse_max_deviation: float = doc(
        0.1,
        help="an old batch is used while mean |rho_d - 1| <= this",
        valid="> 0",
        source="DISC",
    )
    is_weighted_advantage: bool = doc(
        True,
        help="with reuse: normalise advantages with DISC's IS weights c = min(1, rho)",
        source="DISC (DISC.py l. 107-109)",
    )

    def __post_init__(self) -> None:
        _bound(bounds.aggregation, self.aggregation, "algo.dwc.aggregation")
        _bound(bounds.is_target, self.is_target, "algo.dwc.is_target")
        _bound(bounds.is_factor, self.is_factor, "algo.dwc.is_factor")
        _bound(
            bounds.alpha_is,
            self.alpha_is_init,
            self.alpha_is_min,
            self.alpha_is_max,
            "algo.dwc.alpha_is_init",
            "algo.dwc.alpha_is_min/max",
        )
        if self.clip_epsilon is not None:  # null: algo.clip_epsilon
            _bound(bounds.clip_epsilon, self.clip_epsilon, "algo.dwc.clip_epsilon")
        _bound(bounds.reuse_capacity, self.reuse_capacity, "algo.dwc.reuse_capacity")
        _bound(bounds.ratio_deviation, self.reuse_max_deviation, "algo.dwc.reuse_max_deviation")


@dataclass
class AlgoConfig:
    """The PPO update (Sec. II.B-C, Table 1)."""

    name: str = doc(
        "ppo_dwc_pd",
        help="preset name (a label: what trains is set by loss and sas)",
        source="quadrl",
    )
    loss: str = doc(
        "dwc",
        help="clip: PPO's joint-ratio clip (TorchRL ClipPPOLoss); dwc: dimension-wise clip",
        valid="clip, dwc",
        source="Eqs. 10-13",
    )
    clip_epsilon: float = doc(
        0.2, help="clip range eps of the ratio (Eqs. 6, 13)", valid="(0, 1)", source="decision 31"
    )
    entropy_coeff: float = doc(
        0.01, help="weight of the entropy bonus (0 = none)", valid=">= 0", source="decision 9"
    )
    critic_coeff: float = doc(
        0.5, help="weight of the value loss (L2)", valid=">= 0", source="decision 9"
    )
    gamma: float = doc(0.99, help="discount factor", valid="[0, 1]", source="Table 1")
    lmbda: float = doc(0.95, help="GAE lambda", valid="[0, 1]", source="decision 16")
    num_epochs: int = doc(
        4, help="passes over each collected batch", valid="int >= 1", source="decision 15"
    )
    num_minibatches: int = doc(
        4,
        help="minibatches per epoch",
        valid="int >= 1, divides collector.frames_per_batch",
        source="decision 15",
    )
    normalize_advantage: bool = doc(
        True,
        help="standardise the advantages of each minibatch (mean 0, std 1)",
        source="decision 22",
    )
    clip_value: float | None = doc(
        None,
        help="PPO2 clipped value loss: the value prediction clipped to +-this around its "
        "old value, the larger of the two squared errors; null = no clip",
        valid="null or > 0",
        source="DISC (DISC.py l. 68-74)",
    )
    dwc: DwcConfig = field(default_factory=DwcConfig)

    def __post_init__(self) -> None:
        _require(self.loss in LOSSES, "algo.loss", self.loss, f"one of {LOSSES}")
        _bound(bounds.clip_epsilon, self.clip_epsilon, "algo.clip_epsilon")
        for k in ("entropy_coeff", "critic_coeff"):
            v = getattr(self, k)
            _require(_finite(v) and v >= 0, f"algo.{k}", v, ">= 0")
        for k in ("gamma", "lmbda"):
            _bound(bounds.discount, getattr(self, k), f"algo.{k}")
        for k in ("num_epochs", "num_minibatches"):
            v = getattr(self, k)
            _require(_int(v) and v >= 1, f"algo.{k}", v, "an int >= 1")
        if self.clip_value is not None:
            _require(
                _finite(self.clip_value) and self.clip_value > 0,
                "algo.clip_value",
                self.clip_value,
                "null (no value clipping) or a finite number > 0",
            )

    @property
    def dwc_clip_epsilon(self) -> float:
        """The DWC loss's clip ``eps``: ``algo.dwc.clip_epsilon``, else ``algo.clip_epsilon``."""
        eps = self.dwc.clip_epsilon
        return self.clip_epsilon if eps is None else eps


@dataclass
class ModelConfig:
    """Actor and critic (Sec. II.C); the policy distribution: docs/deviations.md."""

    hidden: int = doc(
        64, help="units per hidden layer (tanh)", valid="int >= 1", source="Sec. II.C"
    )
    depth: int = doc(2, help="hidden layers", valid="int >= 1", source="Sec. II.C")
    per_rotor: bool = doc(
        False,
        help="one policy sub-network per rotor (Fig. 4) instead of one shared network",
        source="decision 14",
    )
    init: str = doc(
        "orthogonal",
        help="weight initialisation: orthogonal (small last layer) or normal (N(0, 1))",
        valid="orthogonal, normal",
        source="decision 13",
    )
    init_std: float = doc(
        0.5,
        help="initial policy std (state-independent, learnt)",
        unit="action half-width",
        valid="> 0",
        source="decision 21",
    )

    def __post_init__(self) -> None:
        for k in ("hidden", "depth"):
            v = getattr(self, k)
            _require(_int(v) and v >= 1, f"model.{k}", v, "an int >= 1")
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
    """Adam on the actor and critic together."""

    lr: float = doc(
        3e-4, help="Adam learning rate (at the start)", valid="> 0", source="decision 15"
    )
    max_grad_norm: float | None = doc(
        0.5,
        help="clip the global gradient norm of each minibatch step to this; null = no "
        "clipping (the norm is still logged as grad_norm)",
        valid="null or > 0",
        source="decision 22",
    )
    anneal_lr: bool = doc(
        True,
        help="decay the learning rate linearly to lr_min over collector.total_frames",
        source="decision 15",
    )
    lr_min: float = doc(
        0.0,
        help="floor of the annealed learning rate (DISC: 1e-4)",
        valid="[0, optim.lr]",
        source="DISC (DISC.py l. 397)",
    )
    eps: float = doc(1e-5, help="Adam epsilon", valid="> 0", source="decision 22")

    def __post_init__(self) -> None:
        _require(_finite(self.lr) and self.lr > 0, "optim.lr", self.lr, "a finite number > 0")
        if self.max_grad_norm is not None:
            _require(
                _finite(self.max_grad_norm) and self.max_grad_norm > 0,
                "optim.max_grad_norm",
                self.max_grad_norm,
                "null (no clipping) or > 0",
            )
        _require(
            _finite(self.lr_min) and 0 <= self.lr_min <= self.lr,
            "optim.lr_min",
            self.lr_min,
            f"0 <= lr_min <= optim.lr={self.lr}",
        )
        _require(_finite(self.eps) and self.eps > 0, "optim.eps", self.eps, "> 0")


@dataclass
class CollectorConfig:
    """How much is collected: frames are env steps summed over the batch."""

    total_frames: int = doc(
        3_276_800,
        help="training budget, a whole number of iterations (refused otherwise, never rounded)",
        unit="frames",
        valid="int >= 1, a multiple of frames_per_batch",
        source="decision 15",
    )
    frames_per_batch: int = doc(
        32_768,
        help="frames collected per iteration (num_envs x steps per env)",
        unit="frames",
        valid="int >= 1, a multiple of env.num_envs",
        source="decision 15",
    )

    def __post_init__(self) -> None:
        for k in ("total_frames", "frames_per_batch"):
            v = getattr(self, k)
            _require(_int(v) and v >= 1, f"collector.{k}", v, "an int >= 1")
        fpb = self.frames_per_batch
        _require(
            self.total_frames % fpb == 0,
            "collector.total_frames",
            self.total_frames,
            f"a multiple of collector.frames_per_batch={fpb} (whole iterations), e.g. "
            f"{max(1, round(self.total_frames / fpb)) * fpb}",
        )


@dataclass
class LoggerConfig:
    """``backend``: ``csv`` (always written), ``wandb`` (offline by default, plus CSV) or
    ``none`` (CSV still written)."""

    backend: str = doc(
        "csv",
        help="csv, wandb (plus CSV) or none (CSV still written)",
        valid="csv, wandb, none",
    )
    project: str = doc("quadrl", help="wandb project name")
    mode: str = doc(
        "offline",
        help="wandb mode; offline never touches the network (wandb sync later)",
        valid="offline, online, disabled",
    )
    log_every: int = doc(
        1, help="log the scalars every this many iterations (and the last)", valid="int >= 1"
    )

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
        _require(
            _int(self.log_every) and self.log_every >= 1,
            "logger.log_every",
            self.log_every,
            "an int >= 1",
        )
        _require(bool(self.project), "logger.project", self.project, "a non-empty name")


@dataclass
class CheckpointConfig:
    """Checkpoints (written atomically; always at the end)."""

    every_iters: int = doc(
        8, help="write checkpoint.pt every this many iterations", valid="int >= 1"
    )

    def __post_init__(self) -> None:
        _require(
            _int(self.every_iters) and self.every_iters >= 1,
            "checkpoint.every_iters",
            self.every_iters,
            "an int >= 1",
        )


@dataclass
class EvalConfig:
    """The end-of-training evaluation."""

    enabled: bool = doc(
        True,
        help="evaluate the trained policy next to PD-III on tracking and worst_case",
    )
    plot: bool = doc(True, help="draw attitude_response.png of that evaluation")
    convergence_every: int = doc(
        0,
        help="every k iterations (0 = never) fly the policy's mean from convergence_starts "
        "fixed start attitudes for one episode; logs eval_return, eval_error_deg",
        valid="int >= 0",
        source="docs/deviations.md row 37",
    )
    convergence_starts: int = doc(
        64,
        help="start attitudes of that evaluation",
        valid="int >= 1",
        source="docs/deviations.md row 37",
    )
    convergence_seed: int = doc(
        12345,
        help="seed of the start attitudes (the same set in every run)",
        valid="int >= 0",
        source="docs/deviations.md row 37",
    )

    def __post_init__(self) -> None:
        _require(
            isinstance(self.convergence_every, int) and self.convergence_every >= 0,
            "eval.convergence_every",
            self.convergence_every,
            "an int >= 0 (0: off)",
        )
        _require(
            isinstance(self.convergence_starts, int) and self.convergence_starts >= 1,
            "eval.convergence_starts",
            self.convergence_starts,
            "an int >= 1",
        )
        s = self.convergence_seed  # as seed: a generator's seed, refused by torch beyond 64 bits
        _require(_int(s) and 0 <= s < 2**63, "eval.convergence_seed", s, "an int >= 0")


@dataclass
class RegimeConfig:
    """Which training regime (``conf/regime/``) set the hyperparameters."""

    name: str = doc(
        "default",
        help="label of the conf/regime option (default, paper, disc, robust); the values it sets "
        "are ordinary keys",
        source="docs/deviations.md rows 32-35",
    )


@dataclass
class TrainConfig:
    """Config of ``scripts/train.py`` (``conf/config.yaml``)."""

    seed: int = doc(0, help="seed of torch and of the env's generator", valid="int >= 0")
    device: str = doc("cpu", help="torch device", valid="cpu, cuda, cuda:N, mps")
    torch_threads: int | None = doc(
        0,
        help="torch intra-op threads: 0 = auto (1 + idle cores by the load average, re-read "
        "every iteration, at most 4, logged as the scalar torch_threads); N = exactly N; "
        "null = torch's default",
        valid="null or int >= 0",
        source="docs/benchmarks.md",
    )
    compile: bool = doc(
        False,
        help="torch.compile the loss forward/backward and (Collector compile_policy) the "
        "collection policy; slower on CPU",
        valid="bool",
        source="docs/benchmarks.md",
    )
    resume: str | None = doc(
        None,
        help="auto = continue this run dir's checkpoint if there is one, else start; or a "
        "checkpoint.pt (or its run dir) to continue in its own dir, with that run's config "
        "(docs/reliability.md)",
        valid="null, auto or an existing path",
    )
    progress: bool = doc(True, help="show a progress bar")
    env: EnvConfig = field(default_factory=EnvConfig)
    sas: SasConfig = field(default_factory=SasConfig)
    algo: AlgoConfig = field(default_factory=AlgoConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    regime: RegimeConfig = field(default_factory=RegimeConfig)

    def __post_init__(self) -> None:
        check_device(self.device)
        _require(_int(self.seed) and 0 <= self.seed < 2**63, "seed", self.seed, "an int >= 0")
        if self.torch_threads is not None:
            _require(
                _int(self.torch_threads) and self.torch_threads >= 0,
                "torch_threads",
                self.torch_threads,
                ">= 1, 0 (auto: idle cores) or null",
            )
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
        """What is actually trained, e.g. ``ppo_dwc_pd-param_iii`` or ``ppo``; DWC without
        ``J_IS`` adds ``_nojis``, with batch reuse ``_reuse`` (``ppo_dwc_nojis``)."""
        d = self.algo.dwc
        return variant_name(self.algo.loss, self.sas.name, d.is_loss, d.reuse)


def variant_name(loss: str, sas_name: str, is_loss: bool = True, reuse: bool = False) -> str:
    """The trained variant from the loss and the SAS set: ``ppo``, ``ppo_dwc``,
    ``ppo_pd-<sas>`` or ``ppo_dwc_pd-<sas>`` (whatever the ``algo=`` preset was called); DWC
    without J_IS adds ``_nojis``, DWC with batch reuse ``_reuse``."""
    base = "ppo"
    if loss == "dwc":
        base = "ppo_dwc" + ("" if is_loss else "_nojis") + ("_reuse" if reuse else "")
    return base if sas_name == "none" else f"{base}_pd-{sas_name}"


# ConfigStore entries that importing torchrl.trainers.algorithms.configs adds and that
# break quadrl's apps in the same process: Hydra validates conf/logger/{csv,wandb}.yaml
# against TorchRL's nodes of the same names (its deprecated automatic schema matching), and
# TorchRL's `checkpoint`, `model` and `collector` groups turn overrides of quadrl's keys of
# those names (eval's `checkpoint=PATH`, `~model`) into group overrides.
# register_configs drops them; quadrl.integrations.configs stores TorchRL's under torchrl_*.
_TORCHRL_CLASHES = {
    "logger": ("csv.yaml", "wandb.yaml"),
    "checkpoint": None,
    "model": None,
    "collector": None,
}


def register_configs() -> None:
    """Register the schema so that the YAML files are validated against it, and the
    ``${variant:loss,sas}`` resolver the run-dir names use.

    Only the root schema is stored: a schema stored in a group (``algo/algo_schema``) would be
    offered by Hydra as a choice and train a mislabelled run.
    """
    cs = ConfigStore.instance()
    for group, names in _TORCHRL_CLASHES.items():
        if names is None:
            cs.repo.pop(group, None)
        else:
            for name in names:
                cs.repo.get(group, {}).pop(name, None)
    cs.store(name="train_schema", node=TrainConfig)
    if not OmegaConf.has_resolver("variant"):
        OmegaConf.register_new_resolver("variant", variant_name)


def _leaf_keys(node: Any, prefix: str = "") -> list[str]:
    """Dotted paths of the leaves under ``node`` (``node`` itself if it is a leaf)."""
    if not isinstance(node, DictConfig) or len(node) == 0:
        return [prefix.rstrip(".")]
    out: list[str] = []
    for k in map(str, node.keys()):
        out.extend(_leaf_keys(node._get_node(k), f"{prefix}{k}."))
    return out


def check_keys(cfg: DictConfig, schema: type) -> None:
    """Every key of ``cfg`` exists in ``schema`` and no schema key was removed.

    Hydra lets ``+key=value`` add a key the schema does not know and ``~key`` delete one it
    needs; both are refused here, exactly like a misspelt plain override, with the nearest
    valid key suggested.
    """
    ref = OmegaConf.structured(schema)
    valid = _leaf_keys(ref)

    def walk(node: Any, ref_node: Any, prefix: str) -> None:
        if not isinstance(ref_node, DictConfig) or ref_node._metadata.object_type in (None, dict):
            return
        if not isinstance(node, DictConfig):
            return  # a wrong type is reported by the schema conversion
        for k in map(str, node.keys()):
            path = f"{prefix}{k}"
            if k not in ref_node:
                bad = _leaf_keys(node._get_node(k), path + ".")[0]
                raise ConfigError(f"{bad} is not a config key{did_you_mean(bad, valid)}")
            walk(node._get_node(k), ref_node._get_node(k), path + ".")
        for k in map(str, ref_node.keys()):
            if k not in node:
                raise ConfigError(
                    f"{prefix}{k} was removed (~{prefix}{k}): every key needs a value; "
                    "set it instead"
                )

    walk(cfg, ref, "")


_BOOL_SPELLINGS = ("true", "false")


def parse_overrides(overrides: list[str]) -> list[Any]:
    """Hydra's parse of command-line overrides (``Override`` objects).

    Raises:
        ConfigError: an override the grammar rejects (its message on one line).
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        return OverridesParser.create().parse_overrides(list(overrides))
    except Exception as err:  # the grammar's messages span lines
        raise ConfigError(one_line(err)) from None


def check_override_types(overrides: list[str] | None, schema: type) -> None:
    """Refuse an override that OmegaConf would coerce into a bool key of ``schema``.

    OmegaConf turns any int (``compile=2``, ``eval.enabled=-1``) and strings such as
    ``yes``, ``on`` or ``1`` into ``True`` without a word; a bool key here takes ``true`` or
    ``false`` only (``null`` where the key is optional). Sweeps (``a=true,false``) are
    checked per job, where each value is single; interpolations are left to OmegaConf.

    Raises:
        ConfigError: an override of a bool key with another value, or one Hydra cannot
            parse.
    """
    if not overrides:
        return
    from omegaconf.nodes import BooleanNode

    ref = OmegaConf.structured(schema)
    for o in parse_overrides(overrides):
        if o.is_delete() or o.is_sweep_override() or o.package is not None:
            continue
        node: Any = ref
        for part in o.key_or_group.split("."):
            node = (
                node._get_node(part, validate_access=False)
                if isinstance(node, DictConfig)
                else None
            )
        if not isinstance(node, BooleanNode):
            continue  # a group, an unknown key (check_keys names it) or another type
        value = o.value()
        if isinstance(value, bool) or (value is None and node._is_optional()):
            continue
        if isinstance(value, str) and (value.lower() in _BOOL_SPELLINGS or "${" in value):
            continue
        raise ConfigError(
            f"{o.key_or_group}={o.get_value_element_as_str()} is invalid: "
            f"{o.key_or_group} takes true or false" + (" (or null)" if node._is_optional() else "")
        )


def flat_value(value: Any) -> Any:
    """A config value as plain containers (for comparisons and summaries)."""
    if isinstance(value, DictConfig | ListConfig):
        return OmegaConf.to_container(value, resolve=True)
    return value


def to_train_config(cfg: DictConfig) -> TrainConfig:
    """Typed, validated config; raises :class:`ConfigError` naming the first bad key."""
    check_keys(cfg, TrainConfig)
    try:
        obj = OmegaConf.to_object(cfg)
    except ConfigError:
        raise
    except Exception as err:  # OmegaConf validation errors carry the key in their message
        raise ConfigError(" ".join(str(err).split())) from None
    if not isinstance(obj, TrainConfig):
        raise ConfigError(f"expected a train config, got {type(obj).__name__}")
    return obj


def load_train_config(source: DictConfig | dict[str, Any] | str | Path) -> TrainConfig:
    """A stored run's typed, validated config: ``source`` is a run's ``config.yaml`` (its
    path, or the run dir holding it) or a plain/Omega mapping (e.g. a checkpoint's
    ``config``), merged over the schema so that keys added since it was written take their
    defaults. Raises :class:`ConfigError` naming the first bad key (a missing file:
    FileNotFoundError)."""
    if isinstance(source, str | Path):
        path = Path(source)
        loaded = OmegaConf.load(RunDir(path).config if path.is_dir() else path)
        if not isinstance(loaded, DictConfig):
            raise ConfigError(f"{path} does not hold a config mapping")
        node = loaded
    else:
        node = OmegaConf.create(source) if isinstance(source, dict) else source
    return to_train_config(over_schema(node))


def over_schema(node: DictConfig | dict[str, Any]) -> DictConfig:
    """``node`` merged over :class:`TrainConfig`'s schema (typed, defaults for absent keys);
    a wrong type or an unknown key raises :class:`ConfigError`."""
    try:
        merged = OmegaConf.merge(OmegaConf.structured(TrainConfig), node)
    except Exception as err:
        raise ConfigError(" ".join(str(err).split())) from None
    assert isinstance(merged, DictConfig)
    return merged
