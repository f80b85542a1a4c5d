"""Evaluate a controller on a scenario of Sec. IV, all runs in one batched rollout.

    python scripts/eval.py checkpoint=outputs/RUN scenario=robustness_size
    python scripts/eval.py controller=pid scenario=tracking
    python scripts/eval.py controller=pd sas=param_ii scenario=stability
    python scripts/eval.py checkpoint=outputs/RUN env.params.arm_length=0.8   # another airframe

Writes summary.json, metrics.csv, trajectories.npz and the figures into the Hydra run dir
and prints a table. Config: conf/eval.yaml (schema quadrl.evaluation.config.EvalAppConfig).
Exit status as scripts/train.py (docs/reliability.md); a sweep (``-m``, e.g. over
``scenario=`` or ``checkpoint=``) runs every job on its own, writes ``FAILED`` into the dir
of a job that fails, ``summary.csv`` / ``summary.md`` into the sweep dir, and exits with the
number of jobs that did not finish.
"""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from quadrl.cli import handle_errors, hydra_errors, require_output_dir
from quadrl.evaluation.config import register_eval_configs

register_eval_configs()


@hydra_errors("eval.py")
@hydra.main(version_base="1.3", config_path="../conf", config_name="eval")
def main(cfg: DictConfig) -> None:
    from quadrl.apps.evaluate import evaluate_into
    from quadrl.rundir import RunDir
    from quadrl.sweeps import run_isolated

    hc = HydraConfig.get()
    with handle_errors("eval.py"):
        require_output_dir(hc)
    out_dir = Path(hc.runtime.output_dir)
    overrides = list(hc.overrides.task)
    if hc.mode == RunMode.MULTIRUN:  # a failed job is recorded in its dir and the sweep goes on
        result = run_isolated(
            lambda: evaluate_into(cfg, out_dir, overrides),
            out_dir,
            overrides,
            RunDir.EVAL_ARTEFACTS,
        )
        if result is None:
            return
        text = result
    else:
        with handle_errors("eval.py"):
            text = evaluate_into(cfg, out_dir, overrides)
    print(text)
    print(f"outputs: {out_dir}")


if __name__ == "__main__":
    main()
