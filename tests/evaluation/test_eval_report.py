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
