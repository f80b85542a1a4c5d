"""StabilityAugmentationTransform: Eqs. (14)-(17) as an action transform.

``k(s)`` is computed here by hand from Eq. (16) (sign convention of docs/deviations.md, row 7)
and Eq. (17), independently of ``quadrl.controllers.laws``.
"""

from __future__ import annotations

import math
import re

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import TransformedEnv, check_env_specs

from quadrl import keys
from quadrl.controllers import PDController, PDGains
from quadrl.dynamics import QuadrotorParams
from quadrl.envs import QuadrotorAttitudeEnv
from quadrl.transforms import StabilityAugmentationTransform

TABLE3 = {
    "param_i": ((-2.0, -2.0, -3.0), (0.0, 0.0, 0.0)),
    "param_ii": ((-2.0, -2.0, -3.0), (-0.2, -0.2, -0.3)),
    "param_iii": ((-2.0, -2.0, -3.0), (-0.25, -0.25, -0.35)),
}


def k_hand(error: torch.Tensor, rates: torch.Tensor, preset: str, lift) -> torch.Tensor:
    """Eqs. (16)-(17): ``(*B, 4)`` unclipped throttles; ``lift`` broadcasts against ``*B``."""
    k_p, k_d = (torch.tensor(v, dtype=error.dtype) for v in TABLE3[preset])
    tau = k_p * error + k_d * rates  # Eq. 16, stabilising sign
    t_phi, t_theta, t_psi = tau.unbind(-1)
    return torch.stack(
        [
            (lift + t_psi - 2 * t_theta) / 4,
            (lift - t_psi - 2 * t_phi) / 4,
            (lift + t_psi + 2 * t_theta) / 4,
            (lift - t_psi + 2 * t_phi) / 4,
        ],
        dim=-1,
    )  # Eq. 17


def sas_env(n: int = 16, preset: str = "param_iii", **env_kwargs) -> TransformedEnv:
    defaults = {"seed": 0, "init_rate_range_deg": 60.0}
    base = QuadrotorAttitudeEnv(n, **{**defaults, **env_kwargs})
    return TransformedEnv(base, StabilityAugmentationTransform(preset))


class RecordingPolicy:
    """Random residuals from its own generator, remembered step by step."""

    def __init__(self, n: int, scale: float = 0.5, seed: int = 0) -> None:
        self.g = torch.Generator().manual_seed(seed)
        self.n, self.scale, self.sent = n, scale, []

    def __call__(self, td):
        a = (torch.rand(self.n, 4, generator=self.g) * 2 - 1) * self.scale
        self.sent.append(a.clone())
        return td.set("action", a)


# ---------------------------------------------------------------- specs
@pytest.mark.parametrize("num_envs", [1, 1024])
def test_check_env_specs_sas(num_envs):
    check_env_specs(sas_env(num_envs), seed=0)


@pytest.mark.parametrize("limit", [0.5, 0.2])
def test_agent_action_spec_is_the_residual_range(limit):
    base = QuadrotorAttitudeEnv(8)
    env = TransformedEnv(base, StabilityAugmentationTransform("param_iii", residual_limit=limit))
    spec = env.action_spec
    assert spec.shape == (8, 4)
    assert torch.equal(spec.space.low, torch.full((8, 4), -limit))
    assert torch.equal(spec.space.high, torch.full((8, 4), limit))
    # the base env keeps the throttle range
    assert torch.equal(base.action_spec.space.low, torch.zeros(8, 4))
    assert torch.equal(base.action_spec.space.high, torch.ones(8, 4))
    samples = env.rollout(20, break_when_any_done=False)["action"]
    assert samples.abs().max() <= limit and samples.abs().max() > 0.5 * limit


# ---------------------------------------------------------------- Eq. (14) in a rollout
@pytest.mark.parametrize("preset", sorted(TABLE3))
def test_collected_action_is_the_residual_and_applied_is_clipped_sum(preset):
    n, steps = 16, 30
    env = sas_env(n, preset, desired_attitude_range_deg=10.0)
    policy = RecordingPolicy(n)
    ro = env.rollout(steps, policy, break_when_any_done=False)
    sent = torch.stack(policy.sent, dim=1)  # (N, T, 4)
    assert torch.equal(ro["action"], sent)  # the agent's own sample, untouched
    error = ro[keys.ATTITUDE] - ro[keys.DESIRED_ATTITUDE]
    applied = (k_hand(error, ro[keys.RATES], preset, 2.0) + sent).clamp(0.0, 1.0)  # Eq. 14
    torch.testing.assert_close(ro["next", keys.APPLIED_ACTION], applied, rtol=1e-6, atol=1e-6)
    # clipping was exercised at both ends
    unclipped = k_hand(error, ro[keys.RATES], preset, 2.0) + sent
    assert (unclipped > 1).any() and (unclipped < 0).any()


def test_per_env_total_lift_is_taken_from_the_base_env():
    n = 6
    lifts = torch.tensor([1.2, 1.6, 2.0, 2.4, 2.8, 3.2])
    env = sas_env(n, params=QuadrotorParams(total_lift=lifts), init_rate_range_deg=5.0)
    policy = RecordingPolicy(n, scale=0.05)
    ro = env.rollout(5, policy, break_when_any_done=False)
    error = ro[keys.ATTITUDE] - ro[keys.DESIRED_ATTITUDE]
    k = k_hand(error, ro[keys.RATES], "param_iii", lifts[:, None])
    expected = (k + torch.stack(policy.sent, 1)).clamp(0, 1)
    torch.testing.assert_close(ro["next", keys.APPLIED_ACTION], expected, rtol=1e-6, atol=1e-6)


def test_explicit_total_lift_overrides_the_env():
    base = QuadrotorAttitudeEnv(2, initial_attitude_deg=(0.0, 0.0, 0.0))
    env = TransformedEnv(base, StabilityAugmentationTransform("param_iii", total_lift=3.0))
    ro = env.rollout(1, lambda td: td.set("action", torch.zeros(2, 4)))
    assert ro["next", keys.APPLIED_ACTION].tolist() == [[[0.75] * 4]] * 2


def test_zero_residual_reproduces_the_pd_controller_exactly():
    n, steps = 64, 200
    lifts = torch.linspace(1.6, 2.4, n)
    kwargs = {"params": QuadrotorParams(total_lift=lifts), "seed": 11, "init_rate_range_deg": 60.0}
    bare = QuadrotorAttitudeEnv(n, **kwargs)
    ro_pd = bare.rollout(
        steps, PDController("param_iii", total_lift=lifts), break_when_any_done=False
    )
    env = TransformedEnv(QuadrotorAttitudeEnv(n, **kwargs), StabilityAugmentationTransform())
    ro_sas = env.rollout(
        steps, lambda td: td.set("action", torch.zeros(n, 4)), break_when_any_done=False
    )
    assert torch.equal(ro_sas["next", keys.APPLIED_ACTION], ro_pd["action"])
    for key in (keys.ATTITUDE, keys.RATES, ("next", keys.ATTITUDE), ("next", "reward"),
                ("next", "done")):  # fmt: skip
        assert torch.equal(ro_sas[key], ro_pd[key]), key


def test_sas_stabilises_what_the_bare_env_does_not():
    # With a zero residual, the wrapped env settles from [-30, -30, -30] deg (param_iii).
    env = sas_env(1, initial_attitude_deg=(-30.0, -30.0, -30.0), episode_length_s=8.0)
    ro = env.rollout(400, lambda td: td.set("action", torch.zeros(1, 4)))
    assert ro.shape[-1] == 400
    assert torch.rad2deg(ro["next", keys.ATTITUDE][0, -50:]).abs().max() < 0.5


# ---------------------------------------------------------------- augment on stored data
def test_augment_on_a_collected_batch_uses_each_envs_lift():
    # TorchRL rollouts and collectors put the env batch first: (N, T). k(s) of a stored
    # batch must broadcast the (N,) lift along the env dimension, not the time dimension.
    n, steps = 4, 5
    lifts = torch.tensor([1.4, 1.8, 2.2, 2.6])
    env = sas_env(n, params=QuadrotorParams(total_lift=lifts))
    ro = env.rollout(steps, RecordingPolicy(n, scale=0.1), break_when_any_done=False)
    assert ro.shape == (n, steps)
    k = env.transform.augment(ro)
    error = ro[keys.ATTITUDE] - ro[keys.DESIRED_ATTITUDE]
    torch.testing.assert_close(k, k_hand(error, ro[keys.RATES], "param_iii", lifts[:, None]))


def test_augment_on_a_single_step():
    env = sas_env(3)
    td = env.reset()
    k = env.transform.augment(td)
    error = td[keys.ATTITUDE] - td[keys.DESIRED_ATTITUDE]
    torch.testing.assert_close(k, k_hand(error, td[keys.RATES], "param_iii", 2.0))


# ---------------------------------------------------------------- bad input
def test_nan_residual_raises():
    env = sas_env(4)
    td = env.reset()
    residual = torch.zeros(4, 4)
    residual[3, 0] = math.nan
    with pytest.raises(ValueError, match=re.escape("NaN or inf (env indices [3])")):
        env.step(td.set("action", residual))


@pytest.mark.parametrize("shape", [(4, 1), (4, 3), (4, 5), (4, 4, 1)])
def test_wrong_shape_residual_raises_naming_the_shape(shape):
    # A (N, 1) residual must not be broadcast silently to all four rotors.
    env = sas_env(4)
    td = env.reset()
    with pytest.raises(ValueError, match=re.escape(f"got {shape}")):
        env.step(td.set("action", torch.zeros(shape)))


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"residual_limit": 0.0}, ValueError, "residual_limit=0.0 is invalid: expected > 0"),
        ({"residual_limit": -0.1}, ValueError, "residual_limit=-0.1 is invalid: expected > 0"),
        ({"total_lift": 5.0}, ValueError, r"total_lift must be in \(0, 4\], got 5.0"),
        ({"gains": "param_iv"}, ValueError, "unknown PD preset 'param_iv'"),
        ({"gains": (1.0, 2.0)}, TypeError, r"gains must be PDGains or a preset name, got \(1.0"),
    ],
)
def test_bad_transform_arguments_raise(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        StabilityAugmentationTransform(**kwargs)


def test_custom_gains_object():
    gains = PDGains(k_p=(-1.0, -1.0, -1.0), k_d=(0.0, 0.0, 0.0))
    t = StabilityAugmentationTransform(gains, total_lift=2.0)
    td = TensorDict(
        {
            keys.ATTITUDE: torch.tensor([[0.1, 0.0, 0.0]]),
            keys.DESIRED_ATTITUDE: torch.zeros(1, 3),
            keys.RATES: torch.zeros(1, 3),
        },
        batch_size=[1],
    )
    torch.testing.assert_close(t.augment(td), torch.tensor([[0.5, 0.55, 0.5, 0.45]]))


def test_detached_transform_without_lift_raises():
    t = StabilityAugmentationTransform("param_iii")
    with pytest.raises(RuntimeError, match="needs total_lift"):
        _ = t.total_lift


@pytest.mark.parametrize("lift", [True, torch.tensor([2.0, 2.0]), "2"])
def test_explicit_total_lift_must_be_a_number_in_range(lift):
    # a tensor used to fail with "Boolean value of Tensor ... is ambiguous", True to pass
    with pytest.raises((TypeError, ValueError), match="total_lift must be"):
        StabilityAugmentationTransform("param_iii", total_lift=lift)
