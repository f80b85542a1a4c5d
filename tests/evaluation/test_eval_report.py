"""The evaluation table: every column explained under it."""

from __future__ import annotations

from dataclasses import replace

from quadrl.controllers.laws import get_preset
from quadrl.evaluation.controllers import PDBaseline
from quadrl.evaluation.report import format_table
from quadrl.evaluation.rollout import evaluate
from quadrl.evaluation.scenarios import SCENARIOS


def test_left_column_counts_exits_and_is_explained():
    # PD I alone from [-15, -10, -10] deg leaves the envelope at L = 0.1 m, not at 0.31 m
    sc = replace(SCENARIOS["robustness_size"], duration_s=2.0, arm_length=[0.31, 0.1])
    res = evaluate(PDBaseline(get_preset("param_i"), "param_i"), sc)
    assert res.trajectories.left_envelope.tolist() == [False, True]
    n_left = 1
    table = format_table([res]).splitlines()
    assert table[0].split("|")[0].split()[-2:] == ["runs", "left"]
    row = next(line for line in table if line.startswith("robustness_size"))
    assert row.split("|")[0].split()[-2:] == ["2", str(n_left)]
    assert "left: runs that left the flight envelope" in table[-1]


def test_smoothness_motor_output_and_swept_values_are_in_the_table():
    # two lags on one airframe: per run the swept value and GymFC's two metrics, in the
    # mean row their means over the runs
    sc = replace(
        SCENARIOS["stability"],
        duration_s=1.0,
        params={"motor_tau_rise": [0.0, 0.05], "motor_tau_fall": 0.05},
    )
    res = evaluate(PDBaseline(get_preset("param_iii"), "param_iii"), sc)
    m = res.summary()["runs"]
    du = [r["metrics"]["action_smoothness"] for r in m]
    u = [r["metrics"]["mean_motor_output"] for r in m]
    assert du[0] != du[1]
    per_run = format_table([res], per_run=True).splitlines()
    assert per_run[0].split("|")[0].split()[-2:] == ["motor_tau_rise", "motor_tau_fall"]
    assert per_run[0].split("|")[-1].split() == ["du", "u", "mean"]
    rows = [line for line in per_run if line.startswith("stability")]
    for row, tau, d, a in zip(rows, [0.0, 0.05], du, u, strict=True):
        left, *_, tail = row.split("|")
        assert [float(x) for x in left.split()[-2:]] == [tau, 0.05]
        assert [float(x) for x in tail.split()] == [round(d, 3), round(a, 3)]
    mean_row = next(x for x in format_table([res]).splitlines() if x.startswith("stability"))
    tail = mean_row.split("|")[-1].split()
    assert [float(x) for x in tail] == [round(sum(du) / 2, 3), round(sum(u) / 2, 3)]
    assert "du: mean |delta u| per rotor and step" in format_table([res]).splitlines()[-1]
