"""The lean update path gives TorchRL's numbers exactly: losses, gradients, collected data."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import set_interaction_type
from torchrl.data import Bounded
from torchrl.envs.utils import ExplorationType
from torchrl.objectives import ClipPPOLoss

from quadrl import keys
from quadrl.models import PerDimensionLogProb, build_actor, build_critic, collection_policy
from quadrl.objectives import DimensionWiseClipPPOLoss
from quadrl.objectives.lean import LeanClipPPOLoss

SPEC = Bounded(low=torch.zeros(4), high=torch.ones(4), shape=(4,))


def _batch(actor, n: int = 512, seed: int = 0) -> TensorDict:
    gen = torch.Generator().manual_seed(seed)
    td = TensorDict(
        {
            keys.OBSERVATION: torch.randn(n, 6, generator=gen),
            "advantage": torch.randn(n, 1, generator=gen),
            "value_target": torch.randn(n, 1, generator=gen),
            "state_value": torch.randn(n, 1, generator=gen),
        },
        batch_size=[n],
    )
    with torch.no_grad(), set_interaction_type(ExplorationType.RANDOM):
        td = collection_policy(actor)(td)
    with torch.no_grad():  # the policy moves away from the behaviour policy: clips bind
        for p in actor.parameters():
            p.add_(0.02 * torch.randn(p.shape, generator=gen))
    return td


def _losses_and_grads(loss_module, td, lean: bool):
    loss_module.lean = lean
    loss_module.__dict__.pop("_lean_head_cache", None)
    loss_module.__dict__.pop("_lean_critic_cache", None)
    out = loss_module(td.clone())
    total = sum(v for k, v in out.items() if k.startswith("loss_"))
    params = list(loss_module.parameters())
    grads = torch.autograd.grad(total, params)
    return out, grads


@pytest.mark.parametrize(
    "kind, options",
    [
        ("clip", {}),
        ("clip", {"normalize_advantage": True, "clip_value": 0.2}),
        ("dwc", {}),
        ("dwc", {"normalize_advantage": True, "clip_value": 0.2, "aggregation": "mean"}),
    ],
)
def test_lean_loss_equals_torchrl_path_exactly(kind, options):
    torch.manual_seed(0)
    actor, critic = build_actor(SPEC), build_critic()
    td = _batch(actor)
    common = {"clip_epsilon": 0.2, "entropy_coeff": 0.01, "critic_coeff": 0.5}
    common["loss_critic_type"] = "l2"
    cls = LeanClipPPOLoss if kind == "clip" else DimensionWiseClipPPOLoss
    loss_module = cls(actor, critic, **common, **options)
    assert loss_module._lean_head() is not None and loss_module._lean_value_net() is not None
    stock, stock_grads = _losses_and_grads(loss_module, td, lean=False)
    lean, lean_grads = _losses_and_grads(loss_module, td, lean=True)
    assert 0.05 < float(lean["clip_fraction"]) < 0.95  # the clipped branches are exercised
    assert list(stock.keys()) == list(lean.keys())  # same keys, same order (the log's columns)
    for k in stock.keys():  # noqa: SIM118 (iterating a TensorDict walks its batch dim)
        assert torch.equal(stock[k], lean[k]), k
    for g_stock, g_lean in zip(stock_grads, lean_grads, strict=True):
        assert torch.equal(g_stock, g_lean)
    if kind == "clip":  # and the stock path is TorchRL's own ClipPPOLoss
        ref = ClipPPOLoss(actor, critic, **common, **options)(td.clone())
        for k in ref.keys():  # noqa: SIM118
            assert torch.equal(ref[k], lean[k]), k


@pytest.mark.parametrize("entropy_coeff", [0.01, 0.0])
def test_lean_forward_is_taken_and_matches_torchrl_forward(monkeypatch, entropy_coeff):
    """ClipPPOLossWithDiagnostics (the training loss) runs its own lean forward, and every
    output, the binding-clip fraction included, is what TorchRL's forward gives."""
    from quadrl.objectives.ppo import ClipPPOLossWithDiagnostics

    torch.manual_seed(0)
    actor, critic = build_actor(SPEC), build_critic()
    td = _batch(actor)
    loss_module = ClipPPOLossWithDiagnostics(
        actor,
        critic,
        clip_epsilon=0.2,
        entropy_bonus=entropy_coeff > 0,
        entropy_coeff=entropy_coeff,
        critic_coeff=0.5,
        loss_critic_type="l2",
        normalize_advantage=True,
    )
    calls = []
    lean_forward = type(loss_module)._lean_forward
    monkeypatch.setattr(
        type(loss_module),
        "_lean_forward",
        lambda self, t: calls.append(1) or lean_forward(self, t),
    )
    lean, lean_grads = _losses_and_grads(loss_module, td, lean=True)
    assert calls == [1]
    stock, stock_grads = _losses_and_grads(loss_module, td, lean=False)
    assert calls == [1]  # lean=False: TorchRL's forward
    assert list(stock.keys()) == list(lean.keys())
    assert ("loss_entropy" in lean.keys()) == (entropy_coeff > 0)  # noqa: SIM118
    assert 0.0 < float(lean["zero_grad_fraction_joint"]) < float(lean["clip_fraction"])
    for k in stock.keys():  # noqa: SIM118
        assert torch.equal(stock[k], lean[k]), k
    for g_stock, g_lean in zip(stock_grads, lean_grads, strict=True):
        assert torch.equal(g_stock, g_lean)


def test_lean_path_falls_back_for_other_networks():
    torch.manual_seed(0)
    actor, critic = build_actor(SPEC), build_critic()
    critic.in_keys = ["other_observation"]  # not the plain observation critic
    loss_module = LeanClipPPOLoss(actor, critic, delay_actor=True)
    assert loss_module._lean_head() is None and loss_module._lean_value_net() is None


def test_collection_policy_matches_actor_plus_second_normal():
    torch.manual_seed(0)
    actor = build_actor(SPEC)
    obs = torch.randn(1000, 6)
    from tensordict.nn import TensorDictModule, TensorDictSequential

    reference = TensorDictSequential(
        actor,
        TensorDictModule(
            PerDimensionLogProb(), [keys.LOC, keys.SCALE, "action"], [keys.LOG_PROB_DIMS]
        ),
    )
    lean = collection_policy(actor)
    assert isinstance(lean, TensorDictModule) and not isinstance(lean, TensorDictSequential)
    outs = []
    for policy in (reference, lean):
        torch.manual_seed(7)
        with torch.no_grad(), set_interaction_type(ExplorationType.RANDOM):
            outs.append(policy(TensorDict({keys.OBSERVATION: obs}, [1000])))
    ref, new = outs
    for k in (keys.LOC, keys.SCALE, "action", "action_log_prob", keys.LOG_PROB_DIMS):
        assert torch.equal(ref[k], new[k]), k
    assert not torch.equal(new["action"], new[keys.LOC])  # it samples
    with torch.no_grad(), set_interaction_type(ExplorationType.DETERMINISTIC):
        det = lean(TensorDict({keys.OBSERVATION: obs}, [1000]))
    assert torch.equal(det["action"], det[keys.LOC])


def test_collection_policy_without_per_dimension_log_probs():
    """``per_dimension=False`` (plain PPO's collection): the same action and joint
    log-density from the same RNG draw, and no ``"action_log_prob_dims"``."""
    torch.manual_seed(0)
    actor = build_actor(SPEC)
    td = TensorDict({keys.OBSERVATION: torch.randn(300, 6)}, batch_size=[300])
    outs = []
    for per_dimension in (True, False):
        torch.manual_seed(1)
        policy = collection_policy(actor, distribution_keys=False, per_dimension=per_dimension)
        with torch.no_grad(), set_interaction_type(ExplorationType.RANDOM):
            outs.append(policy(td.clone()))
    full, joint = outs
    assert keys.LOG_PROB_DIMS in full.keys() and keys.LOG_PROB_DIMS not in joint.keys()  # noqa: SIM118
    assert torch.equal(full["action"], joint["action"])
    assert torch.equal(full["action_log_prob"], joint["action_log_prob"])
    with pytest.raises(ValueError, match="per_dimension=False needs distribution_keys=False"):
        collection_policy(actor, per_dimension=False)


@pytest.mark.parametrize("kind", ["clip", "dwc"])
def test_contiguous_scale_gives_the_expanded_scale_numbers(kind, monkeypatch):
    """``GaussianHead`` hands out a contiguous ``scale``: on the CPU, ``log`` and ``pow`` of
    the ``(B, D)`` view of a ``(D,)`` tensor run row by row (a ``B``-fold inner loop of
    ``D`` elements, 40x slower at B = 8192), which were 7 % of an update. The losses and
    every gradient are those of the expanded view bit for bit (the copy's backward passes
    the same accumulated gradient on), which this test checks against the old head."""
    from quadrl.models import GaussianHead

    torch.manual_seed(0)
    actor, critic = build_actor(SPEC), build_critic()
    td = _batch(actor, n=2048)
    common = {"clip_epsilon": 0.2, "entropy_coeff": 0.01, "critic_coeff": 0.5}
    cls = LeanClipPPOLoss if kind == "clip" else DimensionWiseClipPPOLoss
    loss_module = cls(actor, critic, **common, normalize_advantage=True)
    head = loss_module._lean_head()
    assert head is not None
    loc, scale = head(td[keys.OBSERVATION])
    assert scale.is_contiguous() and scale.shape == loc.shape
    new, new_grads = _losses_and_grads(loss_module, td, lean=True)

    def expanded(self, obs):
        out = self.nets[0](obs)
        loc = self.center + self.half_width * out
        return loc, (self.half_width * self.log_std.exp()).expand_as(loc)

    monkeypatch.setattr(GaussianHead, "forward", expanded)
    assert head(td[keys.OBSERVATION])[1].stride()[0] == 0  # the old view
    old, old_grads = _losses_and_grads(loss_module, td, lean=True)
    for k in old.keys():  # noqa: SIM118
        assert torch.equal(old[k], new[k]), k
    for g_old, g_new in zip(old_grads, new_grads, strict=True):
        assert torch.equal(g_old.view(torch.int32), g_new.view(torch.int32))


@pytest.mark.parametrize("kind", ["clip", "dwc"])
def test_plain_and_functional_losses_give_the_same_losses_and_gradients(kind):
    # make_loss builds the losses with functional=False (no parameter swap per call)
    torch.manual_seed(0)
    actor, critic = build_actor(SPEC), build_critic()
    td = _batch(actor)
    common = {"clip_epsilon": 0.2, "entropy_coeff": 0.01, "critic_coeff": 0.5}
    cls = LeanClipPPOLoss if kind == "clip" else DimensionWiseClipPPOLoss
    functional = cls(actor, critic, **common)
    plain = cls(actor, critic, functional=False, **common)
    assert functional.functional and not plain.functional
    a, a_grads = _losses_and_grads(functional, td, lean=True)
    b, b_grads = _losses_and_grads(plain, td, lean=True)
    for k in a.keys():  # noqa: SIM118
        assert torch.equal(a[k], b[k]), k
    assert len(a_grads) == len(b_grads)
    for g_a, g_b in zip(a_grads, b_grads, strict=True):
        assert torch.equal(g_a, g_b)


@pytest.mark.parametrize("kind", ["clip", "dwc"])
def test_a_loss_loads_the_state_dict_of_either_layout(kind):
    cls = LeanClipPPOLoss if kind == "clip" else DimensionWiseClipPPOLoss

    def loss(functional: bool, seed: int):
        torch.manual_seed(seed)
        return cls(build_actor(SPEC), build_critic(), clip_epsilon=0.2, functional=functional)

    for src_functional in (True, False):
        src, dst = loss(src_functional, 1), loss(not src_functional, 2)
        state = src.state_dict()
        prefix = "actor_network_params." if src_functional else "actor_network."
        assert any(k.startswith(prefix) for k in state)
        pairs = list(zip(src.parameters(), dst.parameters(), strict=True))
        assert not all(torch.equal(p, q) for p, q in pairs)
        dst.load_state_dict(state)
        for p, q in pairs:
            assert torch.equal(p, q)
        state["actor_network.not_a_key"] = torch.zeros(1)  # anything else is still refused
        with pytest.raises(RuntimeError, match="not_a_key"):
            dst.load_state_dict(state)
