"""The SAS law fused into the env step gives the TransformedEnv + transform numbers."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import TransformedEnv, check_env_specs

from quadrl import keys
from quadrl.controllers.laws import PRESETS, mix, pd_gain_matrix, pd_throttle, pd_torque
from quadrl.dynamics import QuadrotorParams
from quadrl.envs import QuadrotorAttitudeEnv
from quadrl.transforms import StabilityAugmentationTransform


def _pair(n: int, preset: str, lift, **kwargs):
    def base():
        return QuadrotorAttitudeEnv(
            n, params=QuadrotorParams(total_lift=lift), dtype=torch.float64, seed=3, **kwargs
        )

    wrapped = TransformedEnv(base(), StabilityAugmentationTransform(preset))
    fused = base()
    fused.fuse_sas(StabilityAugmentationTransform(preset))
    return wrapped, fused


@pytest.mark.parametrize("preset", ["param_i", "param_iii"])
def test_fused_step_equals_transformed_env_on_random_states_and_actions(preset):
    n = 256
    gen = torch.Generator().manual_seed(11)
    lift = 1.5 + torch.rand(n, generator=gen, dtype=torch.float64)  # per-env T
    wrapped, fused = _pair(n, preset, lift, desired_attitude_range_deg=20.0)
    assert fused.action_spec == wrapped.action_spec  # the residual range
    td = wrapped.reset()
    for _ in range(5):  # random states inside the envelope, random residuals beyond +-0.5
        td.set(keys.ATTITUDE, (torch.rand(n, 3, generator=gen, dtype=torch.float64) - 0.5) * 1.5)
        td.set(keys.RATES, (torch.rand(n, 3, generator=gen, dtype=torch.float64) - 0.5) * 8.0)
        td.set("action", (torch.rand(n, 4, generator=gen, dtype=torch.float64) - 0.5) * 1.6)
        a, b = wrapped.step(td.clone()), fused.step(td.clone())
        applied = a["next", keys.APPLIED_ACTION]
        assert (applied == 0).any() and (applied == 1).any() and (applied < 1).any()
        for key in a.keys(True, True):
            torch.testing.assert_close(a[key], b[key], rtol=0.0, atol=1e-15, msg=str(key))
        td = a["next"]


def test_fused_rollout_equals_transformed_rollout_with_resets():
    wrapped, fused = _pair(32, "param_iii", 2.0, episode_length_s=0.2)
    torch.manual_seed(0)
    ra = wrapped.rollout(60, break_when_any_done=False)  # random residuals, 3 resets
    torch.manual_seed(0)
    rb = fused.rollout(60, break_when_any_done=False)
    assert bool(ra["next", "truncated"].any())
    for key in ra.keys(True, True):
        torch.testing.assert_close(ra[key], rb[key], rtol=0.0, atol=1e-15, msg=str(key))


def test_fused_env_specs_and_bad_residual_shape():
    env = QuadrotorAttitudeEnv(8)
    env.fuse_sas(StabilityAugmentationTransform("param_ii", residual_limit=0.3))
    check_env_specs(env)
    assert float(env.action_spec.space.high.max()) == pytest.approx(0.3)
    td = env.reset().set("action", torch.zeros(8, 1))
    with pytest.raises(ValueError, match=r"residual action must have shape \(8, 4\)"):
        env.step(td)
    with pytest.raises(RuntimeError, match="already"):
        env.fuse_sas(StabilityAugmentationTransform())
    with pytest.raises(TypeError, match="StabilityAugmentationTransform"):
        QuadrotorAttitudeEnv(2).fuse_sas("param_iii")


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_gain_matrix_is_the_pd_law_through_the_mixer(preset):
    gains = PRESETS[preset]
    k = pd_gain_matrix(gains, torch.device("cpu"), torch.float64)
    assert k.shape == (6, 4)
    gen = torch.Generator().manual_seed(1)
    e, w = (
        torch.randn(100, 3, generator=gen, dtype=torch.float64),
        torch.randn(100, 3, generator=gen, dtype=torch.float64),
    )
    lift = 1.0 + torch.rand(100, generator=gen, dtype=torch.float64)
    ref = mix(pd_torque(e, w, gains), lift)  # Eqs. 16-17 term by term
    torch.testing.assert_close(pd_throttle(e, w, gains, lift), ref, rtol=0.0, atol=1e-14)
    # (N, T, 3) rollouts: the per-env lift follows the leading env dimension
    e3, w3 = e.reshape(10, 10, 3), w.reshape(10, 10, 3)
    ref3 = mix(pd_torque(e3, w3, gains), lift[:10])
    torch.testing.assert_close(pd_throttle(e3, w3, gains, lift[:10]), ref3, rtol=0.0, atol=1e-14)
