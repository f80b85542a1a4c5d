"""Truncated-IS GAE (DISC's GAE-V) and the batch reuse buffer (Algorithm 1, line 9)."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives.value.functional import generalized_advantage_estimate

from quadrl import keys
from quadrl.objectives import BatchReuseBuffer, DimensionWiseClipPPOLoss, truncated_is_gae


def _trajectories(n: int, t: int, seed: int) -> dict[str, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    terminated = torch.rand(n, t, 1, generator=gen) < 0.15
    truncated = torch.rand(n, t, 1, generator=gen) < 0.15
    return {
        "reward": torch.randn(n, t, 1, generator=gen),
        "value": torch.randn(n, t, 1, generator=gen),
        "next_value": torch.randn(n, t, 1, generator=gen),
        "done": terminated | truncated,
        "terminated": terminated,
    }


def test_equals_torchrl_gae_when_on_policy():
    x = _trajectories(3, 11, seed=0)
    assert x["terminated"].any() and (x["done"] & ~x["terminated"]).any()
    adv, target = truncated_is_gae(
        **x, log_rho_joint=torch.zeros_like(x["reward"]), gamma=0.97, lmbda=0.9
    )
    ref_adv, ref_target = generalized_advantage_estimate(
        0.97, 0.9, x["value"], x["next_value"], x["reward"], x["done"], x["terminated"]
    )
    torch.testing.assert_close(adv, ref_adv)
    torch.testing.assert_close(target, ref_target)

    # time-major layout (T, N, 1) with time_dim=0 gives the transposed result
    tm = {k: v.transpose(0, 1) for k, v in x.items()}
    adv_tm, _ = truncated_is_gae(
        **tm, log_rho_joint=torch.zeros_like(tm["reward"]), gamma=0.97, lmbda=0.9, time_dim=0
    )
    torch.testing.assert_close(adv_tm.transpose(0, 1), adv)


def test_matches_hand_computation_with_truncated_weights():
    # gamma = 0.9, lambda = 0.8 (gamma lambda = 0.72); rho = (2, 0.5, 0.25), c = (1, 0.5, 0.25)
    # delta_2 = 3 + 0.9 * 2.0 - 1.5 = 3.3        A_2 = 3.3
    # delta_1 = 2 + 0.9 * 1.5 - 1.0 = 2.35       A_1 = 2.35 + 0.72 * c_2 * A_2 = 2.944
    # delta_0 = 1 + 0.9 * 1.0 - 0.5 = 1.4        A_0 = 1.4 + 0.72 * c_1 * A_1 = 2.45984
    # value targets V_t + c_t A_t = (0.5 + 2.45984, 1.0 + 0.5 * 2.944, 1.5 + 0.25 * 3.3)
    def run(done, terminated):
        return truncated_is_gae(
            reward=torch.tensor([1.0, 2.0, 3.0]),
            value=torch.tensor([0.5, 1.0, 1.5]),
            next_value=torch.tensor([1.0, 1.5, 2.0]),
            done=torch.tensor(done),
            terminated=torch.tensor(terminated),
            log_rho_joint=torch.tensor([2.0, 0.5, 0.25]).log(),
            gamma=0.9,
            lmbda=0.8,
            time_dim=-1,
        )

    adv, target = run([False, False, False], [False, False, False])
    torch.testing.assert_close(adv, torch.tensor([2.45984, 2.944, 3.3]))
    torch.testing.assert_close(target, torch.tensor([2.95984, 2.472, 2.325]))

    # truncation after step 1: bootstrap from next_value but stop the trace; termination
    # after step 2: no bootstrap (delta_2 = 3 - 1.5 = 1.5)
    adv, _ = run([False, True, True], [False, False, True])
    torch.testing.assert_close(adv, torch.tensor([1.4 + 0.72 * 0.5 * 2.35, 2.35, 1.5]))


def test_rejects_mismatched_shapes_and_bad_discount():
    x = _trajectories(2, 4, seed=1)
    with pytest.raises(ValueError, match="log_rho_joint"):
        truncated_is_gae(**x, log_rho_joint=torch.zeros(2, 4), gamma=0.9, lmbda=0.9)
    with pytest.raises(ValueError, match="gamma"):
        truncated_is_gae(**x, log_rho_joint=torch.zeros(2, 4, 1), gamma=1.5, lmbda=0.9)


def _collected(actor, rho: float, seed: int, n: int = 2, t: int = 4) -> TensorDict:
    """A collector-shaped batch ``(n, t)`` whose per-dimension ratios under ``actor`` all
    equal ``rho`` (behaviour log-probs = current - log rho)."""
    gen = torch.Generator().manual_seed(seed)
    done = torch.zeros(n, t, 1, dtype=torch.bool)
    done[0, 1] = True
    td = TensorDict(
        {
            keys.OBSERVATION: torch.randn(n, t, 3, generator=gen),
            "action": torch.randn(n, t, 2, generator=gen),
            "advantage": torch.full((n, t, 1), 123.0),  # stale: must be recomputed
            "next": {
                keys.OBSERVATION: torch.randn(n, t, 3, generator=gen),
                "reward": torch.randn(n, t, 1, generator=gen),
                "done": done,
                "terminated": done.clone(),
            },
        },
        batch_size=[n, t],
    )
    with torch.no_grad():
        current = actor.get_dist(td.clone(False)).base_dist.log_prob(td["action"])
    td.set(keys.LOG_PROB_DIMS, current - math.log(rho))
    return td


def test_buffer_keeps_close_batches_and_recomputes_their_advantages(loc_actor, linear_critic):
    actor, critic = loc_actor(2), linear_critic
    buffer = BatchReuseBuffer(capacity=8, max_ratio_deviation=0.1, gamma=0.9, lmbda=0.8)
    close, far, current = (_collected(actor, r, seed=i) for i, r in enumerate([1.05, 1.2, 1.0]))
    for batch in (close, far, current):
        buffer.add(batch)
    out = buffer.gather(actor, critic)

    assert buffer.last_deviations == pytest.approx([0.05, 0.2, 0.0], abs=1e-6)
    assert out.batch_size == torch.Size([16])  # "far" (mean |rho - 1| = 0.2 > 0.1) dropped
    assert out["on_policy"].tolist() == [False] * 8 + [True] * 8
    torch.testing.assert_close(out[keys.OBSERVATION][8:], current[keys.OBSERVATION].reshape(8, 3))
    torch.testing.assert_close(out[keys.OBSERVATION][:8], close[keys.OBSERVATION].reshape(8, 3))

    with torch.no_grad():
        for batch, rows, rho in ((close, slice(0, 8), 1.05), (current, slice(8, 16), 1.0)):
            value = critic(batch.clone())["state_value"]
            next_value = critic(batch["next"].clone())["state_value"]
            adv, target = truncated_is_gae(
                batch["next", "reward"],
                value,
                next_value,
                batch["next", "done"],
                batch["next", "terminated"],
                torch.full_like(value, 2 * math.log(rho)),
                gamma=0.9,
                lmbda=0.8,
            )
            torch.testing.assert_close(out["advantage"][rows], adv.reshape(8, 1))
            torch.testing.assert_close(out["value_target"][rows], target.reshape(8, 1))
            torch.testing.assert_close(out["state_value"][rows], value.reshape(8, 1))
    # the on-policy batch gets plain GAE
    with torch.no_grad():
        value = critic(current.clone())["state_value"]
        next_value = critic(current["next"].clone())["state_value"]
    ref, _ = generalized_advantage_estimate(
        0.9,
        0.8,
        value,
        next_value,
        current["next", "reward"],
        current["next", "done"],
        current["next", "terminated"],
    )
    torch.testing.assert_close(out["advantage"][8:], ref.reshape(8, 1))


def test_gathered_batch_feeds_the_loss_with_on_policy_is_loss(loc_actor, linear_critic):
    actor = loc_actor(2)
    buffer = BatchReuseBuffer()
    buffer.add(_collected(actor, 1.05, seed=0))
    buffer.add(_collected(actor, 1.0, seed=1))
    batch = buffer.gather(actor, linear_critic)
    loss = DimensionWiseClipPPOLoss(actor, linear_critic, entropy_bonus=False)
    # J_IS counts only the on-policy samples, whose ratios are 1
    assert float(loss(batch)["J_IS"]) == 0.0
    expected_all = 0.5 * (2 * math.log(1.05)) ** 2 / 2
    assert float(loss(batch.exclude("on_policy"))["J_IS"]) == pytest.approx(expected_all, rel=1e-5)


def test_buffer_evicts_the_oldest_and_does_not_alias_the_collector_batch(loc_actor, linear_critic):
    actor = loc_actor(2)
    buffer = BatchReuseBuffer(capacity=2)
    batches = [_collected(actor, 1.0, seed=i) for i in range(3)]
    for batch in batches:
        buffer.add(batch)
    assert len(buffer) == 2
    batches[2][keys.OBSERVATION].zero_()  # the collector may reuse its storage
    out = buffer.gather(actor, linear_critic)
    assert out.batch_size == torch.Size([16])
    assert not (out[keys.OBSERVATION] == 0).all(-1).any()
    assert not torch.isin(out[keys.OBSERVATION], batches[0][keys.OBSERVATION]).any()
    assert (out["advantage"] != 123.0).all()


def test_buffer_validates_arguments_and_inputs(loc_actor, linear_critic):
    with pytest.raises(ValueError, match="capacity"):
        BatchReuseBuffer(capacity=0)
    with pytest.raises(ValueError, match="max_ratio_deviation"):
        BatchReuseBuffer(max_ratio_deviation=0.0)
    buffer = BatchReuseBuffer()
    with pytest.raises(RuntimeError, match="empty"):
        buffer.gather(loc_actor(2), linear_critic)
    with pytest.raises(KeyError, match=keys.LOG_PROB_DIMS):
        buffer.add(_collected(loc_actor(2), 1.0, seed=0).exclude(keys.LOG_PROB_DIMS))


def _gathered(kept_old: int, n: int = 40) -> TensorDict:
    """A flattened reuse batch: ``kept_old`` old batches of ``n`` samples, then the
    on-policy one (the layout :meth:`BatchReuseBuffer.gather` returns)."""
    on = torch.zeros((kept_old + 1) * n, dtype=torch.bool)
    on[-n:] = True
    return TensorDict({"on_policy": on, "idx": torch.arange(on.numel())}, [on.numel()])


@pytest.mark.parametrize("kept_old", [0, 1, 5])
def test_reuse_minibatch_has_a_fixed_on_policy_share_and_equal_old_shares(kept_old):
    from quadrl.objectives import ReuseSampler

    n, m = 40, 8
    sampler = ReuseSampler(_gathered(kept_old, n), m, generator=torch.Generator().manual_seed(0))
    assert sampler.minibatch_size == m * (1 + kept_old)
    counts = torch.zeros(kept_old + 1)
    for _ in range(300):
        mb = sampler.sample()
        assert mb.shape == (m * (1 + kept_old),)
        assert int(mb["on_policy"].sum()) == m  # exactly m on-policy samples, always
        counts += torch.bincount(mb["idx"] // n, minlength=kept_old + 1).float()
    # in expectation the same share from every kept old batch (DISC draws from the pool)
    if kept_old > 1:
        old = counts[:-1] / counts[:-1].sum()
        assert torch.allclose(old, torch.full_like(old, 1 / kept_old), atol=0.03)


def test_reuse_sampler_rejects_a_batch_without_on_policy_samples():
    from quadrl.objectives import ReuseSampler

    td = _gathered(2)
    td["on_policy"] = torch.zeros_like(td["on_policy"])
    with pytest.raises(ValueError, match="no on-policy"):
        ReuseSampler(td, 8)


def test_gather_writes_the_truncated_is_trace(loc_actor, linear_critic):
    from quadrl.objectives.loss import IS_TRACE

    actor = loc_actor(2)
    buffer = BatchReuseBuffer(capacity=4, max_ratio_deviation=0.1)
    for i, rho in enumerate([0.95, 1.05, 1.0]):  # per-dimension ratios; 2 dimensions
        buffer.add(_collected(actor, rho, seed=i))
    out = buffer.gather(actor, linear_critic)
    trace = out[IS_TRACE].squeeze(-1)
    # c = min(1, rho_1 rho_2): 0.95^2 for the first batch, 1 for the others
    torch.testing.assert_close(trace[:8], torch.full((8,), 0.95**2))
    torch.testing.assert_close(trace[8:], torch.ones(16))
