"""Structured config of ``scripts/eval.py`` (``conf/eval.yaml``) and its validation.

Groups: ``scenario/`` (:class:`~quadrl.evaluation.scenarios.ScenarioConfig`; its options are
the built-in :data:`~quadrl.evaluation.scenarios.SCENARIOS`, registered in Hydra's
ConfigStore by :func:`register_eval_configs`: one definition, no YAML copy), ``controller/``
(:class:`ControllerConfig`), ``sas/`` (the PD gains of ``controller=pd``) and ``env/`` (the
airframe, :class:`~quadrl.config.EnvConfig`). :func:`to_eval_config` returns the typed config
after every check, so that bad input fails before any work.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import torch
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from quadrl.checkpoint import resolve_checkpoint
from quadrl.config import (
    ConfigError,
    EnvConfig,
    SasConfig,
    check_device_available,
    check_keys,
    register_configs,
    variant_name,
)
from quadrl.evaluation.scenarios import SCENARIOS, ScenarioConfig, ScenarioError, expand
from quadrl.results.scoring import MetricOptions
from quadrl.rundir import RunDir
from quadrl.schema import doc

CONTROLLERS = ("policy", "pd", "pid")
DTYPES = {"float64": torch.float64, "float32": torch.float32}


@dataclass
class ControllerConfig:
    """What is evaluated: a trained policy or a baseline controller."""

    name: str = doc(
        "policy",
        help="policy (the checkpoint), pd (the PD law of the sas preset alone) or pid",
        valid="policy, pd, pid",
    )
    k_p: list[float] | None = doc(
        None,
        help="PID proportional gains (roll, pitch, yaw); null = the tuned default "
        "(-4, -4, -6); k_p, k_i, k_d are given together",
        unit="throttle/rad",
        valid="null or 3 numbers <= 0",
        source="decision 29",
    )
    k_i: list[float] | None = doc(
        None,
        help="PID integral gains; null = the tuned default (-16, -16, -8)",
        unit="throttle/(rad s)",
        valid="null or 3 numbers <= 0",
        source="decision 29",
    )
    k_d: list[float] | None = doc(
        None,
        help="PID rate gains; null = the tuned default (-0.2, -0.2, -0.7)",
        unit="throttle s/rad",
        valid="null or 3 numbers <= 0",
        source="decision 29",
    )
    integral_torque_limit: float | None = doc(
        None,
        help="PID anti-windup bound on |k_i * integral| per axis; null = the default 0.25",
        unit="throttle",
        valid="null or > 0",
        source="decision 29",
    )


_METRIC_DEFAULTS = {f.name: f.default for f in dataclasses.fields(MetricOptions)}


@dataclass
class MetricsConfig:
    """Metric settings, passed to :class:`~quadrl.results.scoring.MetricOptions`, whose
    defaults and checks these are (one source); this class adds the config's documentation."""

    band_deg: float = doc(
        _METRIC_DEFAULTS["band_deg"],
        help="settling band half-width; also the least initial error for overshoot and rise",
        unit="deg",
        valid="> 0",
        source="decision 26",
    )
    settling_hold_s: float = doc(
        _METRIC_DEFAULTS["settling_hold_s"],
        help="a run counts as settled only if it then stays in the band this long before the end",
        unit="s",
        valid=">= 0",
        source="decision 26",
    )
    steady_state_window_s: float = doc(
        _METRIC_DEFAULTS["steady_state_window_s"],
        help="the steady-state MAE is the mean |error| over this final stretch of the run",
        unit="s",
        valid="> 0, <= scenario.duration_s",
        source="decision 26",
    )
    rise_low: float = doc(
        _METRIC_DEFAULTS["rise_low"],
        help="rise time starts when the normalised response reaches this",
        unit="fraction",
        valid="0 <= rise_low < rise_high",
        source="decision 26",
    )
    rise_high: float = doc(
        _METRIC_DEFAULTS["rise_high"],
        help="rise time ends when the normalised response reaches this",
        unit="fraction",
        valid="rise_low < rise_high <= 1",
        source="decision 26",
    )

    def options(self) -> MetricOptions:
        return MetricOptions(**{name: getattr(self, name) for name in _METRIC_DEFAULTS})


@dataclass
class EvalAppConfig:
    """Config of ``scripts/eval.py`` (``conf/eval.yaml``).

    Sections: ``controller`` (what is evaluated), ``scenario`` (the runs), ``sas`` (PD gains
    of ``controller=pd``; a policy keeps the SAS it was trained with), ``env`` (the airframe;
    the scenario sets starts, target, duration and arm lengths) and
    ``metrics``.
    """

    checkpoint: str | None = doc(
        None,
        help="a checkpoint.pt or a training run dir (controller=policy only)",
        valid="null or an existing path",
    )
    device: str = doc("cpu", help="torch device of the rollout", valid="cpu, cuda, cuda:N, mps")
    dtype: str = doc(
        "float64",
        help="float64: a run's numbers do not depend on its batch; float32: the training numerics",
        valid="float64, float32",
    )
    env_from_checkpoint: bool = doc(
        True,
        help="with a checkpoint, simulate the airframe it was trained on (its env section) "
        "instead of this config's env",
    )
    plot: bool = doc(True, help="write the figures")
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    sas: SasConfig = field(default_factory=SasConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)


def register_eval_configs() -> None:
    """Register ``eval_schema`` (and the training schemas the shared groups may use), the
    built-in scenarios as the ``scenario`` group (``scenario=tracking`` ...), and the
    ``${eval_label:controller,sas,checkpoint}`` resolver of the run-dir name."""
    register_configs()
    cs = ConfigStore.instance()
    cs.store(name="eval_schema", node=EvalAppConfig)
    for name, scenario in SCENARIOS.items():
        cs.store(group="scenario", name=name, node=scenario)
    if not OmegaConf.has_resolver("eval_label"):
        OmegaConf.register_new_resolver("eval_label", eval_label)


def eval_label(controller: str, sas: str, checkpoint: str | None = None) -> str:
    """What an eval evaluates, for its dir name: ``pd-param_ii``, ``pid``, or for a policy
    the variant its run trained (read from the run's ``config.yaml``; ``policy`` if that
    cannot be read, the error is reported later by validation)."""
    if controller == "pd":
        return f"pd-{sas}"
    if controller != "policy" or not checkpoint:
        return str(controller)
    from pathlib import Path

    p = Path(str(checkpoint)).expanduser()
    cfg_path = RunDir(p if p.is_dir() else p.parent).config
    try:
        run_cfg = OmegaConf.load(cfg_path)
        name = variant_name(
            str(run_cfg.algo.loss),
            str(run_cfg.sas.name),
            bool(OmegaConf.select(run_cfg, "algo.dwc.is_loss", default=True)),
            bool(OmegaConf.select(run_cfg, "algo.dwc.reuse", default=False)),
        )
        return f"{name}_seed{run_cfg.seed}"
    except Exception:
        return "policy"


def _check_gains(cfg: ControllerConfig) -> None:
    for key in ("k_p", "k_i", "k_d"):
        v = getattr(cfg, key)
        ok = v is None or (
            len(v) == 3 and all(isinstance(x, int | float) and math.isfinite(x) for x in v)
        )
        if not ok:
            raise ConfigError(f"controller.{key}={v!r} is invalid: expected null or 3 gains")
    if (cfg.k_p is None) != (cfg.k_d is None) or (cfg.k_p is None) != (cfg.k_i is None):
        raise ConfigError("controller.k_p, k_i and k_d must be given together (or all null)")


def validate(cfg: EvalAppConfig) -> None:
    """Every check that does not need the checkpoint's content.

    Raises:
        ConfigError: a bad value.
        CheckpointNotFoundError: ``checkpoint=`` names no checkpoint.
    """
    name = cfg.controller.name
    if name not in CONTROLLERS:
        raise ConfigError(f"controller={name!r} is invalid: expected one of {CONTROLLERS}")
    if name == "policy":
        if cfg.checkpoint is None:
            raise ConfigError(
                "controller=policy needs a trained policy: pass checkpoint=PATH (a "
                "checkpoint.pt or a training run dir), or evaluate a baseline with "
                "controller=pd sas=param_iii or controller=pid"
            )
        resolve_checkpoint(cfg.checkpoint)  # CheckpointNotFoundError: exit status 4
    elif cfg.checkpoint is not None:
        raise ConfigError(
            f"checkpoint={cfg.checkpoint!r} was given with controller={name}: a checkpoint is "
            "evaluated with controller=policy (the default); drop one of the two"
        )
    if name == "pd" and not cfg.sas.enabled:
        raise ConfigError(
            "controller=pd needs PD gains, but sas=none: choose sas=param_i, param_ii or param_iii"
        )
    if name == "pid":
        _check_gains(cfg.controller)
    if cfg.dtype not in DTYPES:
        raise ConfigError(f"dtype={cfg.dtype!r} is invalid: expected one of {tuple(DTYPES)}")
    check_device_available(cfg.device)
    try:
        cfg.metrics.options()
        p = cfg.env.params
        runs = expand(cfg.scenario, p.dt, p.arm_length, p.angle_limit_deg)
    except (ScenarioError, ValueError) as err:
        raise ConfigError(str(err)) from None
    window = cfg.metrics.steady_state_window_s
    if window > runs.num_steps * p.dt:
        raise ConfigError(
            f"metrics.steady_state_window_s={window!r} is longer than "
            f"scenario.duration_s={cfg.scenario.duration_s!r}"
        )


def to_eval_config(cfg: DictConfig) -> EvalAppConfig:
    """Typed, validated eval config; raises ConfigError with a one-paragraph message."""
    check_keys(cfg, EvalAppConfig)
    try:
        obj = OmegaConf.to_object(cfg)
    except ConfigError:
        raise
    except Exception as err:  # OmegaConf validation errors name the key
        raise ConfigError(" ".join(str(err).split())) from None
    if not isinstance(obj, EvalAppConfig):
        raise ConfigError(f"expected an eval config, got {type(obj).__name__}")
    validate(obj)
    return obj
