"""Scenario sweeps of any airframe/actuator/sensor field, and the action metrics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from quadrl.config import EnvConfig, ParamsConfig
from quadrl.controllers.laws import get_preset
from quadrl.evaluation.config import register_eval_configs, to_eval_config
from quadrl.evaluation.controllers import PDBaseline
from quadrl.evaluation.rollout import evaluate
from quadrl.evaluation.scenarios import ScenarioConfig, ScenarioError, expand
from quadrl.results.io import Trajectories, read_summary, run_metric
from quadrl.results.metrics import action_smoothness, mean_motor_output

CONF = Path(__file__).resolve().parents[2] / "conf"
PD3 = PDBaseline(get_preset("param_iii"), "param_iii")


def test_params_sweep_from_the_command_line_expands_as_a_product():
    register_eval_configs()
    with initialize_config_dir(str(CONF), version_base="1.3"):
        cfg = compose(
            "eval",
            overrides=[
                "controller=pd",
                "sas=param_iii",
                "scenario=tracking",
                "scenario.arm_length=[0.3,0.9]",
                "scenario.params.motor_tau_rise=[0.01,0.05]",
                "scenario.params.inertia_x=0.01",
            ],
        )
    sc = to_eval_config(cfg).scenario
    runs = expand(sc, 0.02, 0.31)
    assert runs.arm_length.tolist() == [0.3, 0.3, 0.9, 0.9]
    assert runs.params["motor_tau_rise"].tolist() == [0.01, 0.05, 0.01, 0.05]
    assert runs.params["inertia_x"].tolist() == [0.01] * 4


def test_zip_pairs_the_lists_and_rejects_unequal_ones():
    sc = ScenarioConfig(
        initial_attitude_deg=[[10, 0, 0]],
        arm_length=[0.3, 0.6, 0.9],
        params={"motor_tau_rise": [0.0, 0.02, 0.04]},
        combine="zip",
    )
    runs = expand(sc, 0.02, 0.31)
    assert runs.params["motor_tau_rise"].tolist() == [0.0, 0.02, 0.04]
    sc.params = {"motor_tau_rise": [0.0, 0.02]}
    with pytest.raises(ScenarioError, match="combine=zip needs as many"):
        expand(sc, 0.02, 0.31)


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"motor_tau_rse": 0.1}, "scenario.params.motor_tau_rse is invalid"),
        ({"arm_length": [0.3]}, "scenario.arm_length"),
        ({"inertia_x": [0.01, -1.0]}, "inertia_x must be > 0"),
        ({"command_delay": [0.5]}, "whole number"),
        ({"motor_tau_rise": []}, "non-empty list"),
    ],
)
def test_bad_params_sweeps_raise(params, match):
    with pytest.raises(ScenarioError, match=match):
        expand(ScenarioConfig(initial_attitude_deg=[0, 0, 5], params=params), 0.02, 0.31)


def test_swept_lag_reaches_the_simulation_and_the_outputs(tmp_path):
    # PD-III from 20 deg roll: a slower rotor makes the response slower and the
    # commanded throttle differ from the applied one
    sc = ScenarioConfig(
        name="lag",
        initial_attitude_deg=[[20.0, 0.0, 0.0]],
        params={"motor_tau_rise": [0.0, 0.08], "motor_tau_fall": 0.08},
        duration_s=3.0,
    )
    res = evaluate(PD3, sc, EnvConfig())
    t = res.trajectories
    assert t.params["motor_tau_rise"].tolist() == [0.0, 0.08]
    assert t.commanded_action is not None
    assert not np.allclose(t.commanded_action[1], t.applied_action[1])
    iae = res.metrics["iae_deg_s"][:, 0]
    assert iae[1] > iae[0]
    res.save(tmp_path)
    back = Trajectories.load(tmp_path / "trajectories.npz")
    assert back.params["motor_tau_rise"].tolist() == [0.0, 0.08]
    assert np.array_equal(back.commanded_action, t.commanded_action)
    summary = read_summary(tmp_path / "summary.json")
    assert run_metric(summary, "param_motor_tau_rise").tolist() == [0.0, 0.08]
    header = (tmp_path / "metrics.csv").read_text().splitlines()[0]
    assert "param_motor_tau_fall" in header and "action_smoothness" in header


def test_noise_sweep_in_degrees_changes_only_the_measurement():
    sc = ScenarioConfig(
        initial_attitude_deg=[[15.0, -10.0, 5.0]],
        params={"noise_attitude_deg": [0.0, 0.5]},
        duration_s=4.0,
    )
    res = evaluate(PD3, sc, EnvConfig(params=ParamsConfig(noise_rates_deg=0.0)))
    smooth = res.metrics["action_smoothness"]
    assert smooth[1] > 1.5 * smooth[0]  # the PD law passes the noise on to the rotors
    assert res.metrics["steady_state_mae_deg"][1].max() < 1.0  # but still settles


def test_action_smoothness_is_the_mean_absolute_step_change():
    # rotor 1 alternates 0.4 / 0.6 (|delta| = 0.2 each step), the others stay: mean 0.05
    a = np.full((2, 5, 4), 0.5)
    a[0, :, 0] = [0.4, 0.6, 0.4, 0.6, 0.4]
    alive = np.ones((2, 6), dtype=bool)
    assert action_smoothness(a, alive).tolist() == pytest.approx([0.05, 0.0])
    # only step pairs inside the envelope count: after step 2, run 0 is out
    alive[0, 2:] = False
    assert action_smoothness(a, alive)[0] == pytest.approx(0.05)
    a[0, 2:, 0] = 1.0  # changes after leaving do not count
    assert action_smoothness(a, alive)[0] == pytest.approx(0.05)


def test_mean_motor_output_is_the_mean_applied_throttle():
    a = np.zeros((1, 4, 4))
    a[0, :, :2] = 1.0  # two rotors full, two idle: 0.5
    a[0, 3] = 0.0
    alive = np.ones((1, 5), dtype=bool)
    alive[0, 3:] = False  # the last step is outside
    assert mean_motor_output(a, alive)[0] == pytest.approx(0.5)
    assert mean_motor_output(a)[0] == pytest.approx(0.375)


def test_settled_needs_every_sample_of_the_window_in_the_band_and_no_exit():
    from quadrl.results.metrics import settled

    e = np.zeros((4, 11, 3))  # dt 1 s, window 2 s: samples 8, 9, 10
    e[1, 9, 2] = 1.5  # one sample outside the band in the window
    e[2, 5, 0] = 30.0  # outside the band before the window only: settled
    e[3, 10, 1] = np.nan  # left the envelope at the end
    assert settled(e, 1.0, 1.0, 2.0).tolist() == [1.0, 0.0, 1.0, 0.0]


def test_param_map_has_one_cell_per_value_pair(tmp_path):
    from quadrl.plotting import plot_param_map

    sc = ScenarioConfig(
        name="map",
        initial_attitude_deg=[[20.0, 0.0, 0.0], [-10.0, 5.0, 0.0]],
        arm_length=[0.3, 0.9],
        params={"motor_tau_rise": [0.0, 0.1]},
        duration_s=4.0,
    )
    res = evaluate(PD3, sc, EnvConfig())
    res.save(tmp_path / "pd")
    settled = res.metrics["settled"].reshape(2, 2, 2)  # start, arm, tau
    assert settled[:, 0, 0].all() and not settled[:, 1, 0].any()  # PD-III fails at 0.9 m
    out = plot_param_map([tmp_path / "pd"], tmp_path / "map.png")
    assert out.stat().st_size > 10_000
    with pytest.raises(ValueError, match="did not sweep"):
        plot_param_map([tmp_path / "pd"], tmp_path / "x.png", y="param_inertia_x")


def test_params_zip_sweeps_fields_together():
    sc = ScenarioConfig(
        initial_attitude_deg=[[10, 0, 0], [0, 10, 0]],
        arm_length=[0.3, 0.9],
        params={"motor_tau_rise": [0.0, 0.05], "motor_tau_fall": [0.0, 0.05]},
        params_zip=True,
    )
    runs = expand(sc, 0.02, 0.31)
    assert runs.num_runs == 8  # 2 starts x 2 arms x 2 (rise, fall) pairs
    assert np.array_equal(runs.params["motor_tau_rise"], runs.params["motor_tau_fall"])
    sc.params = {"motor_tau_rise": [0.0, 0.05], "motor_tau_fall": [0.0, 0.05, 0.1]}
    with pytest.raises(ScenarioError, match="params_zip=true needs equally long"):
        expand(sc, 0.02, 0.31)
