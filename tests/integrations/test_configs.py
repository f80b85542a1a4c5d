"""quadrl's config nodes compose with TorchRL's and instantiate through instantiate_trainer."""

from __future__ import annotations

import dataclasses
import importlib
import math

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf
from torchrl.trainers.algorithms import PPOTrainer

from quadrl import config as qc
from quadrl.controllers.laws import PRESETS
from quadrl.integrations.torchrl_trainer import AlphaISUpdate
from quadrl.objectives import DimensionWiseClipPPOLoss
from quadrl.transforms import StabilityAugmentationTransform

from .conftest import ROOT

SMALL = ["frames_per_batch=1024", "total_frames=2048", "trainer.progress_bar=false"]


@pytest.fixture(autouse=True)
def _drop_clashing_torchrl_nodes():
    """TorchRL's config package fills the global ConfigStore on import, with names that
    clash with quadrl's conf/: imported here only inside tests, and the clashing entries
    dropped after each (quadrl.config.register_configs does that)."""
    yield
    qc.register_configs()


def _nodes():
    return importlib.import_module("quadrl.integrations.configs")


def instantiate_trainer(cfg, **kwargs):
    from torchrl.trainers.algorithms.configs import instantiate_trainer as instantiate

    return instantiate(cfg, **kwargs)


@pytest.fixture
def compose_example(tmp_path):
    _nodes().register_torchrl_configs()

    def _compose(*overrides: str):
        with initialize_config_dir(config_dir=str(ROOT / "examples" / "conf"), version_base="1.3"):
            cfg = compose(
                "ppo_trainer_dwc_pd",
                overrides=[
                    *SMALL,
                    f"logger.log_dir={tmp_path / 'logs'}",
                    f"trainer.checkpoint_rotation.directory={tmp_path / 'ckpt'}",
                    *overrides,
                ],
            )
        return cfg

    return _compose


def _defaults(cls) -> dict:
    out = {}
    for f in dataclasses.fields(cls):
        if f.default_factory is not dataclasses.MISSING:
            out[f.name] = f.default_factory()
        else:
            out[f.name] = f.default
    return out


def test_node_defaults_come_from_quadrl_schema():
    nodes = _nodes()
    env = _defaults(nodes.QuadrotorEnvConfig)
    for key, value in _defaults(qc.EnvConfig).items():
        assert env[key] == value, key
    assert env["device"] == qc.TrainConfig.device
    loss = _defaults(nodes.DWCLossConfig)
    for key in ("clip_epsilon", "entropy_coeff", "critic_coeff", "normalize_advantage", "loss"):
        assert loss[key] == getattr(qc.AlgoConfig, key), key
    for key in ("is_target", "is_factor", "alpha_is_min", "alpha_is_max", "aggregation"):
        assert loss[f"dwc_{key}"] == getattr(qc.DwcConfig, key), key
    assert "dwc_reuse" not in loss  # batch reuse needs quadrl's loop
    assert _defaults(nodes.SasTransformConfig)["residual_limit"] == qc.SasConfig.residual_limit


def test_nodes_instantiate_a_trainer_with_the_configured_values(compose_example):
    cfg = compose_example(
        "training_env.base_env.num_envs=32",
        "training_env.base_env.alpha=2.5",
        "training_env.base_env.params.arm_length=0.4",
        "training_env.base_env.randomize_arm_length=[0.3,0.5]",
        "training_env.base_env.initial_attitude_deg=[10.0,-5.0,0.0]",
        "sas.name=param_ii",
        "sas.residual_limit=0.3",
        "loss.clip_epsilon=0.1",
        "loss.dwc_is_target=0.02",
        "loss.dwc_aggregation=mean",
        "actor.hidden=16",
    )
    trainer = instantiate_trainer(cfg, overrides=[])
    try:
        assert isinstance(trainer, PPOTrainer)
        env = trainer.collector.env
        base = env.base_env
        assert base.num_envs == 32 and base.alpha == 2.5
        assert list(base.randomize) == ["arm_length"]
        r = base.randomize["arm_length"]
        assert (r.low, r.high) == (0.3, 0.5)
        assert torch.allclose(base.initial_attitude, torch.deg2rad(torch.tensor([10.0, -5.0, 0.0])))
        assert math.isclose(base.params.arm_length, 0.4)
        sas = [t for t in env.transform if isinstance(t, StabilityAugmentationTransform)]
        assert len(sas) == 1 and sas[0].gains == PRESETS["param_ii"]
        assert sas[0].residual_limit == 0.3
        assert float(env.action_spec.space.high.max()) == pytest.approx(0.3)
        loss = trainer.loss_module
        assert isinstance(loss, DimensionWiseClipPPOLoss)
        assert float(loss.clip_epsilon) == pytest.approx(0.1)
        assert loss.is_target == 0.02 and loss.aggregation == "mean"
        assert loss.actor_network.module[0].module.nets[0][0].out_features == 16
        assert isinstance(trainer._modules["alpha_is_update"], AlphaISUpdate)
        assert trainer.num_epochs == qc.AlgoConfig.num_epochs
        assert trainer.clip_norm == qc.OptimConfig.max_grad_norm
        assert trainer.optimizer.param_groups[0]["eps"] == qc.OptimConfig.eps
        # the collector's policy starts from the loss's actor weights (SyncPolicyWeights)
        policy = trainer.collector.policy
        for a, b in zip(policy.parameters(), loss.actor_network.parameters(), strict=True):
            assert torch.equal(a, b)
    finally:
        trainer.shutdown()


def test_composed_trainer_trains_updates_alpha_and_resumes(compose_example, tmp_path):
    cfg = compose_example("training_env.base_env.num_envs=32", "loss.dwc_is_target=1e6")
    trainer = instantiate_trainer(cfg, overrides=[])
    trainer.train()
    loss = trainer.loss_module
    assert float(loss.alpha_is) == 0.25  # halved once per batch, 2 batches (Eq. 12)
    assert trainer._log_dict["alpha_is_updated"] == [0.5, 0.25]
    assert "return_mean" in trainer._log_dict or "episodes" in trainer._log_dict
    assert list((tmp_path / "ckpt").glob("checkpoint*"))
    # resume from the rotation directory through instantiate_trainer: nothing left to train
    OmegaConf.update(cfg, "resume", str(tmp_path / "ckpt"))
    resumed = instantiate_trainer(cfg, overrides=[])
    try:
        assert resumed.collected_frames == 2048
        assert float(resumed.loss_module.alpha_is) == 0.25
        for a, b in zip(resumed.loss_module.parameters(), loss.parameters(), strict=True):
            assert torch.equal(a, b)
    finally:
        resumed.shutdown()


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("training_env.base_env.init_attitude_range_deg=80", "env.init_attitude_range_deg"),
        ("training_env.base_env.num_envs=0", "env.num_envs"),
        ("sas.name=none", "sas.name"),
        ("sas.name=param_iv", "sas.name"),
        ("loss.clip_epsilon=1.5", "algo.clip_epsilon"),
        ("loss.dwc_is_factor=0.5", "algo.dwc.is_factor"),
        ("actor.init=xavier", "model.init"),
    ],
)
def test_bad_node_values_fail_naming_the_key(compose_example, override, key):
    cfg = compose_example(override)
    with pytest.raises(Exception) as info:
        instantiate_trainer(cfg, overrides=[])
    err = info.value
    while err.__cause__ is not None and not isinstance(err, qc.ConfigError):
        err = err.__cause__
    assert isinstance(err, qc.ConfigError), repr(info.value)
    assert key in str(err)


def test_schema_resolver_rejects_unknown_keys():
    _nodes().register_torchrl_configs()
    cfg = OmegaConf.create({"a": "${quadrl:optim.lr}", "b": "${quadrl:optim.nope}"})
    assert cfg.a == qc.OptimConfig.lr
    with pytest.raises(Exception, match="optim.nope"):
        _ = cfg.b


def test_quadrl_conf_still_composes_after_torchrl_registered_its_nodes(train_cfg):
    # TorchRL's config package stores logger/csv, logger/wandb and a checkpoint group; Hydra
    # would validate quadrl's conf/logger/csv.yaml against TorchRL's CSVLoggerConfig and read
    # eval's checkpoint=PATH as a group override
    import torchrl.trainers.algorithms.configs as torchrl_configs

    torchrl_configs._register_configs()
    assert "csv.yaml" in ConfigStore.instance().repo["logger"]
    assert "checkpoint" in ConfigStore.instance().repo
    qc.register_configs()
    for logger in ("csv", "wandb", "none"):
        cfg, _ = train_cfg(f"logger={logger}")
        assert cfg.logger.backend == logger
    # eval's checkpoint=PATH must stay a value, not an override of TorchRL's group
    from quadrl.evaluation.config import register_eval_configs

    register_eval_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        eval_cfg = compose("eval", overrides=["checkpoint=/some/run"])
    assert eval_cfg.checkpoint == "/some/run"
