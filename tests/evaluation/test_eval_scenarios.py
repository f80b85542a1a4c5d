"""Scenario configs: YAML equals the Python registry, expansion, validation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from quadrl.config import ConfigError
from quadrl.evaluation.config import EvalAppConfig, register_eval_configs, to_eval_config
from quadrl.evaluation.scenarios import (
    SCENARIOS,
    ScenarioConfig,
    ScenarioError,
    expand,
    get_scenario,
)

CONF = Path(__file__).resolve().parents[2] / "conf"
register_eval_configs()


def _compose(overrides: list[str]):
    with initialize_config_dir(str(CONF), version_base="1.3"):
        return compose("eval", overrides=overrides)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_scenario_group_option_is_the_registry_entry(name):
    # scenario=<name> composes the one definition (SCENARIOS), registered in the ConfigStore
    cfg = _compose(["controller=pd", f"scenario={name}"])
    app = to_eval_config(cfg)
    assert app.scenario == SCENARIOS[name]


def test_every_scenario_is_documented():
    from quadrl.evaluation.scenarios import SCENARIO_DOCS

    assert set(SCENARIO_DOCS) == set(SCENARIOS)


def test_no_yaml_copy_of_the_scenarios():
    # one source per value: a conf/scenario/ file would shadow or duplicate the registry
    assert not (CONF / "scenario").exists()


def test_scenario_override_on_a_registered_option():
    cfg = _compose(["controller=pd", "scenario=worst_case", "scenario.arm_length=[0.8]"])
    app = to_eval_config(cfg)
    assert app.scenario.arm_length == [0.8]
    assert app.scenario.initial_attitude_deg == SCENARIOS["worst_case"].initial_attitude_deg


def test_unknown_scenario_option_is_refused():
    with pytest.raises(Exception, match="nope"):
        _compose(["controller=pd", "scenario=nope"])


def test_paper_scenarios():
    dt, L = 0.02, 0.31
    r = expand(SCENARIOS["tracking"], dt, L)
    assert r.num_runs == 1 and r.num_steps == 500
    np.testing.assert_array_equal(r.initial_attitude_deg, [[-30, -20, -10]])
    assert r.arm_length.tolist() == [0.31]
    r = expand(SCENARIOS["robustness_size"], dt, L)
    np.testing.assert_allclose(r.arm_length, np.arange(1, 13) / 10)
    np.testing.assert_array_equal(r.initial_attitude_deg, np.tile([-15, -10, -10], (12, 1)))
    r = expand(SCENARIOS["robustness_init"], dt, L)
    assert r.num_runs == 20 and (np.abs(r.initial_attitude_deg) <= 30).all()
    assert len(np.unique(r.initial_attitude_deg[:, 0])) == 20
    np.testing.assert_array_equal(  # seeded: the same starts every time
        r.initial_attitude_deg, expand(SCENARIOS["robustness_init"], dt, L).initial_attitude_deg
    )
    r = expand(SCENARIOS["stability"], dt, L)
    assert r.num_steps == 400
    r = expand(SCENARIOS["worst_case"], dt, L)
    assert r.arm_length.tolist() == [1.5]
    np.testing.assert_array_equal(r.initial_attitude_deg, [[-40, -40, -40]])


def test_product_and_zip():
    sc = ScenarioConfig(initial_attitude_deg=[[1, 1, 1], [2, 2, 2]], arm_length=[0.2, 0.4, 0.6])
    r = expand(sc, 0.02, 0.31)
    assert r.num_runs == 6
    np.testing.assert_array_equal(r.initial_attitude_deg[:, 0], [1, 1, 1, 2, 2, 2])
    np.testing.assert_allclose(r.arm_length, [0.2, 0.4, 0.6, 0.2, 0.4, 0.6])
    z = expand(
        ScenarioConfig(
            initial_attitude_deg=[[1, 1, 1], [2, 2, 2]], arm_length=[0.2, 0.4], combine="zip"
        ),
        0.02,
        0.31,
    )
    np.testing.assert_allclose(z.arm_length, [0.2, 0.4])
    np.testing.assert_array_equal(z.initial_attitude_deg[:, 0], [1, 2])
    with pytest.raises(ScenarioError, match="as many starts as arm lengths"):
        expand(
            ScenarioConfig(
                initial_attitude_deg=[[1, 1, 1], [2, 2, 2]],
                arm_length=[0.2, 0.4, 0.5],
                combine="zip",
            ),
            0.02,
            0.31,
        )


def test_flat_triple_and_scalar_arm_length():
    r = expand(ScenarioConfig(initial_attitude_deg=[5, 6, 7], arm_length=0.5), 0.02, 0.31)
    np.testing.assert_array_equal(r.initial_attitude_deg, [[5, 6, 7]])
    assert r.arm_length.tolist() == [0.5]


@pytest.mark.parametrize(
    ("sc", "match"),
    [
        (ScenarioConfig(initial_attitude_deg=[[1, 2]]), "initial_attitude_deg.*triples"),
        (ScenarioConfig(initial_attitude_deg="abc"), "initial_attitude_deg"),
        (ScenarioConfig(initial_attitude_deg=[[50, 0, 0]]), "envelope"),
        (ScenarioConfig(initial_attitude_deg=[[1, 2, 3]], arm_length=[0.3, 0.0]), "arm_length"),
        (ScenarioConfig(initial_attitude_deg=[[1, 2, 3]], arm_length=-1), "arm_length"),
        (ScenarioConfig(initial_attitude_deg=[[1, 2, 3]], arm_length=[]), "arm_length"),
        (ScenarioConfig(), "no starts"),
        (ScenarioConfig(random_starts=3, random_range_deg=60), "random_range_deg"),
        (ScenarioConfig(initial_attitude_deg=[[1, 2, 3]], duration_s=0.0), "duration_s"),
        (ScenarioConfig(initial_attitude_deg=[[1, 2, 3]], combine="outer"), "combine"),
        (ScenarioConfig(initial_attitude_deg=[[1, 2, 3]], desired_attitude_deg=[0, 0]), "desired"),
    ],
)
def test_bad_scenarios_raise(sc, match):
    with pytest.raises(ScenarioError, match=match):
        expand(sc, 0.02, 0.31)


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'.*tracking"):
        get_scenario("nope")


def test_overrides_in_degrees_and_metres():
    cfg = _compose(
        [
            "controller=pd",
            "scenario=tracking",
            "scenario.initial_attitude_deg=[[-10,5,0],[20,0,0]]",
            "scenario.arm_length=[0.2,0.8]",
            "scenario.duration_s=3",
            "scenario.desired_attitude_deg=[5,0,0]",
        ]
    )
    app = to_eval_config(cfg)
    assert isinstance(app, EvalAppConfig)
    r = expand(app.scenario, 0.02, 0.31)
    assert r.num_runs == 4 and r.num_steps == 150
    assert r.desired_attitude_deg.tolist() == [5.0, 0.0, 0.0]


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (["scenario=tracking"], "needs a trained policy: pass checkpoint=PATH"),
        (["controller=pd", "checkpoint=/tmp"], "was given with controller=pd"),
        (["controller=pd", "sas=none"], "controller=pd needs PD gains"),
        (["controller=pd", "scenario.initial_attitude_deg=[[1,2]]"], "initial_attitude_deg"),
        (["controller=pd", "scenario.arm_length=[0.3,-0.1]"], "arm_length"),
        (["controller=pd", "scenario.duration_s=1", "metrics.steady_state_window_s=2"], "longer"),
        (["controller=pid", "controller.k_p=[-1,-1]"], "controller.k_p"),
        (["controller=pd", "device=tpu"], "device"),
    ],
)
def test_bad_eval_configs_raise_before_work(overrides, match):
    with pytest.raises(ConfigError, match=match):
        to_eval_config(_compose(overrides))


def test_a_missing_checkpoint_is_a_checkpoint_error_before_work():
    from quadrl.errors import CheckpointNotFoundError

    with pytest.raises(CheckpointNotFoundError, match="checkpoint not found"):  # exit status 4
        to_eval_config(_compose(["checkpoint=/no/such/checkpoint.pt"]))


def test_struct_mode_rejects_typos():
    with pytest.raises(Exception, match="duratoin_s"):
        _compose(["controller=pd", "scenario.duratoin_s=3"])


def test_env_section_matches_env_config():
    app = to_eval_config(_compose(["controller=pd"]))
    from quadrl.config import EnvConfig

    assert isinstance(app.env, EnvConfig)
    assert OmegaConf.structured(app).env.params.arm_length == 0.31
