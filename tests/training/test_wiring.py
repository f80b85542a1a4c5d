"""The training loop's wiring checked against independent references.

Each test trains a few tiny iterations with the loop recorded (``recorder`` fixture of
``conftest.py``: the collected batches, the critic as it was when each batch arrived, and
every minibatch the loss received) and recomputes what the loop should have handed over:

- the advantages and value targets: TorchRL's functional GAE run on each env row of the
  collected batch separately, with the *configured* gamma and lambda (set away from their
  defaults so that swapped or hard-coded values show) and the critic of that iteration;
- ``alpha_IS``: Eq. (12) applied to the previous iteration's value and this iteration's mean
  ``J_IS``, and the loss of the next iteration using that value.

Matching is by sample (observation and action bytes), so the tests do not depend on how the
loop shuffles or arranges minibatches.
"""

from __future__ import annotations

import pytest
import torch
from torchrl.objectives.value.functional import generalized_advantage_estimate

from quadrl import keys
from quadrl.training.loop import train
from quadrl.training.run import prepare

GAMMA, LMBDA = 0.9, 0.7  # away from the defaults (0.99, 0.95) and from each other

SMALL = [
    "logger=csv",
    "progress=false",
    "eval.enabled=false",
    "torch_threads=1",
    "env.num_envs=16",
    "collector.frames_per_batch=512",  # 32 steps per env row
    "collector.total_frames=1536",  # 3 iterations
    "checkpoint.every_iters=100",
    "env.episode_length_s=0.3",  # 15 steps: every row has done flags inside the batch
    "algo.num_epochs=2",
    f"algo.gamma={GAMMA}",
    f"algo.lmbda={LMBDA}",
]


def _key(obs: torch.Tensor, action: torch.Tensor) -> list[bytes]:
    """One exact key per sample: its observation and action bytes."""
    rows = torch.cat((obs, action), dim=-1).reshape(-1, obs.shape[-1] + action.shape[-1])
    return [r.numpy().tobytes() for r in rows]


def _reference_gae(batch, critic) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """GAE of an ``(N, T)`` batch, computed row by row: advantage, value target, value."""
    adv, target, value = [], [], []
    with torch.no_grad():
        for row in batch.unbind(0):  # one env row (T,) at a time: no mixing across envs
            v = critic(row.select(keys.OBSERVATION).clone())["state_value"]
            nv = critic(row["next"].select(keys.OBSERVATION).clone())["state_value"]
            a, t = generalized_advantage_estimate(
                GAMMA,
                LMBDA,
                v,
                nv,
                row["next", "reward"],
                row["next", "done"],
                row["next", "terminated"],
                time_dim=-2,
            )
            adv.append(a)
            target.append(t)
            value.append(v)
    return torch.stack(adv), torch.stack(target), torch.stack(value)


@pytest.mark.parametrize("algo", ["ppo", "ppo_dwc_pd"])
def test_loss_receives_gae_per_env_row_with_the_configured_gamma_and_lambda(
    compose_cfg, recorder, tmp_path, algo
):
    typed, container, _ = prepare(compose_cfg(*SMALL, f"algo={algo}"))
    result = train(typed, tmp_path, container)
    assert result.iterations == 3 and len(recorder.batches) == 3
    for i, batch in enumerate(recorder.batches):
        assert batch["next", "done"].any(1).all(), "every env row must end an episode"
        adv, target, value = _reference_gae(batch, recorder.critics[i])
        ref = dict(
            zip(
                _key(batch[keys.OBSERVATION], batch["action"]),
                torch.cat((adv, target, value), -1).reshape(-1, 3),
                strict=True,
            )
        )
        calls = recorder.calls_of(i)
        assert len(calls) == typed.algo.num_epochs * typed.algo.num_minibatches
        seen: dict[bytes, int] = {}
        for call in calls:
            td = call.td
            got = torch.cat((td["advantage"], td["value_target"], td["state_value"]), -1)
            for k, row in zip(_key(td[keys.OBSERVATION], td["action"]), got, strict=True):
                assert k in ref, "the loss received a sample that was not collected"
                seen[k] = seen.get(k, 0) + 1
                torch.testing.assert_close(row, ref[k], rtol=1e-5, atol=1e-5)
        # every collected sample reaches the loss once per epoch
        assert set(seen) == set(ref)
        assert set(seen.values()) == {typed.algo.num_epochs}


def test_value_targets_are_what_the_critic_loss_regresses_on(compose_cfg, recorder, tmp_path):
    # loss_critic = critic_coeff * mean((V(s) - value_target)^2) over the minibatch, with
    # V the critic at that call (l2 loss, no value clipping in the default config)
    typed, container, _ = prepare(compose_cfg(*SMALL, "algo=ppo", "collector.total_frames=512"))
    train(typed, tmp_path, container)
    call = recorder.calls_of(0)[0]  # first minibatch: the critic is the collected one
    with torch.no_grad():
        v = recorder.critics[0](call.td.select(keys.OBSERVATION).clone())["state_value"]
    expected = typed.algo.critic_coeff * (v - call.td["value_target"]).pow(2).mean()
    torch.testing.assert_close(call.out["loss_critic"], expected, rtol=1e-5, atol=1e-7)


def _eq12(alpha: float, j_is: float, target: float, k: float, low: float, high: float) -> float:
    # Eq. 12 written out independently of quadrl.objectives.dwc
    if j_is > k * target:
        alpha = 2.0 * alpha
    elif j_is < target / k:
        alpha = 0.5 * alpha
    return min(max(alpha, low), high)


def test_alpha_is_follows_eq12_from_the_previous_value_and_j_is(compose_cfg, recorder, tmp_path):
    typed, container, _ = prepare(
        compose_cfg(
            *SMALL, "algo=ppo_dwc", "collector.total_frames=3072", "algo.dwc.is_target=1e-4"
        )
    )
    result = train(typed, tmp_path, container)
    d = typed.algo.dwc
    alphas = [r["alpha_is"] for r in result.history]
    prev = d.alpha_is_init
    for i, row in enumerate(result.history):
        calls = recorder.calls_of(i)
        # the loss of iteration i runs with the value Eq. 12 gave after iteration i - 1 ...
        assert {c.alpha_is for c in calls} == {prev}, i
        for c in calls:
            torch.testing.assert_close(c.out["loss_is"], prev * c.out["J_IS"])
        # ... and the history's J_IS is the mean over those calls
        j_is = sum(float(c.out["J_IS"]) for c in calls) / len(calls)
        assert row["J_IS"] == pytest.approx(j_is, rel=1e-6)
        expected = _eq12(
            prev, row["J_IS"], d.is_target, d.is_factor, d.alpha_is_min, d.alpha_is_max
        )
        assert row["alpha_is"] == expected, (i, prev, row["J_IS"])
        prev = expected
    assert len(set(alphas)) > 1, f"alpha_IS never moved ({alphas}): the test checks nothing"
    assert float(recorder.loss_module.alpha_is) == alphas[-1]


def test_the_update_is_adams_step_on_the_clipped_gradient_of_every_loss_term(
    compose_cfg, recorder, tmp_path
):
    # one iteration, one minibatch, one epoch: the loop makes exactly one optimiser step.
    # Reference: the loss module as it was before training, on the minibatch the loop
    # handed it, summing every loss_* term (objective, critic, entropy, IS), the gradient
    # clipped to optim.max_grad_norm and one torch Adam step at the configured lr. A tiny
    # max_grad_norm puts the clipped gradient below Adam's eps, so the step size shows
    # whether the clip was applied.
    overrides = [
        *SMALL,
        "algo=ppo_dwc_pd",
        "collector.total_frames=512",
        "algo.num_epochs=1",
        "algo.num_minibatches=1",
        "optim.max_grad_norm=1e-6",
    ]
    typed, container, _ = prepare(compose_cfg(*overrides))
    train(typed, tmp_path, container)
    (call,) = recorder.calls
    ref = recorder.initial_loss
    before = {k: v.detach().clone() for k, v in ref.named_parameters()}
    out = ref(call.td.clone())
    terms = sorted(k for k in out.keys() if k.startswith("loss_"))  # noqa: SIM118 (a TensorDict)
    assert terms == ["loss_critic", "loss_entropy", "loss_is", "loss_objective"]
    params = list(ref.parameters())
    optim = torch.optim.Adam(params, lr=typed.optim.lr, eps=typed.optim.eps)
    sum(out[k] for k in terms).backward()
    torch.nn.utils.clip_grad_norm_(params, typed.optim.max_grad_norm)
    optim.step()
    trained = dict(recorder.loss_module.named_parameters())
    for name, p in ref.named_parameters():
        torch.testing.assert_close(trained[name], p, rtol=0, atol=1e-9, msg=name)
    # and the step is not nothing: every weight matrix moved
    assert all(bool((p != before[n]).any()) for n, p in ref.named_parameters() if p.ndim == 2)


def test_episode_window_keeps_the_most_recent_episodes_in_time_order():
    # 2 envs x 4 steps; episodes end (time, env): (0, 1) R=1, (1, 0) R=2, (2, 1) R=3,
    # (3, 0) R=4, (3, 1) R=5. A window of 3 keeps the last three to end: 3, 4, 5.
    from tensordict import TensorDict

    from quadrl.training.episodes import EpisodeWindow

    done = torch.zeros(2, 4, 1, dtype=torch.bool)
    reward = torch.zeros(2, 4, 1)
    for ret, (t, env) in enumerate([(0, 1), (1, 0), (2, 1), (3, 0), (3, 1)], start=1):
        done[env, t] = True
        reward[env, t] = float(ret)
    nxt = {
        "done": done,
        "terminated": done & (reward > 3.5),  # the last two crashed
        "episode_reward": reward,
        "step_count": torch.full((2, 4, 1), 7),
    }
    batch = TensorDict({"next": nxt}, batch_size=[2, 4])
    window = EpisodeWindow(3)
    assert window.add(batch) == 5
    assert window.returns.tolist() == [3.0, 4.0, 5.0]
    assert window.stats() == {
        "return_mean": 4.0,
        "episode_length_mean": 7.0,
        "crash_fraction": pytest.approx(2 / 3),
    }
