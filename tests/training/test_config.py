"""Config composition, variant naming and validation before any work."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from quadrl.config import ConfigError, TrainConfig, check_override_types, to_train_config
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
        ("device=cuda:abc", "device"),
        ("env.params.dt=-1", "env.params.dt"),
        ("env.params.arm_length=0", "env.params.arm_length"),
        ("env.params.inertia_x=-0.1", "env.params.inertia_x"),
        ("env.params.drag_z=-1", "env.params.drag_z"),
        ("env.params.angle_limit_deg=95", "env.params.angle_limit_deg"),
        ("env.params.integrator=rk5", "env.params.integrator"),
        ("env.params.substeps=0", "env.params.substeps"),
        ("logger.log_every=0", "logger.log_every"),
        ("algo.clip_value=-1", "algo.clip_value"),
        ("collector.total_frames=1000", "collector.total_frames"),  # was: 8192 trained
        ("env.episode_length_s=0.01", "env.episode_length_s"),  # was: one step
        ("env.episode_length_s=1.01", "env.episode_length_s"),  # was: rounded
        ("+reward.alpha=2", "env.alpha"),  # unknown key added with +: nearest key named
        ("+optim.lrr=1", "optim.lr"),
        ("~model", "~model"),  # a removed key would silently fall back to the default
        # was: a traceback from torch's generator once the first convergence evaluation ran
        ("eval.convergence_seed=99999999999999999999", "eval.convergence_seed"),
        ("eval.convergence_seed=-1", "eval.convergence_seed"),  # as seed=: >= 0
    ],
)
def test_out_of_range_values_raise_naming_the_key(compose_cfg, override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        prepare(compose_cfg(override))


def test_schema_is_not_offered_as_an_algo(compose_cfg):
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException, match="algo_schema"):
        compose_cfg("algo=algo_schema")  # used to train a run named ppo_dwc_pd without SAS


def test_run_dir_names_say_what_is_trained(compose_cfg):
    from hydra import compose, initialize_config_dir

    def run_dir(*overrides):
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            cfg = compose("config", overrides=list(overrides), return_hydra_config=True)
        return str(cfg.hydra.run.dir)

    assert run_dir("algo=ppo_dwc", "sas=param_iii").endswith("_ppo_dwc_pd-param_iii_seed0")
    assert run_dir("algo=ppo_dwc_pd", "sas=none", "seed=3").endswith("_ppo_dwc_seed3")


def test_a_device_this_machine_lacks_is_refused_before_any_work(compose_cfg, monkeypatch):
    import torch

    from quadrl.config import check_device_available

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    monkeypatch.setattr(torch.backends.mps, "is_available", lambda: False)
    check_device_available("cuda:1")
    with pytest.raises(ConfigError, match=r"device='cuda:2' is invalid: this machine has 2 CUDA"):
        check_device_available("cuda:2")
    # an unavailable MPS used to pass and fail at the first tensor, in the run dir it had taken
    with pytest.raises(ConfigError, match="device='mps' is invalid: MPS is not available"):
        prepare(compose_cfg("device=mps"))
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ConfigError, match="device='cuda' is invalid: CUDA is not available"):
        prepare(compose_cfg("device=cuda"))


def test_missing_resume_checkpoint_is_reported(compose_cfg, tmp_path):
    with pytest.raises(FileNotFoundError, match="checkpoint not found"):
        prepare(compose_cfg(f"resume={tmp_path / 'nope.pt'}"))


@pytest.mark.parametrize(
    ("override", "needle", "code"),
    [
        ("algo=nope", "algo=nope is invalid", 2),  # Hydra's composition error, one line
        ("optim.lr=-1", "optim.lr", 2),
        ("collector.total_frames=abc", "collector.total_frames=abc", 2),  # Hydra: not an int
        ("not_a_key=1", "not_a_key is not a config key", 2),
        ("optim.lrr=0.1", "did you mean optim.lr", 2),
        ("+reward.alpha=2.0", "did you mean env.alpha", 2),  # Hydra's own hint for a bad key
        ("env.params.dt=-1", "env.params.dt", 2),
        # OmegaConf would make each of these True without a word
        ("compile=2", "compile=2 is invalid: compile takes true or false", 2),
        ("eval.enabled=-1", "eval.enabled=-1 is invalid", 2),
        ("progress=yes", "progress=yes is invalid", 2),
    ],
)
def test_bad_overrides_exit_nonzero_without_traceback_or_dir(override, needle, code, tmp_path):
    env = {**os.environ, "WANDB_MODE": "disabled", "PYTHONPATH": str(ROOT)}
    env.pop("HYDRA_FULL_ERROR", None)
    run_dir = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "train.py"), override, f"hydra.run.dir={run_dir}"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == code, out
    assert "Traceback" not in out
    assert needle in out
    assert not run_dir.exists(), "a command that failed validation left its run dir"
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr  # exactly one line


@pytest.mark.parametrize("override", ["not_a_key=1", "optim.lr=-1", "env.num_envs=0", "compile=2"])
def test_a_bad_override_is_refused_before_torchrl_and_scipy_are_imported(
    override, tmp_path, refusal
):
    # the refusal must not wait for seconds of imports that the run would need
    code, heavy = refusal("train.py", override, f"hydra.run.dir={tmp_path / 'run'}")
    assert (code, heavy) == (2, [])
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    "override",
    [
        "compile=2",
        "compile=1",
        "compile=0",
        "eval.enabled=-1",
        "progress=on",
        "compile='yes'",
        "algo.dwc.is_weighted_advantage=1",
        "compile=1.0",
    ],
)
def test_a_bool_key_takes_only_true_or_false(override, compose_cfg, tmp_path):
    key = override.split("=", 1)[0]
    with pytest.raises(ConfigError, match=f"^{key}=.* is invalid: {key} takes true or false"):
        check_override_types([override], TrainConfig)
    # also where a sweep's job or a resumed run is planned (the overrides reach plan())
    with pytest.raises(ConfigError, match="takes true or false"):
        prepare(compose_cfg(), overrides=[override], run_dir=tmp_path)


@pytest.mark.parametrize(
    "override",
    [
        "compile=true",
        "compile=False",
        "compile='true'",
        "compile=true,false",
        "seed=1",
        "optim.lr=1",
        "algo=ppo_dwc",
        "~progress",
        "+not_a_key=1",
        "compile=${progress}",
    ],
)
def test_true_false_sweeps_and_other_keys_pass_the_bool_check(override):
    check_override_types([override], TrainConfig)  # raises on a refusal
