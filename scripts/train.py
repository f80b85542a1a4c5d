"""Train a quadrotor attitude policy: ``python scripts/train.py algo=ppo_dwc sas=param_iii``."""

from __future__ import annotations

import logging
import sys

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from quadrl.config import ConfigError, register_configs

register_configs()


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    from quadrl.training.run import run

    try:
        hc = HydraConfig.get()
        summary = run(cfg, hc.runtime.output_dir, list(hc.overrides.task))
    except (ConfigError, FileNotFoundError) as err:
        logging.getLogger("quadrl").error("%s", err)
        sys.exit(2)
    report = summary.get("evaluation")
    print(f"\n{summary['variant']}: {summary['frames']} frames in {summary['wall_time_s']:.1f} s "
          f"({summary['fps'] or 0:.0f} frames/s), final mean return {summary['final_return_mean']}")
    if isinstance(report, str):
        print(report)


if __name__ == "__main__":
    main()
