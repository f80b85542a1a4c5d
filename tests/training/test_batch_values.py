"""One critic pass for GAE's values (issue 8): ``quadrl.objectives.values.batch_values``
gives the values of TorchRL's two passes (root rows and next rows) bit for bit, and the
loop's advantages are GAE's own."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector

from quadrl import keys
from quadrl.envs.factory import collection_env
from quadrl.objectives.values import batch_values
from quadrl.training import loop
from quadrl.training.factory import build_learner
from quadrl.training.run import prepare

CASES = {
    "ppo": ["algo=ppo"],
    "disc-obs-norm-reuse": ["algo=ppo_dwc", "regime=disc"],
    "robust-privileged-critic": ["algo=ppo", "env=robust"],
}


def _batches(compose_cfg, tiny, overrides, n=2):
    typed, _, _ = prepare(compose_cfg(*tiny, *overrides))
    torch.manual_seed(typed.seed)
    learner = build_learner(typed, torch.device("cpu"))
    collector = Collector(
        collection_env(learner.env),
        loop.training_policy(learner.actor, typed.algo),
        frames_per_batch=typed.collector.frames_per_batch,
        total_frames=n * typed.collector.frames_per_batch,
        split_trajs=False,
        auto_register_policy_transforms=False,
        **loop.collector_options(),
    )
    batches = [b.clone() for b in collector]
    collector.shutdown()
    return learner, batches


@pytest.mark.parametrize("case", list(CASES))
def test_one_pass_gives_the_values_of_two_critic_passes_bit_for_bit(compose_cfg, tiny, case):
    learner, batches = _batches(compose_cfg, tiny, CASES[case])
    critic = learner.critic
    reset_steps = terminated = 0
    with torch.no_grad():
        for batch in batches:
            done = batch["next", "done"][:, :-1]
            reset_steps += int(done.sum())
            terminated += int(batch["next", "terminated"].sum())
            value, next_value = batch_values(batch, critic)
            assert torch.equal(value, critic(batch.clone()).get("state_value"))
            assert torch.equal(next_value, critic(batch["next"].clone()).get("state_value"))
            # and the loop's advantages are those of TorchRL's GAE with its own two passes
            ours, _ = loop.compute_advantages(batch.clone(), learner)
            ref = batch.clone()
            learner.advantage(ref)
            for key in ("advantage", "value_target", "state_value", ("next", "state_value")):
                assert torch.equal(ours[key], ref[key].reshape(ours[key].shape)), key
    # the shared rows were exercised across resets, crashes included
    assert reset_steps > 0 and terminated > 0
    if case == "robust-privileged-critic":
        assert keys.PRIVILEGED in critic.in_keys


class _SumCritic(torch.nn.Module):
    """V(s) = sum of the features: exact in float32 for small integers. Records the number
    of rows of each call."""

    def __init__(self):
        super().__init__()
        self.rows = []

    def forward(self, obs):
        self.rows.append(obs.reshape(-1, obs.shape[-1]).shape[0])
        return obs.sum(-1, keepdim=True)


def _critic():
    return TensorDictModule(_SumCritic(), in_keys=["observation"], out_keys=["state_value"])


def test_next_values_at_a_reset_and_at_the_end_come_from_the_next_rows():
    # 2 envs x 5 steps of a 1-feature observation: root obs[t] = 10 env + t, next = root + 1,
    # except that env 0 resets after step 2: its next row there is the pre-reset state (99)
    # and its root at step 3 is a fresh start (50), which next_obs[2] must not be taken from
    obs = torch.tensor([[0.0, 1, 2, 50, 51], [10, 11, 12, 13, 14]]).unsqueeze(-1)
    nxt = obs + 1
    nxt[0, 2] = 99.0
    done = torch.zeros(2, 5, 1, dtype=torch.bool)
    done[0, 2] = True
    batch = TensorDict(
        {"observation": obs, "next": {"observation": nxt, "done": done}}, batch_size=[2, 5]
    )
    critic = _critic()
    value, next_value = batch_values(batch, critic)
    assert torch.equal(value, obs)
    assert torch.equal(next_value, nxt)  # 99 after the reset, 52 / 15 at the end
    assert "state_value" not in batch.keys()  # noqa: SIM118 (nothing written into the batch)
    # one pass: the 10 root rows, the 3 next rows without a root twin, then padding
    assert len(critic.module.rows) == 1 and critic.module.rows[0] >= 13


def test_a_batch_whose_next_rows_do_not_follow_on_gets_the_critic_on_both():
    # not a collector's batch: next_obs[0, 1] is not obs[0, 2], and no done in between
    obs = torch.arange(8.0).reshape(2, 4, 1)
    nxt = obs + 1
    nxt[0, 1] = -5.0
    batch = TensorDict(
        {
            "observation": obs,
            "next": {"observation": nxt, "done": torch.zeros(2, 4, 1, dtype=torch.bool)},
        },
        batch_size=[2, 4],
    )
    critic = _critic()
    value, next_value = batch_values(batch, critic)
    assert torch.equal(value, obs) and torch.equal(next_value, nxt)
    assert critic.module.rows == [8, 8]


@pytest.mark.parametrize("shape", [(7,), (5, 1), (3, 2, 6)])
def test_one_pass_handles_any_leading_batch_shape(shape):
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(*shape, 6, generator=g)
    nxt = torch.cat([obs[..., 1:, :], torch.randn(*shape[:-1], 1, 6, generator=g)], -2)
    done = torch.rand(*shape, 1, generator=g) < 0.3
    nxt = torch.where(done, torch.randn(*shape, 6, generator=g), nxt)  # pre-reset states
    batch = TensorDict(
        {"observation": obs, "next": {"observation": nxt, "done": done}}, batch_size=shape
    )
    critic = TensorDictModule(
        torch.nn.Linear(6, 1), in_keys=["observation"], out_keys=["state_value"]
    )
    with torch.no_grad():
        value, next_value = batch_values(batch, critic)
        torch.testing.assert_close(value, critic(batch.clone())["state_value"])
        torch.testing.assert_close(next_value, critic(batch["next"].clone())["state_value"])


def test_a_batch_without_a_time_dimension_is_refused():
    batch = TensorDict({"observation": torch.zeros(6)}, batch_size=[])
    with pytest.raises(ValueError, match="time dimension"):
        batch_values(batch, _critic())
