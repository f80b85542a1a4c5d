"""Train a quadrotor attitude policy: ``python scripts/train.py algo=ppo_dwc sas=param_iii``.

Exit status (``docs/reliability.md``): 0 done, 2 config, 3 run dir, 4 checkpoint, 5 I/O,
7 diverged; a sweep (``-m``) exits with the number of jobs that failed.
"""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, open_dict

from quadrl.cli import handle_errors, hydra_errors, require_output_dir
from quadrl.config import TrainConfig, check_override_types, register_configs, to_train_config
from quadrl.rundir import RunDir, removed_on_failure

register_configs()
log = logging.getLogger("quadrl")


@hydra_errors("train.py")
@hydra.main(version_base="1.3", config_path="../conf", config_name="config")
def main(cfg: DictConfig) -> None:
    hc = HydraConfig.get()
    with handle_errors("train.py"):
        require_output_dir(hc)
    run_dir = Path(hc.runtime.output_dir)
    multirun = hc.mode == RunMode.MULTIRUN
    resumed = cfg.resume is not None and (
        cfg.resume != "auto" or RunDir(run_dir).checkpoint.is_file()
    )  # a resumed run's config is its stored one plus these overrides: checked by run_job
    if not multirun and not resumed:  # a bad value: refused before the imports below
        with handle_errors("train.py"), removed_on_failure(run_dir):
            check_override_types(list(hc.overrides.task), TrainConfig)
            to_train_config(cfg)
    # imported here, not at the top: they pull in TorchRL and SciPy (seconds), and Hydra
    # refuses an unknown key or group before main runs, so a typo is answered without them
    from quadrl.evaluation import end_of_training
    from quadrl.training.sweep import run_job

    joblib = multirun and "Joblib" in str(hc.launcher.get("_target_", ""))
    if joblib and cfg.torch_threads in (None, 0):
        with open_dict(cfg):
            cfg.torch_threads = 1  # parallel jobs share the cores: one thread each
    overrides = list(hc.overrides.task)
    if multirun:  # a failed job is recorded in its dir and the sweep goes on
        summary = run_job(cfg, run_dir, overrides, evaluate=end_of_training)
    else:
        with handle_errors("train.py"):
            summary = run_job(cfg, run_dir, overrides, isolate=False, evaluate=end_of_training)
    if summary is None:
        return
    if summary["status"] == "skipped":
        print(f"\n{summary['run_dir']} already finished its budget: nothing to do")
        return
    print(
        f"\n{summary['variant']}: {summary['frames']} frames in {summary['wall_time_s']:.1f} s "
        f"({summary['fps'] or 0:.0f} frames/s), final mean return {summary['final_return_mean']}"
    )
    offline = sorted(Path(summary["checkpoint"]).parent.glob("wandb/offline-run-*"))
    if offline:
        print(f"offline wandb run: {offline[-1]} (upload later: wandb sync {offline[-1]})")
    report = summary.get("evaluation")
    if isinstance(report, str):
        print(report)


if __name__ == "__main__":
    main()
