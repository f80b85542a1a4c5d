"""Evaluate a controller on a scenario of Sec. IV, all runs in one batched rollout.

    python scripts/eval.py checkpoint=outputs/RUN scenario=robustness_size
    python scripts/eval.py controller=pid scenario=tracking
    python scripts/eval.py controller=pd sas=param_ii scenario=stability
    python scripts/eval.py checkpoint=outputs/RUN env.params.arm_length=0.8   # another airframe

Writes summary.json, metrics.csv, trajectories.npz and the figures into the Hydra run dir
and prints a table. Config: conf/eval.yaml (schema quadrl.evaluation.config.EvalAppConfig).
Exit status as scripts/train.py (docs/reliability.md).
"""

from __future__ import annotations

from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from quadrl.cli import handle_errors
from quadrl.evaluation.config import register_eval_configs

register_eval_configs()


@hydra.main(version_base="1.3", config_path="../conf", config_name="eval")
def main(cfg: DictConfig) -> None:
    from quadrl.evaluation.script import evaluate_into

    hc = HydraConfig.get()
    out_dir = Path(hc.runtime.output_dir)
    with handle_errors("eval.py"):
        text = evaluate_into(cfg, out_dir, list(hc.overrides.task))
    print(text)
    print(f"outputs: {out_dir}")


if __name__ == "__main__":
    main()
