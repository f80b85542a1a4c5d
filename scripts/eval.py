"""Evaluate a controller on a scenario of Sec. IV, all runs in one batched rollout.

    python scripts/eval.py checkpoint=outputs/RUN scenario=robustness_size
    python scripts/eval.py controller=pid scenario=tracking
    python scripts/eval.py controller=pd sas=param_ii scenario=stability

Writes summary.json, metrics.csv, trajectories.npz and the figures into the Hydra run dir
and prints a table. Config: conf/eval.yaml (schema quadrl.evaluation.config.EvalAppConfig).
"""

from __future__ import annotations

import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from quadrl.config import ConfigError
from quadrl.evaluation.config import register_eval_configs, to_eval_config

register_eval_configs()


@hydra.main(version_base="1.3", config_path="../conf", config_name="eval")
def main(cfg: DictConfig) -> None:
    from quadrl.evaluation.api import run_eval, write_outputs
    from quadrl.evaluation.report import format_table

    try:
        app = to_eval_config(cfg)
        result = run_eval(app)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    out_dir = HydraConfig.get().runtime.output_dir
    write_outputs(result, out_dir, plot=app.plot)
    runs = result.trajectories.num_runs
    if 1 < runs <= 40:
        print(format_table([result], per_run=True))
    print(format_table([result]))
    print(f"outputs: {out_dir}")


if __name__ == "__main__":
    main()
