"""One source per value: the YAML group files hold only their differences from the schema,
and the schema takes the airframe's defaults from the dynamics' own dataclasses."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from quadrl.config import AlgoConfig, ParamsConfig, TrainConfig, register_configs
from quadrl.dynamics.nonideal import NonidealParams
from quadrl.dynamics.params import QuadrotorParams

CONF = Path(__file__).resolve().parents[1] / "conf"
register_configs()


def _compose(overrides: list[str]):
    with initialize_config_dir(str(CONF), version_base="1.3"):
        return compose("config", overrides=overrides)


def test_params_defaults_are_the_dynamics_defaults():
    cfg, qp, ni = ParamsConfig(), QuadrotorParams(), NonidealParams()
    for f in dataclasses.fields(QuadrotorParams):
        if f.name in ("rate_limit", "angle_limit"):
            assert math.radians(getattr(cfg, f"{f.name}_deg")) == getattr(qp, f.name)
        else:
            assert getattr(cfg, f.name) == getattr(qp, f.name), f.name
    for f in dataclasses.fields(NonidealParams):
        assert getattr(cfg, f.name) == getattr(ni, f.name), f.name


@pytest.mark.parametrize("path", sorted((CONF / "algo").glob("*.yaml")), ids=lambda p: p.stem)
def test_algo_files_hold_only_name_and_loss(path):
    data = yaml.safe_load(path.read_text())
    assert set(data["algo"]) <= {"name", "loss"}, sorted(data["algo"])


@pytest.mark.parametrize("algo", ["ppo", "ppo_dwc", "ppo_pd", "ppo_dwc_pd"])
def test_algo_presets_compose_to_the_schema_defaults(algo):
    composed = OmegaConf.to_container(_compose([f"algo={algo}"]).algo)
    schema = OmegaConf.to_container(OmegaConf.structured(AlgoConfig))
    assert composed["name"] == algo
    assert composed["loss"] == ("dwc" if "dwc" in algo else "clip")
    for key in ("name", "loss"):
        composed.pop(key), schema.pop(key)
    assert composed == schema


@pytest.mark.parametrize(
    ("algo", "sas", "expected"),
    [
        ("ppo", None, "none"),
        ("ppo_dwc", None, "none"),
        ("ppo_pd", None, "param_iii"),
        ("ppo_dwc_pd", None, "param_iii"),
        ("ppo_pd", "param_i", "param_i"),  # an explicit sas= wins over the preset's
        ("ppo_dwc_pd", "none", "none"),
    ],
)
def test_sas_presets_through_defaults_lists(algo, sas, expected):
    overrides = [f"algo={algo}"] + ([f"sas={sas}"] if sas else [])
    assert _compose(overrides).sas.name == expected


def test_env_default_file_holds_nothing():
    assert yaml.safe_load((CONF / "env" / "default.yaml").read_text()) == {}
    composed = OmegaConf.to_container(_compose(["algo=ppo"]).env)
    assert composed == OmegaConf.to_container(OmegaConf.structured(TrainConfig).env)


def test_metrics_config_defaults_are_the_metric_options_defaults():
    from quadrl.evaluation.config import MetricsConfig
    from quadrl.results.scoring import MetricOptions

    assert MetricsConfig().options() == MetricOptions()
    names = {f.name for f in dataclasses.fields(MetricOptions)}
    assert names == {f.name for f in dataclasses.fields(MetricsConfig)}
