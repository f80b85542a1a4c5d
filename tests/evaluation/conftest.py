"""Tiny training checkpoints for the evaluation tests (the payload keys load_policy reads)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from quadrl.config import EnvConfig, SasConfig, TrainConfig
from quadrl.controllers.laws import get_preset
from quadrl.envs.factory import make_env
from quadrl.models import build_actor, model_kwargs


def write_checkpoint(
    path: Path,
    sas: str = "param_iii",
    seed: int = 0,
    scale: float = 1.0,
    env: EnvConfig | None = None,
) -> Path:
    """A freshly built actor saved like a training checkpoint; ``scale`` multiplies the
    last layer so that the policy's residual is not negligible (``scale=0``: the actor's
    mean is exactly the centre of its action range, a zero residual for a SAS policy);
    ``env`` is the training run's env config (default ``EnvConfig()``)."""
    if sas == "none":
        sas_cfg = SasConfig()
    else:
        g = get_preset(sas)
        sas_cfg = SasConfig(name=sas, k_p=list(g.k_p), k_d=list(g.k_d))
    cfg = TrainConfig(sas=sas_cfg, env=env or EnvConfig())
    env = make_env(cfg.env, cfg.sas, num_envs=1, track_returns=False)
    torch.manual_seed(seed)
    actor = build_actor(env.action_spec, **model_kwargs(cfg.model))
    with torch.no_grad():
        for net in actor.module[0].module.nets:
            net[-1].weight.mul_(scale)
    payload = {
        "config": OmegaConf.to_container(OmegaConf.structured(cfg)),
        "actor": actor.state_dict(),
        "loss": {},
        "frames": 123,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(payload, path)
    return path


@pytest.fixture(scope="session")
def checkpoint_pd(tmp_path_factory) -> Path:
    """PPO-PD (param_iii) policy with a visible residual."""
    return write_checkpoint(tmp_path_factory.mktemp("ckpt_pd") / "checkpoint.pt", scale=20.0)


@pytest.fixture(scope="session")
def checkpoint_raw(tmp_path_factory) -> Path:
    """A policy without SAS (it commands the throttles directly)."""
    return write_checkpoint(tmp_path_factory.mktemp("ckpt_raw") / "checkpoint.pt", sas="none")


@pytest.fixture(scope="session")
def checkpoint_zero_residual(tmp_path_factory) -> Path:
    """PPO-PD (param_iii) policy whose residual is exactly zero: it is PD-III."""
    path = tmp_path_factory.mktemp("ckpt_zero") / "checkpoint.pt"
    return write_checkpoint(path, scale=0.0)


@pytest.fixture(scope="session")
def checkpoint_zero_residual_pd1(tmp_path_factory) -> Path:
    """The same with Table 3's parameter I as its SAS: it is PD-I."""
    path = tmp_path_factory.mktemp("ckpt_zero_pd1") / "checkpoint.pt"
    return write_checkpoint(path, sas="param_i", scale=0.0)


@pytest.fixture
def checkpoint_writer():
    """:func:`write_checkpoint` for tests that need a checkpoint of their own."""
    return write_checkpoint
