"""Training regimes (conf/regime) and the DISC-faithful options: what each key changes,
clip activity in the paper and DISC regimes, reuse with a fixed number of gradient steps,
normalisation through save, resume and evaluation, the convergence evaluation."""

from __future__ import annotations

import math

import pytest
import torch

from quadrl.checkpoint import load_checkpoint
from quadrl.config import ConfigError
from quadrl.policies import load_policy
from quadrl.training.loop import train
from quadrl.training.run import prepare


def test_regimes_set_their_sources_values_and_every_key_works_alone(compose_cfg):
    disc = prepare(compose_cfg("algo=ppo_dwc", "regime=disc"))[0]
    assert (disc.env.num_envs, disc.collector.frames_per_batch) == (16, 2048)
    assert (disc.algo.num_epochs, disc.algo.num_minibatches) == (10, 32)
    assert disc.optim.max_grad_norm is None and disc.optim.lr_min == 1e-4
    assert disc.algo.clip_value == 0.4 and disc.algo.entropy_coeff == 0.0
    assert disc.algo.dwc_clip_epsilon == 0.4 and disc.algo.clip_epsilon == 0.2
    assert disc.algo.dwc.reuse and disc.env.obs_norm and disc.env.reward_scaling
    paper = prepare(compose_cfg("algo=ppo", "regime=paper"))[0]
    assert (paper.env.num_envs, paper.collector.frames_per_batch // 16) == (4, 128)
    assert paper.optim.lr == 2.5e-4 and not paper.optim.anneal_lr
    default = prepare(compose_cfg("algo=ppo"))[0]
    assert default.regime.name == "default" and default.optim.max_grad_norm == 0.5
    # composes with sas=, and a command-line key beats the regime
    pd = prepare(compose_cfg("algo=ppo_pd", "regime=disc", "algo.num_epochs=3"))[0]
    assert pd.variant == "ppo_pd-param_iii" and pd.algo.num_epochs == 3
    # every option is an ordinary key
    alone = prepare(compose_cfg("optim.max_grad_norm=null", "optim.lr_min=1e-4"))[0]
    assert alone.optim.max_grad_norm is None and alone.regime.name == "default"


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("optim.lr_min=1", "optim.lr_min"),
        ("algo.clip_value=-0.1", "algo.clip_value"),
        ("algo.dwc.clip_epsilon=1.5", "algo.dwc.clip_epsilon"),
        ("eval.convergence_every=-1", "eval.convergence_every"),
        ("env.obs_norm_clip=0", "env.obs_norm_clip"),
    ],
)
def test_bad_new_keys_raise_naming_the_key(compose_cfg, override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        prepare(compose_cfg(override))


@pytest.mark.parametrize("regime", ["disc", "paper"])
def test_ppo_clip_binds_in_the_paper_and_disc_regimes(compose_cfg, tmp_path, regime):
    # The acceptance check of issue 7: in these regimes PPO's joint clip zeroes the gradient
    # of well over 1 % of the samples from the first iterations (measured 7-11 %), while at
    # the default settings it stays near 1e-3.
    cfg = compose_cfg(
        "algo=ppo",
        f"regime={regime}",
        "logger=csv",
        "progress=false",
        "eval.enabled=false",
        "collector.total_frames=4096",
    )
    typed, container, _ = prepare(cfg)
    h = train(typed, tmp_path, container).history
    assert all(0.01 < r["zero_grad_fraction_joint"] < 0.5 for r in h), h
    assert all(r["grad_norm"] > 0.5 for r in h)  # logged before (no) clipping
    csv = tmp_path / "logs" / "train" / "scalars" / "zero_grad_fraction_joint.csv"
    assert len(csv.read_text().splitlines()) == 2


def test_reuse_keeps_gradient_steps_fixed_while_old_batches_accumulate(compose_cfg, tiny, tmp_path):
    cfg = compose_cfg(
        *tiny,
        "algo=ppo_dwc",
        "algo.dwc.reuse=true",
        "algo.num_epochs=2",
        "algo.num_minibatches=4",
        "collector.total_frames=8192",
    )
    typed, container, _ = prepare(cfg)
    h = train(typed, tmp_path, container).history
    reused = [r["reused_batches"] for r in h]
    assert reused[0] == 0 and reused[-1] >= 2  # old batches are kept...
    assert [r["grad_steps"] for r in h] == [8.0] * len(h)  # ...the step count stays 2 x 4
    # and the minibatch grows by one on-policy share per kept batch
    assert [r["minibatch_size"] for r in h] == [512.0 * (1 + k) for k in reused]


def test_normalisation_survives_save_and_resume_and_the_policy_applies_it(
    compose_cfg, tiny, tmp_path
):
    cfg = compose_cfg(
        *tiny,
        "algo=ppo",
        "env.obs_norm=true",
        "env.reward_scaling=true",
        "checkpoint.every_iters=2",
    )
    typed, container, _ = prepare(cfg)
    train(typed, tmp_path, container, max_iterations=2)
    payload = load_checkpoint(tmp_path)
    norm = payload["obs_norm"]
    assert norm["key"] == "observation" and norm["clip"] == 10.0
    assert norm["loc"].shape == (6,) and bool((norm["scale"] > 0).all())
    assert not torch.allclose(norm["scale"], torch.ones(6))  # real statistics, not a default
    # resume: the env transform starts from the saved statistics
    resumed, rcont, _ = prepare(
        compose_cfg(*tiny, f"resume={tmp_path}", "collector.total_frames=8192"),
        [f"resume={tmp_path}", "collector.total_frames=8192"],
    )
    result = train(resumed, tmp_path, rcont, max_iterations=1)
    assert result.iterations == 3
    after = load_checkpoint(tmp_path)["obs_norm"]
    # one more iteration of the same running statistics: close to, not reset from, the saved
    assert torch.allclose(after["loc"], norm["loc"], atol=0.05)
    # evaluation: the loaded policy reads raw observations and normalises them itself
    loaded = load_policy(tmp_path)
    head = load_checkpoint(tmp_path)
    from tensordict import TensorDict

    from quadrl.envs.factory import make_env
    from quadrl.models import build_actor, model_kwargs

    env = make_env(typed.env, typed.sas, num_envs=1, track_returns=False, normalize=False)
    actor = build_actor(env.action_spec, **model_kwargs(typed.model))
    actor.load_state_dict(head["actor"])
    raw = torch.tensor([[0.5, -0.2, 0.1, 0.3, -0.4, 0.05]])
    by_hand = ((raw - after["loc"]) / after["scale"]).clamp(-10, 10)
    want = actor.module[0](TensorDict({"observation": by_hand}, [1]))["loc"]
    got = loaded.policy(TensorDict({"observation": raw}, [1]))["action"]
    torch.testing.assert_close(got, want)
    unnormalised = actor.module[0](TensorDict({"observation": raw}, [1]))["loc"]
    assert not torch.allclose(got, unnormalised)


def test_convergence_evaluation_is_logged_every_k_iterations(compose_cfg, tiny, tmp_path):
    cfg = compose_cfg(*tiny, "algo=ppo", "eval.convergence_every=2", "eval.convergence_starts=8")
    typed, container, _ = prepare(cfg)
    h = train(typed, tmp_path, container).history
    assert ["eval_return" in r for r in h] == [False, True, False, True]
    assert all(math.isfinite(r["eval_return"]) and r["eval_return"] < 0 for r in h[1::2])
    assert all(0 <= r["eval_error_deg"] <= 45 * math.sqrt(3) for r in h[1::2])


def test_convergence_evaluation_is_deterministic_and_fixed(compose_cfg):
    from quadrl.envs.factory import make_env
    from quadrl.models import build_actor
    from quadrl.training.convergence import ConvergenceEvaluator, fixed_starts

    typed = prepare(compose_cfg("algo=ppo", "env.episode_length_s=0.5"))[0]
    starts = fixed_starts(64, 40.0, 12345)
    assert torch.equal(starts, fixed_starts(64, 40.0, 12345))
    assert float(starts.abs().max()) <= 40.0 and len({tuple(s) for s in starts.tolist()}) == 64
    env = make_env(typed.env, typed.sas, num_envs=1)
    torch.manual_seed(0)
    actor = build_actor(env.action_spec)
    ev = ConvergenceEvaluator(typed.env, typed.sas, 64, 12345)
    a, b = ev(actor), ev(actor)
    assert a == b and a["eval_return"] < 0
