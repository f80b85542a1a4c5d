"""What ``scripts/eval.py`` does, as a function: validate, own the output dir, evaluate, write.

Explicit overrides are never ignored: with a checkpoint, ``env.*`` overrides are applied on
top of the airframe the policy was trained on (evaluation on another airframe) and are
recorded in ``summary.json``; ``sas=`` is refused, since a policy is evaluated with the SAS
it was trained with.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from quadrl.config import check_override_types, flat_value
from quadrl.errors import ConfigError, RunDirError
from quadrl.evaluation import api
from quadrl.evaluation.config import DTYPES, EvalAppConfig, to_eval_config
from quadrl.evaluation.report import format_table
from quadrl.evaluation.rollout import evaluate
from quadrl.results.io import write_json
from quadrl.rundir import (
    RunDir,
    record_failure,
    remove_if_empty,
    write_status,
)
from quadrl.training.run import override_keys

log = logging.getLogger(__name__)


def explicit_env_overrides(
    cfg: DictConfig, app: EvalAppConfig, overrides: list[str]
) -> dict[str, Any]:
    """The ``env.*`` overrides given on the command line (keys relative to ``env``).

    Raises:
        ConfigError: ``sas=`` / ``sas.*`` given with ``controller=policy``.
    """
    keys = override_keys(overrides)
    if app.controller.name == "policy":
        bad = [k for k in keys if k == "sas" or k.startswith("sas.")]
        if bad:
            raise ConfigError(
                f"{bad[0]}= applies to controller=pd: a policy is evaluated with the SAS it was "
                "trained with (its checkpoint's sas); drop the override"
            )
    return {
        k[len("env.") :] if k != "env" else "": flat_value(OmegaConf.select(cfg, k))
        for k in keys
        if k == "env" or k.startswith("env.")
    }


def evaluate_into(cfg: DictConfig, out_dir: str | Path, overrides: list[str]) -> str:
    """Evaluate the composed eval config into ``out_dir``; returns the printed table.

    Everything that can fail on bad input (config, checkpoint, overrides) is checked before
    the dir is taken; a dir that already holds an evaluation is refused (RunDirError), and
    a command that fails before writing leaves no dir behind.
    """
    out_dir = Path(out_dir)
    rd = RunDir(out_dir, RunDir.EVAL_ARTEFACTS)
    ours = False  # the dir was taken empty: a failure from here on is recorded in it
    try:
        check_override_types(overrides, EvalAppConfig)
        app = to_eval_config(cfg)
        env_overrides = explicit_env_overrides(cfg, app, overrides)
        controller, env_cfg = api.build_controller(app, env_overrides)
        rd.acquire()
        existing = rd.existing()
        if existing:
            raise RunDirError(
                f"{out_dir} already holds an evaluation ({', '.join(existing)}): choose "
                "another hydra.run.dir"
            )
        ours = True
        rd.attach_log(RunDir.EVAL_LOG)
        result = evaluate(
            controller, app.scenario, env_cfg, app.device, app.metrics.options(), DTYPES[app.dtype]
        )
        paths = api.write_outputs(result, out_dir, plot=app.plot)
        _record_overrides(paths["summary"], overrides, env_overrides)
        rd.config.write_text(OmegaConf.to_yaml(cfg))
        write_status(rd, "finished", overrides=list(overrides), **_status_fields(result))
    except BaseException as err:
        if ours and _written(out_dir):  # partial outputs: FAILED says why they are partial
            record_failure(rd, err, overrides)
        rd.release()
        _discard_unused(out_dir)
        raise
    rd.release()
    runs = result.trajectories.num_runs
    parts = [format_table([result], per_run=True)] if 1 < runs <= 40 else []
    parts.append(format_table([result]))
    return "\n".join(parts)


def _record_overrides(summary: Path, overrides: list[str], env_overrides: dict[str, Any]) -> None:
    data = json.loads(summary.read_text())
    data["overrides"] = list(overrides)
    data["env_overrides"] = env_overrides
    write_json(summary, data)


def _status_fields(result: Any) -> dict[str, Any]:
    """What a sweep summary shows of a finished evaluation (``status.json``)."""
    import numpy as np

    mae = np.asarray(result.metrics["steady_state_mae_deg"], dtype=float)
    finite = mae[np.isfinite(mae)]
    return {
        "scenario": result.scenario_name,
        "controller": result.controller,
        "runs": int(result.trajectories.num_runs),
        "left_envelope": int(np.sum(result.trajectories.left_envelope)),
        "steady_state_mae_deg": float(finite.mean()) if finite.size else None,
    }


def _written(out_dir: Path) -> bool:
    try:
        return any(p.name != RunDir.LOCK for p in out_dir.iterdir())
    except OSError:
        return False


def _discard_unused(out_dir: Path) -> None:
    """Remove the dir if nothing but our lock file is in it."""
    try:
        names = {p.name for p in out_dir.iterdir()}
    except OSError:
        return
    if names <= {RunDir.LOCK}:
        (out_dir / RunDir.LOCK).unlink(missing_ok=True)
        remove_if_empty(out_dir)
