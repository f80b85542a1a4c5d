"""Entry points: evaluate from an eval config, and the end-of-training evaluation."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from quadrl.config import ConfigError, EnvConfig
from quadrl.controllers.laws import get_preset
from quadrl.controllers.pid import PIDGains
from quadrl.errors import CheckpointError
from quadrl.evaluation.config import DTYPES, EvalAppConfig
from quadrl.evaluation.controllers import (
    EvalController,
    PDBaseline,
    PIDBaseline,
    PolicyController,
)
from quadrl.evaluation.report import format_table
from quadrl.evaluation.rollout import evaluate
from quadrl.evaluation.scenarios import get_scenario
from quadrl.policies import load_policy
from quadrl.results.io import write_json
from quadrl.results.scoring import EvalResult, MetricOptions
from quadrl.rundir import RunDir

if TYPE_CHECKING:
    from quadrl.policies import LoadedPolicy

logger = logging.getLogger(__name__)

END_OF_TRAINING_SCENARIOS = ("tracking", "worst_case")
BASELINE_PRESET = "param_iii"
MAX_BAR_CONDITIONS = 24
"""At most this many (start, arm length) conditions get a ``mae_bars.png``."""


def build_controller(
    cfg: EvalAppConfig, env_overrides: dict[str, Any] | None = None
) -> tuple[EvalController, EnvConfig]:
    """The controller of a validated eval config and the env config to simulate it on.

    Loads the checkpoint for ``controller=policy``; an unreadable one raises ConfigError.
    With ``env_from_checkpoint``, ``env_overrides`` (``{"params.arm_length": 0.8}``, keys
    relative to ``env``) are applied on top of the checkpoint's env: an explicit airframe
    change is evaluated as asked, never dropped in favour of the training airframe.
    """
    name = cfg.controller.name
    if name == "pd":
        return PDBaseline.from_sas(cfg.sas), cfg.env
    if name == "pid":
        c = cfg.controller
        gains = None
        if c.k_p is not None and c.k_i is not None and c.k_d is not None:
            try:
                gains = PIDGains(k_p=tuple(c.k_p), k_i=tuple(c.k_i), k_d=tuple(c.k_d))  # type: ignore[arg-type]
            except ValueError as err:
                raise ConfigError(str(err)) from None
        return PIDBaseline(gains, c.integral_torque_limit), cfg.env
    assert cfg.checkpoint is not None
    try:
        loaded = load_policy(cfg.checkpoint, cfg.device)
    except CheckpointError:
        raise  # missing, truncated or mismatched: its own exit status (4)
    except (ValueError, FileNotFoundError, RuntimeError, KeyError) as err:
        raise ConfigError(f"checkpoint={cfg.checkpoint!r} could not be loaded: {err}") from None
    env_cfg = loaded.config.env if cfg.env_from_checkpoint else cfg.env
    if cfg.env_from_checkpoint and env_overrides:
        env_cfg = apply_env_overrides(env_cfg, env_overrides)
    return PolicyController(loaded), env_cfg


def apply_env_overrides(env_cfg: EnvConfig, overrides: dict[str, Any]) -> EnvConfig:
    """``env_cfg`` with ``overrides`` (dotted keys relative to ``env``; ``""`` = all of it)
    applied and validated again; raises ConfigError naming a bad value."""
    from omegaconf import OmegaConf

    node = OmegaConf.structured(env_cfg)
    try:
        for key, value in overrides.items():
            if key:
                OmegaConf.update(node, key, value, merge=False)
            else:
                node = OmegaConf.merge(node, value)
        obj = OmegaConf.to_object(node)
    except ConfigError:
        raise
    except Exception as err:
        raise ConfigError(" ".join(str(err).split())) from None
    assert isinstance(obj, EnvConfig)
    return obj


def run_eval(cfg: EvalAppConfig, env_overrides: dict[str, Any] | None = None) -> EvalResult:
    """Evaluate the configured controller on the configured scenario (one batched rollout);
    ``env_overrides`` as in :func:`build_controller`."""
    controller, env_cfg = build_controller(cfg, env_overrides)
    return evaluate(
        controller, cfg.scenario, env_cfg, cfg.device, cfg.metrics.options(), DTYPES[cfg.dtype]
    )


def write_outputs(result: EvalResult, out_dir: str | Path, plot: bool = True) -> dict[str, Path]:
    """``summary.json``, ``metrics.csv``, ``trajectories.npz`` and (with ``plot``) the
    attitude-response figure, plus the robustness figures where the scenario varies the arm
    length, all in ``out_dir``; returns the paths by kind."""
    paths = result.save(out_dir)
    if plot:
        from quadrl import plotting  # optional: matplotlib on demand

        out = Path(out_dir)
        paths["attitude_response"] = plotting.plot_attitude_responses(
            [paths["trajectories"]], out / RunDir.RESPONSE_PLOT
        )
        if len(set(result.trajectories.arm_length.tolist())) > 1:
            paths["error_vs_arm_length"] = plotting.plot_error_vs_arm_length(
                [paths["summary"]], out / "error_vs_arm_length.png"
            )
            paths["robustness_map"] = plotting.plot_robustness_map(
                [paths["summary"]], out / "robustness_map.png"
            )
        if (
            len(set(map(tuple, result.trajectories.initial_attitude_deg.tolist())))
            * len(set(result.trajectories.arm_length.tolist()))
            <= MAX_BAR_CONDITIONS
        ):  # beyond that the robustness map says it better
            paths["mae_bars"] = plotting.plot_mae_bars([paths["summary"]], out / "mae_bars.png")
    return paths


def end_of_training(
    loaded: LoadedPolicy,
    run_dir: str | Path,
    device: str = "cpu",
    plot: bool = True,
) -> str:
    """Evaluate a freshly trained policy next to PD-III on ``tracking`` and ``worst_case``.

    Both controllers run on the airframe of the training run (``loaded.config.env``).
    Writes ``<run_dir>/eval/<scenario>/<controller>/{summary.json, metrics.csv,
    trajectories.npz}``, the combined ``<run_dir>/eval.json`` (``{"policy", "frames",
    "baseline", "scenarios": {scenario: {controller: summary}}}``) and, with ``plot``,
    ``<run_dir>/attitude_response.png`` (drawn from the saved trajectories).

    Args:
        loaded: the trained policy (:func:`~quadrl.policies.load_policy`).
        run_dir: the training run dir.
        device: torch device of the rollouts.
        plot: write the figure.

    Returns:
        A table of per-axis steady-state MAE, settling time and IAE, policy next to PD-III.
    """
    rd = RunDir(run_dir)
    controllers: list[EvalController] = [
        PolicyController(loaded),
        PDBaseline(get_preset(BASELINE_PRESET), BASELINE_PRESET),
    ]
    results: list[EvalResult] = []
    npz: list[Path] = []
    scenarios: dict[str, dict[str, Any]] = {}
    for name in END_OF_TRAINING_SCENARIOS:
        scenario = get_scenario(name)
        for ctrl in controllers:
            res = evaluate(ctrl, scenario, loaded.config.env, device, MetricOptions())
            paths = res.save(rd.eval_dir(name, ctrl.label))
            npz.append(paths["trajectories"])
            scenarios.setdefault(name, {})[ctrl.label] = res.summary()
            results.append(res)
    write_json(
        rd.eval_summary,
        {
            "policy": loaded.name,
            "frames": loaded.frames,
            "baseline": controllers[1].label,
            "scenarios": scenarios,
        },
    )
    if plot:
        from quadrl.plotting import plot_attitude_responses  # optional: matplotlib on demand

        plot_attitude_responses(npz, rd.response_plot)
    logger.info("end-of-training evaluation written to %s", run_dir)
    return format_table(results)
