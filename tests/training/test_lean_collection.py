"""The lean collection (issue 8): what the training collector leaves out changes nothing learned.

Each test trains a few iterations twice from the same seed, once as the loop runs by
default and once with one or more of its per-step savings switched back to TorchRL's
defaults, and asserts bitwise-equal parameters, optimiser state and statistics.
"""

from __future__ import annotations

import pytest
import torch

from quadrl import keys
from quadrl.checkpoint import load_checkpoint
from quadrl.models import collection_policy
from quadrl.objectives import LOSS_KEYS
from quadrl.training import loop
from quadrl.training.loop import train
from quadrl.training.run import prepare


def _stock_torchrl(monkeypatch) -> None:
    """The loop as before issue 8's collection changes: the Collector's default options
    (trajectory ids on), a policy that also writes ``"loc"`` / ``"scale"``, and every
    loss key of either loss in the replay buffer."""
    monkeypatch.setattr(loop, "collector_options", dict)
    monkeypatch.setattr(loop, "collection_policy", lambda actor, **_: collection_policy(actor))
    monkeypatch.setattr(
        loop,
        "loss_keys",
        lambda algo: LOSS_KEYS if algo.dwc.is_weighted_advantage else LOSS_KEYS[:-1],
    )


def _assert_same_learning(a, b) -> None:
    ca, cb = load_checkpoint(a.checkpoint), load_checkpoint(b.checkpoint)
    for part in ("loss", "actor"):
        assert ca[part].keys() == cb[part].keys()
        for k in ca[part]:
            assert torch.equal(ca[part][k], cb[part][k]), (part, k)
    sa, sb = ca["optimizer"]["state"], cb["optimizer"]["state"]
    assert sa.keys() == sb.keys()
    for i in sa:
        for k in ("exp_avg", "exp_avg_sq"):
            assert torch.equal(sa[i][k], sb[i][k]), (i, k)
    for ra, rb in zip(a.history, b.history, strict=True):
        for k, v in ra.items():
            if k not in ("fps", "update_time_s"):  # wall-clock
                assert rb[k] == v or (v != v and rb[k] != rb[k]), k  # NaN == NaN


@pytest.mark.parametrize("algo", ["ppo", "ppo_dwc_pd"])
def test_lean_collection_learns_exactly_what_the_stock_collector_learns(
    compose_cfg, tiny, tmp_path, algo, monkeypatch
):
    typed, container, _ = prepare(compose_cfg(*tiny, f"algo={algo}"))
    lean = train(typed, tmp_path / "lean", container, max_iterations=3)
    _stock_torchrl(monkeypatch)
    stock = train(typed, tmp_path / "stock", container, max_iterations=3)
    _assert_same_learning(lean, stock)
    # ... and it did leave the keys out: a batch of the default loop carries neither the
    # trajectory ids nor the Gaussian's parameters
    carried = set(load_checkpoint(lean.checkpoint)["carrier"].keys())
    assert "collector" not in carried and keys.LOC not in carried
    # plain PPO's ratio is joint: its collector leaves the per-dimension log-probs out
    assert (keys.LOG_PROB_DIMS in carried) == (algo != "ppo")
    assert "collector" in set(load_checkpoint(stock.checkpoint)["carrier"].keys())


def test_plain_ppo_minibatches_leave_out_the_per_dimension_log_probs(compose_cfg, tiny):
    ppo, _, _ = prepare(compose_cfg(*tiny, "algo=ppo"))
    dwc, _, _ = prepare(compose_cfg(*tiny, "algo=ppo_dwc"))
    assert keys.LOG_PROB_DIMS not in loop.loss_keys(ppo.algo)
    assert keys.LOG_PROB_DIMS in loop.loss_keys(dwc.algo)  # DWC's ratios are per dimension


def test_resume_from_a_checkpoint_with_the_stock_carrier(compose_cfg, tiny, tmp_path, monkeypatch):
    # a checkpoint written before the change (its carrier holds traj ids, loc and scale)
    # resumes with the lean collector exactly as the lean run continues
    typed, container, _ = prepare(compose_cfg(*tiny, "algo=ppo"))
    lean = train(typed, tmp_path / "lean", container, max_iterations=3)
    with monkeypatch.context() as m:
        _stock_torchrl(m)
        train(typed, tmp_path / "old", container, max_iterations=2)
    resume = f"resume={tmp_path / 'old'}"
    typed2, container2, run_dir = prepare(compose_cfg(*tiny, "algo=ppo", resume), [resume])
    rest = train(typed2, run_dir, container2, max_iterations=1)
    assert rest.iterations == 3
    a, b = load_checkpoint(lean.checkpoint), load_checkpoint(rest.checkpoint)
    for k in a["loss"]:
        assert torch.equal(a["loss"][k], b["loss"][k]), k
    assert set(b["carrier"].keys()) == set(a["carrier"].keys())
