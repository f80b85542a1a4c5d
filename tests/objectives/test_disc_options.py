"""DISC-faithful loss options: PPO2's clipped value loss through the config, the IS-weighted
advantage normalisation inside the DWC loss, and PPO's binding clip fraction."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict
from torch import nn
from torchrl.modules import ValueOperator

from quadrl import keys
from quadrl.config import AlgoConfig, DwcConfig
from quadrl.objectives.loss import IS_TRACE
from quadrl.training.factory import make_loss


class ConstCritic(nn.Module):
    """``V(s) = value`` for every state."""

    def __init__(self, value: float) -> None:
        super().__init__()
        self.value = nn.Parameter(torch.tensor([value]))

    def forward(self, obs):
        return self.value.expand(*obs.shape[:-1], 1)


def test_clipped_value_loss_against_a_hand_value(loc_actor, batch_with_ratios):
    # V_new = 2.0 everywhere; two samples with V_old = 1.5 and 1.9, target R = 3.0 and 1.0,
    # radius 0.4 (DISC's eps), critic_coeff 0.25 (DISC: 0.5 * vf_coef 0.5).
    # sample 1: unclipped (2 - 3)^2 = 1; clipped V = 1.5 + 0.4 = 1.9 -> (1.9 - 3)^2 = 1.21
    #           max = 1.21
    # sample 2: unclipped (2 - 1)^2 = 1; clipped V = 1.9 + 0.1 = 2.0 -> 1; max = 1
    # loss_critic = 0.25 * mean(1.21, 1) = 0.25 * 1.105 = 0.27625
    actor = loc_actor(2)
    critic = ValueOperator(ConstCritic(2.0), in_keys=[keys.OBSERVATION])
    for loss_name in ("clip", "dwc"):
        algo = AlgoConfig(loss=loss_name, critic_coeff=0.25, clip_value=0.4, entropy_coeff=0.0)
        loss = make_loss(algo, actor, critic)
        td = batch_with_ratios(actor, torch.zeros(2, 2), advantage=torch.ones(2, 1))
        td["state_value"] = torch.tensor([[1.5], [1.9]])
        td["value_target"] = torch.tensor([[3.0], [1.0]])
        out = loss(td)
        assert math.isclose(float(out["loss_critic"].detach()), 0.27625, rel_tol=1e-5), loss_name
        assert math.isclose(float(out["value_clip_fraction"]), 0.5), loss_name
        # without clipping: 0.25 * mean(1, 1)
        plain = make_loss(AlgoConfig(loss=loss_name, critic_coeff=0.25), actor, critic)
        assert math.isclose(float(plain(td)["loss_critic"].detach()), 0.25, rel_tol=1e-5)


def test_dwc_loss_normalises_advantages_with_is_weights_when_the_trace_is_there(
    loc_actor, linear_critic, batch_with_ratios
):
    # All ratios 1 (no clip binds), self-normalised objective = mean(A_norm) exactly, so the
    # objective reveals which centring was used. A = (1, 2, 3, 6), c = (1, 0.5, 1, 0.25):
    # IS-weighted centre 2.363636 (see test_dwc_values), plain mean 3.
    actor = loc_actor(2)
    algo = AlgoConfig(loss="dwc", entropy_coeff=0.0, dwc=DwcConfig(is_loss=False))
    loss = make_loss(algo, actor, linear_critic)
    adv = torch.tensor([[1.0], [2.0], [3.0], [6.0]])
    td = batch_with_ratios(actor, torch.zeros(4, 2), advantage=adv)
    plain = float(loss(td)["loss_objective"].detach())
    assert abs(plain) < 1e-6  # standardised advantages have mean 0
    td[IS_TRACE] = torch.tensor([[1.0], [0.5], [1.0], [0.25]])
    weighted = float(loss(td)["loss_objective"].detach())
    std = math.sqrt(3.3125 - 1.625**2)
    want = -(3.0 - 1.625 / 0.6875) / (std + 1e-8)
    assert math.isclose(weighted, want, rel_tol=1e-5)


def test_ppo_reports_the_fraction_of_samples_the_joint_clip_zeroes(
    loc_actor, linear_critic, batch_with_ratios
):
    # 4 samples, joint log-ratios (0.3, 0.3, -0.3, 0.0) with eps 0.2 (log 1.2 = 0.182,
    # log 0.8 = -0.223). Advantages (+, -, -, +) (already normalised: normalize off):
    # sample 1 A>0, rho>1+eps: zeroed; sample 2 A<0, rho>1: not; sample 3 A<0, rho<1-eps:
    # zeroed; sample 4 rho = 1: not. Binding 2/4; TorchRL's clip_fraction (either side) 3/4.
    actor = loc_actor(2)
    log_rho = torch.tensor([[0.15, 0.15], [0.15, 0.15], [-0.15, -0.15], [0.0, 0.0]])
    adv = torch.tensor([[1.0], [-1.0], [-1.0], [1.0]])
    algo = AlgoConfig(loss="clip", normalize_advantage=False, entropy_coeff=0.0)
    out = make_loss(algo, actor, linear_critic)(batch_with_ratios(actor, log_rho, advantage=adv))
    assert math.isclose(float(out["zero_grad_fraction_joint"]), 0.5)
    assert math.isclose(float(out["clip_fraction"]), 0.75)
    assert isinstance(out, TensorDict)
