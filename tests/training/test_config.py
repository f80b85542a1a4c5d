"""Config composition, variant naming and validation before any work."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from quadrl.config import ConfigError, to_train_config
from quadrl.training.run import prepare

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("overrides", "variant", "sas"),
    [
        ([], "ppo_dwc_pd-param_iii", "param_iii"),
        (["algo=ppo"], "ppo", "none"),
        (["algo=ppo_dwc"], "ppo_dwc", "none"),
        (["algo=ppo_pd"], "ppo_pd-param_iii", "param_iii"),
        (["algo=ppo_pd", "sas=param_i"], "ppo_pd-param_i", "param_i"),
        (["algo=ppo_dwc", "sas=param_iii"], "ppo_dwc_pd-param_iii", "param_iii"),
        (["algo=ppo_dwc_pd", "sas=none"], "ppo_dwc", "none"),
    ],
)
def test_algo_sets_sas_default_and_explicit_sas_wins(compose_cfg, overrides, variant, sas):
    cfg = to_train_config(compose_cfg(*overrides))
    assert cfg.sas.name == sas
    assert cfg.variant == variant
    if sas != "none":
        assert cfg.sas.k_p == [-2.0, -2.0, -3.0]


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("optim.lr=-1", "optim.lr"),
        ("algo.clip_epsilon=1.5", "algo.clip_epsilon"),
        ("env.num_envs=0", "env.num_envs"),
        ("algo.gamma=2", "algo.gamma"),
        ("collector.frames_per_batch=1000", "collector.frames_per_batch"),
        ("env.init_attitude_range_deg=60", "env.init_attitude_range_deg"),
        ("device=tpu", "device"),
    ],
)
def test_out_of_range_values_raise_naming_the_key(compose_cfg, override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        prepare(compose_cfg(override))


def test_missing_resume_checkpoint_is_reported(compose_cfg, tmp_path):
    with pytest.raises(FileNotFoundError, match="checkpoint not found"):
        prepare(compose_cfg(f"resume={tmp_path / 'nope.pt'}"))


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("algo=nope", "algo"),
        ("optim.lr=-1", "optim.lr"),
        ("collector.total_frames=abc", "total_frames"),
        ("not_a_key=1", "not_a_key"),
        ("optim.lrr=0.1", "lrr"),
    ],
)
def test_bad_overrides_exit_nonzero_without_traceback(override, needle, tmp_path):
    env = {**os.environ, "WANDB_MODE": "disabled"}
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "train.py"), override, f"hydra.run.dir={tmp_path}"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert "Traceback" not in out
    assert needle in out
    assert not (tmp_path / "checkpoint.pt").exists()
