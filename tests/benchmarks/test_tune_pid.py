"""``scripts/tune_pid.py`` flies its cases through quadrl's evaluation and scores them with
the results core: its numbers are those of ``scripts/eval.py`` for the same controller."""

from __future__ import annotations

import importlib.util
import math
import sys

import numpy as np
import pytest
import torch

from quadrl.controllers import DEFAULT_PID_GAINS
from quadrl.evaluation.controllers import PIDBaseline
from quadrl.evaluation.rollout import evaluate

from .conftest import ROOT


@pytest.fixture(scope="module")
def tune_pid():
    spec = importlib.util.spec_from_file_location("tune_pid", ROOT / "scripts" / "tune_pid.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


def test_untrimmed_pid_scores_as_the_evaluation_does(tune_pid):
    starts = [(-30.0, -20.0, -10.0), (20.0, 25.0, 15.0)]
    sc = tune_pid.scenario(starts, [0.31, 0.31])
    res = tune_pid.run(
        tune_pid.Trimmed(tune_pid.pid_law(DEFAULT_PID_GAINS), torch.zeros(2, 4), "pid"), sc
    )
    ref = evaluate(PIDBaseline(), sc, options=tune_pid.OPTIONS).metrics
    assert np.array_equal(res["iae"], ref["iae_deg_s"])
    assert np.array_equal(res["ss"], ref["steady_state_mae_deg"])
    assert res["settled"].all() and not res["exited"].any()


def test_trim_leaves_pd_its_hand_derived_offset_and_pid_removes_it(tune_pid):
    # trim (+0.03, 0, 0, -0.03) is a torque (-0.03, -0.03, +0.06) in mixer units; PD-III
    # holds it with e = torque / |k_p|: 0.015, 0.015, 0.02 rad = 0.859, 0.859, 1.146 deg
    sc = tune_pid.scenario([(-15.0, -10.0, -10.0)], [0.31])
    trim = torch.tensor([tune_pid.TRIM])
    pd = tune_pid.run(tune_pid.Trimmed(tune_pid.pd_law, trim, "pd"), sc)
    want = [math.degrees(0.015), math.degrees(0.015), math.degrees(0.02)]
    assert pd["ss"][0] == pytest.approx(want, rel=1e-3)
    assert not pd["settled"][0] and math.isinf(pd["settle_s"][0])
    pid = tune_pid.run(tune_pid.Trimmed(tune_pid.pid_law(DEFAULT_PID_GAINS), trim, "pid"), sc)
    assert pid["settled"][0] and pid["ss"][0].max() < 1e-4


def test_a_case_that_leaves_the_envelope_is_infeasible(tune_pid):
    sc = tune_pid.scenario([(-15.0, -10.0, -10.0)], [0.31])
    push = torch.tensor([[1.0, -1.0, -1.0, 1.0]])  # saturating trim: no law holds it
    res = tune_pid.run(tune_pid.Trimmed(tune_pid.pd_law, push, "pd"), sc)
    assert res["exited"][0] and not res["settled"][0] and np.isnan(res["iae"][0]).all()
