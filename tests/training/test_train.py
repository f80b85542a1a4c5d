"""Short training runs through Hydra's compose API, resume after a kill, offline wandb."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from quadrl.checkpoint import load_checkpoint
from quadrl.policies import load_policy
from quadrl.training.loop import train
from quadrl.training.run import prepare

ROOT = Path(__file__).resolve().parents[2]


def _mean(rows, key, part):
    vals = [r[key] for r in rows if key in r]
    k = max(1, len(vals) // 4)
    return sum(vals[:k]) / k if part == "first" else sum(vals[-k:]) / k


# Least improvement of the mean return over the last quarter of the iterations against
# the first quarter, as a fraction of |first|: about 0.6x the smallest improvement
# measured over seeds 0-4 (tools/learning_margins.py; docs/testing.md has the numbers:
# PPO 0.744-0.768, PPO-DWC 0.178-0.638, PPO-PD 0.175-0.222, PPO-DWC-PD 0.165-0.217).
MIN_GAIN = {"ppo": 0.45, "ppo_dwc": 0.1, "ppo_pd": 0.1, "ppo_dwc_pd": 0.1}


@pytest.mark.parametrize("algo", ["ppo", "ppo_dwc", "ppo_pd", "ppo_dwc_pd"])
def test_short_training_improves_every_variant(compose_cfg, tiny, tmp_path, algo):
    # Small but real: 64 envs with 1 s episodes, 80 iterations. Without SAS the policy must
    # learn to stop crashing (episodes get longer); with SAS it must improve on the PD law
    # it starts from (return goes up).
    cfg = compose_cfg(
        *tiny,
        f"algo={algo}",
        "env.episode_length_s=1.0",
        "collector.total_frames=163840",
        "checkpoint.every_iters=100",
        "optim.lr=1e-3",
    )
    typed, container, _ = prepare(cfg)
    result = train(typed, tmp_path, container)
    h = result.history
    assert result.frames == 163840
    first, last = _mean(h, "return_mean", "first"), _mean(h, "return_mean", "last")
    assert last > first + MIN_GAIN[algo] * abs(first), (first, last)
    if "pd" not in algo:
        assert _mean(h, "crash_fraction", "last") < _mean(h, "crash_fraction", "first")
    if "dwc" in algo:
        # alpha_IS moves by Eq. 12 (x2, /2 or unchanged within its bounds) and does move
        # over 80 iterations; a loop that never applies Eq. 12 reports alpha_IS_init forever
        d = typed.algo.dwc
        alphas = [d.alpha_is_init] + [r["alpha_is"] for r in h]
        lo, hi = d.alpha_is_min, d.alpha_is_max
        for a, b in zip(alphas, alphas[1:], strict=False):
            assert b in {min(max(f * a, lo), hi) for f in (0.5, 1.0, 2.0)}, (a, b)
        assert len(set(alphas)) > 1, alphas
        assert all(0.0 <= r["zero_grad_fraction_dwc"] <= 1.0 for r in h)
    assert (tmp_path / "checkpoint.pt").is_file()
    assert (tmp_path / "logs" / "train" / "scalars" / "return_mean.csv").is_file()
    loaded = load_policy(tmp_path)
    assert loaded.name == typed.variant
    assert loaded.frames == 163840


def test_resume_continues_exactly_where_an_uninterrupted_run_ends(compose_cfg, tiny, tmp_path):
    cfg = compose_cfg(*tiny, "algo=ppo_dwc_pd")
    typed, container, _ = prepare(cfg)
    train(typed, tmp_path / "full", container)
    train(typed, tmp_path / "part", container, max_iterations=2)
    assert load_checkpoint(tmp_path / "part")["iteration"] == 2
    resumed_cfg = compose_cfg(*tiny, "algo=ppo_dwc_pd", f"resume={tmp_path / 'part'}")
    typed2, container2, run_dir = prepare(resumed_cfg, [f"resume={tmp_path / 'part'}"])
    assert run_dir == tmp_path / "part"
    train(typed2, run_dir, container2)
    full, part = load_checkpoint(tmp_path / "full"), load_checkpoint(tmp_path / "part")
    assert part["frames"] == full["frames"] == 8192
    for k, v in full["loss"].items():
        assert torch.equal(v, part["loss"][k]), k
    csv = "logs/train/scalars/loss_critic.csv"
    assert (tmp_path / "full" / csv).read_text() == (tmp_path / "part" / csv).read_text()


def test_resume_refuses_overrides_that_change_the_run(compose_cfg, tiny, tmp_path):
    cfg = compose_cfg(*tiny, "algo=ppo")
    typed, container, _ = prepare(cfg)
    train(typed, tmp_path, container, max_iterations=1)
    bad = compose_cfg(*tiny, "algo=ppo", "optim.lr=0.1", f"resume={tmp_path}")
    with pytest.raises(ValueError, match="optim.lr"):
        prepare(bad, ["optim.lr=0.1", f"resume={tmp_path}"])


def test_wandb_offline_run_is_written_without_network(compose_cfg, tiny, tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    cfg = compose_cfg(*tiny, "algo=ppo", "logger=wandb", "collector.total_frames=4096")
    typed, container, _ = prepare(cfg)
    train(typed, tmp_path, container)
    runs = list((tmp_path / "wandb").glob("offline-run-*"))
    assert len(runs) == 1
    assert list(runs[0].glob("*.wandb")), "no offline run file for `wandb sync`"


@pytest.mark.parametrize("algo", ["ppo", "ppo_dwc"])
def test_lean_update_path_learns_exactly_what_the_torchrl_path_learns(
    compose_cfg, tiny, tmp_path, algo, monkeypatch
):
    # Two iterations with the lean losses and the fused collection policy, two with
    # TorchRL's get_dist / ValueOperator path and the actor + second-Normal policy: the
    # parameters after the same seed must be bitwise equal ("nothing changes what is learned").
    from tensordict.nn import TensorDictModule, TensorDictSequential

    from quadrl import keys
    from quadrl.models import PerDimensionLogProb
    from quadrl.objectives.lean import LeanPathMixin
    from quadrl.training import loop

    typed, container, _ = prepare(compose_cfg(*tiny, f"algo={algo}"))
    lean = train(typed, tmp_path / "lean", container, max_iterations=2)

    def stock_policy(actor, **_):
        store = TensorDictModule(
            PerDimensionLogProb(), [keys.LOC, keys.SCALE, "action"], [keys.LOG_PROB_DIMS]
        )
        return TensorDictSequential(actor, store)

    monkeypatch.setattr(LeanPathMixin, "lean", False)
    monkeypatch.setattr(loop, "collection_policy", stock_policy)
    stock = train(typed, tmp_path / "stock", container, max_iterations=2)
    a, b = load_checkpoint(lean.checkpoint)["loss"], load_checkpoint(stock.checkpoint)["loss"]
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert lean.history[-1]["loss_objective"] == stock.history[-1]["loss_objective"]
