"""Train PPO-DWC-PD with TorchRL's own ``PPOTrainer``, checkpointing and Hydra config nodes.

The run is composed from TorchRL's nodes (trainer, collector, replay buffer, optimizer,
logger, checkpoint) and quadrl's (``quadrl.integrations.configs``): see
``examples/conf/ppo_trainer_dwc_pd.yaml``. ``instantiate_trainer`` builds it, or resumes it
from ``resume=`` (a checkpoint or its rotation directory)::

    python examples/ppo_trainer_dwc_pd.py total_frames=655360
    python examples/ppo_trainer_dwc_pd.py resume=outputs/ppo_trainer/DATE/TIME_seed0/checkpoints

The same run in Python, without Hydra: ``quadrl.integrations.make_ppo_trainer(cfg, run_dir)``.
"""

from __future__ import annotations

import hydra
import torch
from omegaconf import DictConfig
from torchrl.trainers.algorithms.configs import instantiate_trainer

from quadrl.integrations.configs import register_torchrl_configs

register_torchrl_configs()


@hydra.main(version_base="1.3", config_path="conf", config_name="ppo_trainer_dwc_pd")
def main(cfg: DictConfig) -> None:
    torch.set_num_threads(1)  # measured fastest on a 2-core machine (README)
    torch.manual_seed(cfg.seed)
    trainer = instantiate_trainer(cfg)
    with trainer.stop_on_signal():  # SIGINT/SIGTERM: finish the batch, checkpoint, stop
        trainer.train()
    window = trainer._modules["episode_stats"].window.stats()
    print(f"{trainer.collected_frames} frames; last {window}")


if __name__ == "__main__":
    main()
