"""Train a quadrotor attitude policy: ``python scripts/train.py algo=ppo_dwc sas=param_iii``."""

from __future__ import annotations

import logging
import sys
import traceback
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, open_dict

from quadrl.config import ConfigError, register_configs

register_configs()
log = logging.getLogger("quadrl")


@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    from quadrl.training.run import run

    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    multirun = hc.mode == RunMode.MULTIRUN
    joblib = multirun and "Joblib" in str(hc.launcher.get("_target_", ""))
    if joblib and cfg.torch_threads in (None, 0):
        with open_dict(cfg):
            cfg.torch_threads = 1  # parallel jobs share the cores: one thread each
    try:
        summary = run(cfg, run_dir, list(hc.overrides.task))
    except (ConfigError, FileNotFoundError) as err:
        log.error("%s", err)
        sys.exit(2)
    except Exception:
        if not multirun:
            raise
        # A failed sweep job must not take the others down: record it and move on.
        (run_dir / "FAILED").write_text(traceback.format_exc())
        log.error("job failed, traceback in %s", run_dir / "FAILED")
        return
    print(
        f"\n{summary['variant']}: {summary['frames']} frames in {summary['wall_time_s']:.1f} s "
        f"({summary['fps'] or 0:.0f} frames/s), final mean return {summary['final_return_mean']}"
    )
    offline = sorted(run_dir.glob("wandb/offline-run-*"))
    if offline:
        print(f"offline wandb run: {offline[-1]} (upload later: wandb sync {offline[-1]})")
    report = summary.get("evaluation")
    if isinstance(report, str):
        print(report)


if __name__ == "__main__":
    main()
