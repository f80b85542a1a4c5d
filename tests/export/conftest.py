"""Checkpoints for the export tests: a real one from a tiny training run, and actors with a
last layer scaled up so that the policy's part of the throttle is not negligible."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from quadrl.config import TrainConfig
from quadrl.envs.factory import make_env
from quadrl.gym import sas_config
from quadrl.models import build_actor, model_kwargs


def scaled_checkpoint(path: Path, sas: str | None, scale: float, seed: int = 0) -> Path:
    """A freshly built actor saved like a training checkpoint (with the env transforms'
    state), its last layer times ``scale``."""
    cfg = TrainConfig(sas=sas_config(sas))
    env = make_env(cfg.env, cfg.sas, num_envs=1)
    torch.manual_seed(seed)
    actor = build_actor(env.action_spec, **model_kwargs(cfg.model))
    with torch.no_grad():
        for net in actor.module[0].module.nets:
            net[-1].weight.mul_(scale)
            net[-1].bias.normal_(0.0, 0.3)
    payload = {
        "config": OmegaConf.to_container(OmegaConf.structured(cfg)),
        "actor": actor.state_dict(),
        "env_transform": env.transform.state_dict(),
        "loss": {},
        "frames": 0,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(payload, path)
    return path


@pytest.fixture(scope="session")
def ckpt_sas(tmp_path_factory) -> Path:
    return scaled_checkpoint(tmp_path_factory.mktemp("sas") / "checkpoint.pt", "param_iii", 30.0)


@pytest.fixture(scope="session")
def ckpt_bare(tmp_path_factory) -> Path:
    return scaled_checkpoint(tmp_path_factory.mktemp("bare") / "checkpoint.pt", None, 30.0)


def trained_checkpoint(run_dir: Path, overrides: list[str]) -> Path:
    """The checkpoint of a tiny run of the real training loop (Hydra overrides)."""
    from hydra import compose, initialize_config_dir

    from quadrl.config import register_configs
    from quadrl.training.loop import train
    from quadrl.training.run import prepare

    register_configs()
    conf = str(Path(__file__).resolve().parents[2] / "conf")
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        cfg = compose(
            "config", overrides=["logger=none", "progress=false", "eval.enabled=false", *overrides]
        )
    typed, container, _ = prepare(cfg)
    # training reroutes TorchRL's logger (quadrl.training.logger); leave it as found for
    # the tests that check that routing
    lg = logging.getLogger("torchrl")
    saved = (list(lg.handlers), lg.propagate, lg.level)
    try:
        return train(typed, run_dir, container).checkpoint
    finally:
        lg.handlers[:] = saved[0]
        lg.propagate, lg.level = saved[1], saved[2]


@pytest.fixture(scope="session")
def ckpt_trained(tmp_path_factory) -> Path:
    """Two iterations of the real training loop (PPO-DWC-PD, 64 envs): its checkpoint."""
    overrides = [
        "env.num_envs=64",
        "collector.frames_per_batch=1024",
        "collector.total_frames=2048",
    ]
    return trained_checkpoint(tmp_path_factory.mktemp("trained"), overrides)


@pytest.fixture(scope="session")
def ckpt_history_norm(tmp_path_factory) -> Path:
    """One iteration of training (8 envs) with observation history, running observation
    normalisation and return scaling: the transforms whose saved state is per env."""
    overrides = [
        "env.num_envs=8",
        "env.history=2",
        "env.obs_norm=true",
        "env.reward_scaling=true",
        "collector.frames_per_batch=256",
        "collector.total_frames=256",
    ]
    return trained_checkpoint(tmp_path_factory.mktemp("history_norm"), overrides)
