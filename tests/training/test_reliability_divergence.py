"""Divergence guard (``quadrl/training/guard.py``), with the fault injected where it happens.

The run is poisoned deterministically: at a chosen iteration, the loss module's forward
returns a NaN critic loss (as a too large learning rate eventually does), so that the NaN
goes through the real backward pass, gradient clipping and Adam step into the weights,
and the guard has to catch it before the iteration is logged or checkpointed.
"""

from __future__ import annotations

import json
import math

import pytest
import torch
from torch import nn

import quadrl.training.loop as loop
from quadrl.checkpoint import load_checkpoint
from quadrl.cli import call
from quadrl.errors import DivergenceError
from quadrl.policies import load_policy
from quadrl.training.guard import check_finite
from quadrl.training.run import run
from quadrl.training.sweep import run_job

FPB = 2048


def _poison_at(monkeypatch, iteration: int, ckpt_path) -> dict[str, bytes]:
    """Make update number ``iteration`` (1-based) compute a NaN critic loss; returns the
    checkpoint's bytes as they were just before that update."""
    real = loop.ppo_epochs  # the update's gradient steps
    seen = {"n": 0}
    before: dict[str, bytes] = {}

    def update(cfg, sample, learner, *args, **kwargs):
        seen["n"] += 1
        if seen["n"] != iteration:
            return real(cfg, sample, learner, *args, **kwargs)
        before["checkpoint"] = ckpt_path.read_bytes() if ckpt_path.exists() else b""

        def nan_loss(module, inputs, out):
            out.set("loss_critic", out.get("loss_critic") * math.nan)

        handle = learner.loss.register_forward_hook(nan_loss)
        try:
            return real(cfg, sample, learner, *args, **kwargs)
        finally:
            handle.remove()

    monkeypatch.setattr(loop, "ppo_epochs", update)
    return before


def _steps(run_dir, name="loss_critic"):
    text = (run_dir / f"logs/train/scalars/{name}.csv").read_text()
    return [float(line.split(",")[0]) for line in text.split()]


def test_divergence_stops_with_status_7_and_keeps_a_resumable_evaluable_checkpoint(
    compose_cfg, tiny, tmp_path, monkeypatch, capsys
):
    for key in ("HYDRA_FULL_ERROR", "QUADRL_DEBUG"):
        monkeypatch.delenv(key, raising=False)
    args = [*tiny, "algo=ppo", f"collector.total_frames={4 * FPB}"]  # 4 iterations
    before = _poison_at(monkeypatch, 3, tmp_path / "checkpoint.pt")
    with pytest.raises(SystemExit) as info:  # what scripts/train.py does with the error
        call(lambda: run_job(compose_cfg(*args), tmp_path, args, isolate=False), "train.py")
    assert info.value.code == DivergenceError.exit_code == 7
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("train.py: error: training diverged at iteration 3: non-finite")
    for what in ("loss_critic", "grad_norm", "parameter"):  # NaN loss -> gradient -> weights
        assert what in err[0], err[0]
    assert "iteration 2" in err[0]  # the kept checkpoint is named
    # the last good checkpoint is byte for byte the one before the poisoned update
    assert (tmp_path / "checkpoint.pt").read_bytes() == before["checkpoint"]
    ckpt = load_checkpoint(tmp_path)
    assert ckpt["iteration"] == 2
    assert all(torch.isfinite(v).all() for v in ckpt["loss"].values())
    assert _steps(tmp_path) == [FPB, 2 * FPB], "the diverged iteration was logged"
    status = json.loads((tmp_path / "status.json").read_text())
    assert status["status"] == "diverged" and "iteration 3" in status["reason"]
    assert "diverged at iteration 3" in (tmp_path / "FAILED").read_text()

    # evaluable: the policy loads and flies a short tracking run with finite errors
    from dataclasses import replace

    from quadrl.evaluation.controllers import PolicyController
    from quadrl.evaluation.rollout import evaluate
    from quadrl.evaluation.scenarios import SCENARIOS

    policy = PolicyController(load_policy(tmp_path))
    result = evaluate(policy, replace(SCENARIOS["tracking"], duration_s=0.5))
    assert torch.isfinite(torch.as_tensor(result.trajectories.applied_action)).all()

    # resumable: without the fault, the same run continues from iteration 2 to the end
    monkeypatch.undo()
    more = [f"resume={tmp_path}"]
    summary = run(compose_cfg(*args, *more), tmp_path / "hydra_dir", more)
    assert summary["status"] == "finished" and summary["iterations"] == 4
    assert load_checkpoint(tmp_path)["iteration"] == 4
    assert _steps(tmp_path) == [FPB * k for k in range(1, 5)]
    assert not (tmp_path / "FAILED").exists()
    assert json.loads((tmp_path / "status.json").read_text())["status"] == "finished"


def test_divergence_before_the_first_checkpoint_writes_none(
    compose_cfg, tiny, tmp_path, monkeypatch
):
    args = [*tiny, "algo=ppo", f"collector.total_frames={2 * FPB}"]
    _poison_at(monkeypatch, 1, tmp_path / "checkpoint.pt")
    with pytest.raises(DivergenceError, match="iteration 1: .*no checkpoint had been written"):
        run(compose_cfg(*args), tmp_path, args)
    assert not (tmp_path / "checkpoint.pt").exists()
    assert json.loads((tmp_path / "status.json").read_text())["status"] == "diverged"


@pytest.mark.parametrize(
    ("stats", "poison_weight", "named"),
    [
        ({"loss_objective": math.nan, "grad_norm": 1.0}, False, "loss_objective"),
        ({"loss_objective": 0.1, "grad_norm": math.inf}, False, "grad_norm"),
        ({"loss_objective": 0.1, "grad_norm": 1.0}, True, r"1 parameter tensor\(s\) \(weight\)"),
    ],
)
def test_guard_names_each_kind_of_non_finite_value(tmp_path, stats, poison_weight, named):
    module = nn.Linear(2, 2)
    if poison_weight:
        with torch.no_grad():
            module.weight[0, 0] = math.nan
    with pytest.raises(DivergenceError, match=f"iteration 5: non-finite {named}"):
        check_finite(stats, module, 5, tmp_path / "checkpoint.pt", 4)
    check_finite({"loss_objective": 0.1, "grad_norm": 1.0}, nn.Linear(2, 2), 5, tmp_path, 4)
