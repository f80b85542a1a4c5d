"""DWC loss values on a hand-made batch, and the adaptive IS weight of Eq. (12)."""

from __future__ import annotations

import io
import math

import pytest
import torch

from quadrl.objectives import DimensionWiseClipPPOLoss
from quadrl.objectives.dwc import updated_alpha_is

# Hand derivation, eps = 0.2 (band [0.8, 1.2]), 3 samples, 2 dims:
#
#   t  A     rho_1  rho_2  f (sign-aware clip)   r = f_1 f_2   r A     joint rho
#   0  +1    1.5    0.9    (1.2, 0.9)            1.08          1.08    1.35
#   1  -2    0.5    1.5    (0.8, 1.5)            1.20         -2.40    0.75
#   2  +0.5  1.3    1.25   (1.2, 1.2)            1.44          0.72    1.625
#
# (A < 0 clips only rho_d < 0.8, so t=1's rho_2 = 1.5 stays unclipped.)
#   product, no self-normalisation: loss = -(1.08 - 2.40 + 0.72) / 3 = 0.2
#   product, self-normalised: mean r = 3.72 / 3 = 1.24, loss = 0.2 / 1.24 = 0.161290...
#   mean aggregation: r = (1.05, 1.15, 1.2), r A = (1.05, -2.3, 0.6),
#       loss = 0.65 / 3 = 0.216667 (no self-norm), / mean r (3.4 / 3) = 0.191176 (self-norm)
#   clipped dims: dim 1 at t = 0, 1, 2; dim 2 at t = 2 -> clip_fraction_dims = (1, 1/3),
#       clip_fraction = 2/3
#   zero gradient under DWC: only t=2 (all dims clipped) -> 1/3
#   zero gradient under joint PPO: t=0 (1.35 > 1.2, A > 0), t=1 (0.75 < 0.8, A < 0),
#       t=2 (1.625 > 1.2, A > 0) -> 1
#   J_IS = 0.5 * mean(ln(1.35)^2, ln(0.75)^2, ln(1.625)^2)
#        = 0.5 * (0.090063 + 0.082761 + 0.235718) / 3 = 0.068090
#   ESS = (1.35 + 0.75 + 1.625)^2 / (3 (1.35^2 + 0.75^2 + 1.625^2))
#       = 13.875625 / 15.076875 = 0.920325
#   kl_approx = -mean ln(joint rho) = -(0.300105 - 0.287682 + 0.485508) / 3 = -0.165977
RHO = torch.tensor([[1.5, 0.9], [0.5, 1.5], [1.3, 1.25]])
ADV = torch.tensor([[1.0], [-2.0], [0.5]])
JOINT = [1.35, 0.75, 1.625]
J_IS = 0.5 * sum(math.log(r) ** 2 for r in JOINT) / 3


def _loss(actor, **kwargs) -> DimensionWiseClipPPOLoss:
    kwargs.setdefault("clip_epsilon", 0.2)
    return DimensionWiseClipPPOLoss(actor, None, entropy_bonus=False, **kwargs)


@pytest.mark.parametrize(
    ("aggregation", "self_normalize", "expected"),
    [
        ("product", False, 0.2),
        ("product", True, 0.2 / 1.24),
        ("mean", False, 0.65 / 3),
        ("mean", True, 0.65 / 3.4),
    ],
)
def test_objective_matches_hand_values(
    loc_actor, batch_with_ratios, aggregation, self_normalize, expected
):
    actor = loc_actor(2)
    td = batch_with_ratios(actor, RHO.log(), ADV)
    out = _loss(actor, aggregation=aggregation, self_normalize=self_normalize)(td)
    torch.testing.assert_close(out["loss_objective"], torch.tensor(expected))


def test_diagnostics_and_is_loss_match_hand_values(loc_actor, batch_with_ratios):
    actor = loc_actor(2)
    td = batch_with_ratios(actor, RHO.log(), ADV)
    loss = _loss(actor, alpha_is_init=0.5)
    out = loss(td)
    torch.testing.assert_close(out["J_IS"], torch.tensor(J_IS))
    torch.testing.assert_close(out["J_IS"], torch.tensor(0.068090), atol=1e-6, rtol=0)
    torch.testing.assert_close(out["loss_is"], torch.tensor(0.5 * J_IS))
    torch.testing.assert_close(out["clip_fraction_dims"], torch.tensor([1.0, 1.0 / 3.0]))
    torch.testing.assert_close(out["clip_fraction"], torch.tensor(2.0 / 3.0))
    torch.testing.assert_close(out["zero_grad_fraction_dwc"], torch.tensor(1.0 / 3.0))
    torch.testing.assert_close(out["zero_grad_fraction_joint"], torch.tensor(1.0))
    torch.testing.assert_close(out["ess"], torch.tensor(13.875625 / 15.076875))
    torch.testing.assert_close(out["kl_approx"], torch.tensor(-0.165977), atol=1e-6, rtol=0)
    torch.testing.assert_close(out["alpha_is"], torch.tensor(0.5))
    for key in ("loss_objective", "loss_is"):
        assert out[key].requires_grad, key
    for key in ("J_IS", "clip_fraction_dims", "ess", "kl_approx", "alpha_is"):
        assert not out[key].requires_grad, key
    names = list(out.keys())  # TensorDict: `key in td` is not a key lookup
    assert sorted(k for k in names if k.startswith("loss_")) == [
        "loss_is",
        "loss_objective",
    ]


def test_is_loss_uses_only_on_policy_samples(loc_actor, batch_with_ratios):
    actor = loc_actor(2)
    td = batch_with_ratios(actor, RHO.log(), ADV)
    td.set("on_policy", torch.tensor([True, False, True]))
    out = _loss(actor)(td)
    expected = 0.5 * (math.log(1.35) ** 2 + math.log(1.625) ** 2) / 2  # t = 0 and 2 only
    torch.testing.assert_close(out["J_IS"], torch.tensor(expected))
    # the surrogate still uses every sample
    torch.testing.assert_close(out["loss_objective"], torch.tensor(0.2 / 1.24))


def test_is_loss_off_gives_no_loss_is(loc_actor, batch_with_ratios):
    actor = loc_actor(2)
    out = _loss(actor, is_loss=False)(batch_with_ratios(actor, RHO.log(), ADV))
    assert "loss_is" not in list(out.keys())
    torch.testing.assert_close(out["J_IS"], torch.tensor(J_IS))


def test_alpha_is_adapts_only_while_the_is_loss_is_on(loc_actor):
    # Eq. 12 doubles alpha above 2 J_target; without J_IS in the loss it must stay put
    actor = loc_actor(2)
    on, off = _loss(actor, alpha_is_init=1.0), _loss(actor, alpha_is_init=1.0, is_loss=False)
    assert on.update_alpha_is(0.01) == 2.0 and float(on.alpha_is) == 2.0
    assert off.update_alpha_is(0.01) == 1.0 and float(off.alpha_is) == 1.0


def test_alpha_is_doubles_halves_and_holds_per_eq_12():
    bounds = (2.0**-10, 64.0)
    # J_target = 0.001, k = 2: double above 0.002, halve below 0.0005, else keep
    assert updated_alpha_is(1.0, 0.0021, 0.001, 2.0, bounds) == 2.0
    assert updated_alpha_is(1.0, 0.0004, 0.001, 2.0, bounds) == 0.5
    assert updated_alpha_is(1.0, 0.001, 0.001, 2.0, bounds) == 1.0
    assert updated_alpha_is(1.0, 0.002, 0.001, 2.0, bounds) == 1.0  # strict inequality
    assert updated_alpha_is(1.0, 0.0016, 0.001, 2.0, bounds) == 1.0
    assert updated_alpha_is(1.0, 0.0016, 0.001, 1.5, bounds) == 2.0  # DISC's k = 1.5
    assert updated_alpha_is(64.0, 1.0, 0.001, 2.0, bounds) == 64.0
    assert updated_alpha_is(2.0**-10, 0.0, 0.001, 2.0, bounds) == 2.0**-10
    with pytest.raises(ValueError, match="mean_j_is"):
        updated_alpha_is(1.0, float("nan"), 0.001, 2.0, bounds)


def test_update_alpha_is_clamps_and_is_not_touched_by_forward(loc_actor, batch_with_ratios):
    actor = loc_actor(2)
    loss = _loss(actor)
    values = [loss.update_alpha_is(1.0) for _ in range(8)]
    assert values == [2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 64.0, 64.0]
    assert float(loss.alpha_is) == 64.0
    loss(batch_with_ratios(actor, RHO.log(), ADV))  # J_IS = 0.068 >> 2 * J_target
    assert float(loss.alpha_is) == 64.0
    values = [loss.update_alpha_is(0.0) for _ in range(17)]
    assert values[0] == 32.0
    assert values[-1] == 2.0**-10


def test_alpha_is_survives_state_dict_round_trip(loc_actor):
    loss = _loss(loc_actor(2))
    loss.update_alpha_is(0.0)
    loss.update_alpha_is(0.0)
    assert "alpha_is" in loss.state_dict()
    buffer = io.BytesIO()
    torch.save(loss.state_dict(), buffer)
    buffer.seek(0)
    restored = _loss(loc_actor(2))
    assert float(restored.alpha_is) == 1.0
    restored.load_state_dict(torch.load(buffer))
    assert float(restored.alpha_is) == 0.25
    assert restored.update_alpha_is(1.0) == 0.5


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"clip_epsilon": 0.0}, ValueError, "clip_epsilon"),
        ({"clip_epsilon": 1.0}, ValueError, "clip_epsilon"),
        ({"clip_epsilon": -0.1}, ValueError, "clip_epsilon"),
        ({"clip_epsilon": (0.1, 0.2)}, TypeError, "clip_epsilon"),
        ({"aggregation": "sum"}, ValueError, "aggregation"),
        ({"is_factor": 1.0}, ValueError, "is_factor"),
        ({"is_target": 0.0}, ValueError, "is_target"),
        ({"alpha_is_bounds": (0.0, 64.0)}, ValueError, "alpha_is_bounds"),
        ({"alpha_is_bounds": (2.0, 1.0)}, ValueError, "alpha_is_bounds"),
        ({"alpha_is_init": 100.0}, ValueError, "alpha_is_init"),
        ({"reduction": "sum"}, ValueError, "reduction"),
        ({"delay_actor": True}, NotImplementedError, "delay_actor"),
        ({"entropy_coef": 0.01}, TypeError, "entropy_coeff"),
    ],
)
def test_bad_arguments_raise(loc_actor, kwargs, error, match):
    with pytest.raises(error, match=match):
        _loss(loc_actor(2), **kwargs)


def test_is_weighted_advantage_normalisation_on_a_hand_made_batch():
    from quadrl.objectives.dwc import is_weighted_normalize

    # A = (1, 2, 3, 6), c = min(1, rho) = (1, 0.5, 1, 0.25)
    # c A = (1, 1, 3, 1.5): mean 1.625; mean c = 0.6875; centre = 1.625 / 0.6875 = 2.363636
    # std(c A) (population) = sqrt(mean((1, 1, 3, 1.5)^2) - 1.625^2) = sqrt(3.3125 - 2.640625)
    #                       = 0.819680
    adv = torch.tensor([[1.0], [2.0], [3.0], [6.0]])
    trace = torch.tensor([[1.0], [0.5], [1.0], [0.25]])
    out = is_weighted_normalize(adv, trace)
    centre, std = 1.625 / 0.6875, math.sqrt(3.3125 - 1.625**2)
    torch.testing.assert_close(out, (adv - centre) / (std + 1e-8))
    # every c = 1: plain standardisation (population std)
    ones = is_weighted_normalize(adv, torch.ones_like(adv))
    torch.testing.assert_close(ones, (adv - adv.mean()) / (adv.std(correction=0) + 1e-8))
