"""DWC against stock ClipPPOLoss, per-dimension gradients, and use of the stored log-probs."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from quadrl import keys
from quadrl.models import build_actor, build_critic, collection_policy
from quadrl.objectives import BatchReuseBuffer, DimensionWiseClipPPOLoss


def _collected_batch(actor, n: int, obs_dim: int, seed: int) -> TensorDict:
    """A batch collected by ``collection_policy(actor)`` with random advantages/targets."""
    gen = torch.Generator().manual_seed(seed)
    td = TensorDict(
        {
            keys.OBSERVATION: torch.randn(n, obs_dim, generator=gen),
            "advantage": torch.randn(n, 1, generator=gen),
            "value_target": torch.randn(n, 1, generator=gen),
        },
        batch_size=[n],
    )
    with torch.no_grad():
        return collection_policy(actor)(td)


def _perturb(module: torch.nn.Module, scale: float, seed: int) -> None:
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            p.add_(scale * torch.randn(p.shape, generator=gen))


def _grads(loss: torch.Tensor, module: torch.nn.Module) -> list[torch.Tensor]:
    params = [p for p in module.parameters() if p.requires_grad]
    grads = torch.autograd.grad(loss, params, allow_unused=True)
    return [torch.zeros_like(p) if g is None else g for p, g in zip(params, grads, strict=True)]


def test_one_dimension_equals_clip_ppo_loss():
    torch.manual_seed(0)
    spec = Bounded(low=-torch.ones(1), high=torch.ones(1), shape=(1,))
    actor, critic = build_actor(spec), build_critic()
    td = _collected_batch(actor, 256, 6, seed=1)
    _perturb(actor, 0.3, seed=2)  # the policy moves away from the behaviour policy
    common = {"clip_epsilon": 0.2, "entropy_coeff": 0.01, "critic_coeff": 0.5}
    dwc = DimensionWiseClipPPOLoss(actor, critic, self_normalize=False, is_loss=False, **common)
    ppo = ClipPPOLoss(actor, critic, **common)
    out_dwc, out_ppo = dwc(td.clone()), ppo(td.clone())

    # the batch exercises clipping on both sides and both advantage signs
    assert 0.1 < float(out_dwc["zero_grad_fraction_dwc"]) < 0.9
    assert (td["advantage"] > 0).any() and (td["advantage"] < 0).any()
    for key in ("loss_objective", "loss_critic", "loss_entropy", "entropy", "kl_approx"):
        torch.testing.assert_close(out_dwc[key], out_ppo[key], msg=key)
    torch.testing.assert_close(out_dwc["ess"], out_ppo["ESS"])
    torch.testing.assert_close(
        out_dwc["zero_grad_fraction_dwc"], out_dwc["zero_grad_fraction_joint"]
    )
    for g_dwc, g_ppo in zip(
        _grads(out_dwc["loss_objective"], actor),
        _grads(out_ppo["loss_objective"], actor),
        strict=True,
    ):
        torch.testing.assert_close(g_dwc, g_ppo)


def test_mean_aggregation_equals_clip_ppo_loss_with_per_dimension_normal(
    loc_actor, batch_with_ratios
):
    # stock ClipPPOLoss with a per-dimension log-prob (*B, D) averages per-dimension PPO
    # terms (STACK-NOTES): the "mean" ablation must reproduce it
    actor = loc_actor(4, plain_normal=True)
    gen = torch.Generator().manual_seed(3)
    log_rho = 0.4 * torch.randn(64, 4, generator=gen)
    td = batch_with_ratios(actor, log_rho, torch.randn(64, 1, generator=gen))
    td.set("action_log_prob", td[keys.LOG_PROB_DIMS])  # what a plain Normal actor stores
    kwargs = {"clip_epsilon": 0.2, "entropy_bonus": False}
    dwc = DimensionWiseClipPPOLoss(
        actor, None, aggregation="mean", self_normalize=False, is_loss=False, **kwargs
    )
    ppo = ClipPPOLoss(actor, None, **kwargs)
    out_dwc, out_ppo = dwc(td.clone()), ppo(td.clone())
    torch.testing.assert_close(out_dwc["loss_objective"], out_ppo["loss_objective"])
    g_dwc = _grads(out_dwc["loss_objective"], actor)[0]
    g_ppo = _grads(out_ppo["loss_objective"], actor)[0]
    torch.testing.assert_close(g_dwc, g_ppo)
    # ... and it differs from the DISC product form
    prod = DimensionWiseClipPPOLoss(actor, None, self_normalize=False, is_loss=False, **kwargs)
    assert not torch.allclose(prod(td.clone())["loss_objective"], out_dwc["loss_objective"])


@pytest.mark.parametrize(
    ("rho_1", "adv"),
    [(1.5, 1.0), (0.5, -1.0)],  # optimistic side: above the band for A > 0, below for A < 0
)
@pytest.mark.parametrize("self_normalize", [True, False])
def test_clipped_dimension_alone_loses_its_gradient(
    loc_actor, batch_with_ratios, rho_1, adv, self_normalize
):
    actor = loc_actor(2)
    action = torch.tensor([[0.3, -0.2]])
    td = batch_with_ratios(
        actor, torch.tensor([[math.log(rho_1), 0.0]]), torch.tensor([[adv]]), action=action
    )
    dwc = DimensionWiseClipPPOLoss(
        actor,
        None,
        clip_epsilon=0.2,
        entropy_bonus=False,
        is_loss=False,
        self_normalize=self_normalize,
    )
    ppo = ClipPPOLoss(actor, None, clip_epsilon=0.2, entropy_bonus=False)
    (grad_dwc,) = _grads(dwc(td.clone())["loss_objective"], actor)
    (grad_ppo,) = _grads(ppo(td.clone())["loss_objective"], actor)

    # loss = -f_1 * rho_2 * A / c with f_1 the constant bound, rho_2 = 1 and
    # d log rho_2 / d loc_2 = (a_2 - loc_2) / scale^2 = -0.2; c = r (self-normalised) or 1
    bound = 1.2 if adv > 0 else 0.8
    expected_2 = -adv * -0.2 * (1.0 if self_normalize else bound)
    assert grad_dwc[0] == 0.0
    torch.testing.assert_close(grad_dwc[1], torch.tensor(expected_2))
    # the joint ratio (1.5 or 0.5) is clipped: PPO drops the whole sample
    torch.testing.assert_close(grad_ppo, torch.zeros(2))


def test_behaviour_log_probs_are_read_from_the_stored_key(loc_actor, batch_with_ratios):
    actor = loc_actor(2)
    action = torch.tensor([[0.5, -1.0], [1.5, 0.25]])
    td = batch_with_ratios(actor, torch.zeros(2, 2), torch.ones(2, 1), action=action)
    loss = DimensionWiseClipPPOLoss(actor, None, entropy_bonus=False)
    out = loss(td.clone())
    assert float(out["J_IS"]) == 0.0 and float(out["kl_approx"]) == 0.0

    new_loc = torch.tensor([0.5, -0.25])
    with torch.no_grad():
        actor.module[0].module.loc.copy_(new_loc)
    # behaviour loc 0, current loc m, unit scale: log rho_d = a_d m_d - m_d^2 / 2
    log_rho = (action * new_loc - 0.5 * new_loc**2).sum(-1)
    out = loss(td.clone())
    torch.testing.assert_close(out["J_IS"], 0.5 * log_rho.square().mean())
    torch.testing.assert_close(out["kl_approx"], -log_rho.mean())

    # the joint "action_log_prob" is not what the loss uses
    corrupted = td.clone()
    corrupted.set("action_log_prob", torch.full((2,), 100.0))
    torch.testing.assert_close(loss(corrupted)["J_IS"], out["J_IS"])
    with pytest.raises(KeyError, match=keys.LOG_PROB_DIMS):
        loss(td.exclude(keys.LOG_PROB_DIMS))
    with pytest.raises(RuntimeError, match="require grad"):
        leaf = td[keys.LOG_PROB_DIMS].clone().requires_grad_()
        loss(td.clone().set(keys.LOG_PROB_DIMS, leaf))

    renamed = td.rename_key_(keys.LOG_PROB_DIMS, "behaviour_lp")
    loss.set_keys(sample_log_prob_dims="behaviour_lp")
    torch.testing.assert_close(loss(renamed)["J_IS"], out["J_IS"])
    assert "behaviour_lp" in loss.in_keys


def test_missing_advantage_is_computed_by_the_value_estimator(loc_actor, batch_with_ratios):
    actor = loc_actor(2)
    critic = build_critic(obs_dim=3)
    td = batch_with_ratios(actor, 0.1 * torch.ones(5, 2)).unsqueeze(0)  # (1, T=5)
    loss = DimensionWiseClipPPOLoss(actor, critic, entropy_bonus=False)
    loss.make_value_estimator(gamma=0.9, lmbda=0.8)
    out = loss(td.clone())
    with_gae = GAE(gamma=0.9, lmbda=0.8, value_network=critic)(td.clone())
    out_ref = loss(with_gae)
    for key in ("loss_objective", "loss_critic", "J_IS"):
        torch.testing.assert_close(out[key], out_ref[key], msg=key)


def test_collection_policy_batch_and_gradients_flow_to_all_losses():
    torch.manual_seed(0)
    spec = Bounded(low=-torch.ones(4), high=torch.ones(4), shape=(4,))
    actor, critic = build_actor(spec), build_critic()
    td = _collected_batch(actor, 32, 6, seed=5)
    _perturb(actor, 0.05, seed=6)
    loss = DimensionWiseClipPPOLoss(actor, critic, clip_epsilon=0.2)
    out = loss(td)
    assert out["clip_fraction_dims"].shape == (4,)
    assert set(loss.out_keys) <= set(out.keys())
    total = sum(v for k, v in out.items() if k.startswith("loss_"))
    total.backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in actor.parameters())
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in critic.parameters())


@pytest.mark.gpu
def test_loss_and_buffer_run_on_cuda(cuda_device, loc_actor, linear_critic, batch_with_ratios):
    actor = loc_actor(2)
    td = batch_with_ratios(actor, 0.2 * torch.ones(4, 2), torch.ones(4, 1))
    expected = DimensionWiseClipPPOLoss(actor, linear_critic)(td.clone())
    actor, critic = actor.to(cuda_device), linear_critic.to(cuda_device)
    loss = DimensionWiseClipPPOLoss(actor, critic)
    out = loss(td.to(cuda_device))
    assert loss.alpha_is.device.type == "cuda"
    for key in ("loss_objective", "loss_critic", "loss_is", "clip_fraction_dims", "ess"):
        torch.testing.assert_close(out[key].cpu(), expected[key], msg=key)
    assert loss.update_alpha_is(float(out["J_IS"])) == 2.0
    buffer = BatchReuseBuffer()
    buffer.add(td.unsqueeze(0).to(cuda_device))
    assert buffer.gather(actor, critic)["advantage"].device.type == "cuda"
