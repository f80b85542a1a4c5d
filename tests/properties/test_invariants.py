"""Property-based tests (Hypothesis) of invariants that hold for every input, not only the
hand-picked ones of the unit tests: the mixer's rotor symmetry (Eq. 17), zero control
torque at equal throttles (Eq. 3), the clipping bounds of the env and the SAS (Eq. 14), and
batch independence of the env under random per-env airframes.
"""

from __future__ import annotations

import math

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from quadrl import keys
from quadrl.controllers.laws import PDGains, mix, pd_throttle
from quadrl.dynamics import DynamicsCoefficients, QuadrotorParams, angular_acceleration
from quadrl.envs import QuadrotorAttitudeEnv
from quadrl.transforms import StabilityAugmentationTransform

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True)
FEW = settings(max_examples=15, deadline=None, derandomize=True)

torque = st.floats(-2.0, 2.0, allow_nan=False)
lift = st.floats(0.1, 4.0)
unit = st.floats(0.0, 1.0)


def _t(*values: float) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float64)


@SETTINGS
@given(torque, torque, torque, lift)
def test_mixer_rotor_symmetry(t_phi, t_theta, t_psi, total):
    a = mix(_t(t_phi, t_theta, t_psi), total)
    a1, a2, a3, a4 = a.tolist()
    # Eq. 17 inverted: each command is one rotor difference, the lift is the sum
    assert math.isclose(a4 - a2, t_phi, abs_tol=1e-12)
    assert math.isclose(a3 - a1, t_theta, abs_tol=1e-12)
    assert math.isclose(a1 - a2 + a3 - a4, t_psi, abs_tol=1e-12)
    assert math.isclose(a.sum().item(), total, rel_tol=1e-12)
    # mirror symmetry: a reversed roll command swaps rotors 2 and 4, pitch swaps 1 and 3
    torch.testing.assert_close(mix(_t(-t_phi, t_theta, t_psi), total), a[[0, 3, 2, 1]])
    torch.testing.assert_close(mix(_t(t_phi, -t_theta, t_psi), total), a[[2, 1, 0, 3]])
    # linear in the commands
    torch.testing.assert_close(
        mix(_t(2 * t_phi, 2 * t_theta, 2 * t_psi), total) - mix(_t(0, 0, 0), total),
        2 * (a - mix(_t(0, 0, 0), total)),
    )


params = st.builds(
    QuadrotorParams,
    arm_length=st.floats(0.05, 1.5),
    thrust_coeff=st.floats(1e-4, 1e-3),
    yaw_coeff=st.floats(1e-5, 5e-4),
    rotor_inertia=st.floats(0.0, 0.01),
    inertia_x=st.floats(0.002, 0.05),
    inertia_y=st.floats(0.002, 0.05),
    inertia_z=st.floats(0.005, 0.1),
    drag_x=st.floats(0.0, 0.01),
    drag_y=st.floats(0.0, 0.01),
    drag_z=st.floats(0.0, 0.01),
    omega_max=st.floats(50.0, 200.0),
)


@SETTINGS
@given(params, unit)
def test_equal_throttles_give_zero_acceleration_at_rest(p, level):
    c = DynamicsCoefficients.from_params(p, dtype=torch.float64)
    acc = angular_acceleration(
        torch.zeros(3, dtype=torch.float64), torch.full((4,), level).double(), c
    )
    assert acc.abs().max().item() < 1e-9


@SETTINGS
@given(params, unit, st.lists(st.floats(-4.0, 4.0), min_size=3, max_size=3))
def test_equal_throttles_leave_only_drag_and_coupling(p, level, rates):
    # no control torque and no gyroscopic term (Omega_d = 0) whatever the rates
    c = DynamicsCoefficients.from_params(p, dtype=torch.float64)
    r = torch.tensor(rates, dtype=torch.float64)
    acc = angular_acceleration(r, torch.full((4,), level).double(), c)
    still = angular_acceleration(r, torch.zeros(4, dtype=torch.float64), c)
    torch.testing.assert_close(acc, still, rtol=1e-9, atol=1e-9)


def _env(n: int, p: QuadrotorParams | None = None, seed: int = 0, **kw) -> QuadrotorAttitudeEnv:
    return QuadrotorAttitudeEnv(n, params=p, seed=seed, dtype=torch.float64, **kw)


@SETTINGS
@given(
    st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=8, max_size=8),
    st.integers(0, 2**16),
)
def test_env_saturates_any_finite_action(action, seed):
    env = _env(2, seed=seed, init_rate_range_deg=200.0)
    td = env.reset()
    td["action"] = torch.tensor(action, dtype=torch.float64).reshape(2, 4)
    nxt = env.step(td)["next"]
    applied = nxt[keys.APPLIED_ACTION]
    assert bool((applied >= 0).all() and (applied <= 1).all())
    torch.testing.assert_close(applied, td["action"].clamp(0.0, 1.0))
    assert bool((nxt[keys.RATES].abs() <= env.params.rate_limit + 1e-12).all())


gain = st.floats(-5.0, 0.0)


@SETTINGS
@given(
    st.lists(gain, min_size=6, max_size=6),
    st.floats(0.01, 1.0),
    st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
    st.integers(0, 2**16),
)
def test_sas_applies_pd_plus_residual_clipped_to_unit_range(gains, limit, residual, seed):
    g = PDGains(k_p=tuple(gains[:3]), k_d=tuple(gains[3:]))
    sas = StabilityAugmentationTransform(g, residual_limit=limit)
    env = _env(1, seed=seed, init_rate_range_deg=100.0).append_transform(sas)
    td = env.reset()
    res = torch.tensor([residual], dtype=torch.float64).clamp(-limit, limit)
    td["action"] = res
    nxt = env.step(td)["next"]
    error = td[keys.ATTITUDE] - td[keys.DESIRED_ATTITUDE]
    expected = (pd_throttle(error, td[keys.RATES], g, 2.0) + res).clamp(0.0, 1.0)
    torch.testing.assert_close(nxt[keys.APPLIED_ACTION], expected)
    assert env.action_spec.space.low.min().item() == -limit
    assert env.action_spec.space.high.max().item() == limit


@FEW
@given(
    st.lists(
        st.tuples(
            st.floats(0.05, 1.5),
            st.floats(0.004, 0.03),
            st.floats(0.004, 0.03),
            st.floats(0.5, 3.5),
        ),
        min_size=2,
        max_size=5,
    ),
    st.integers(0, 2**16),
)
def test_batch_of_airframes_steps_like_each_airframe_alone(frames, seed):
    # per-env arm length, inertias and lift in one batch == each airframe in its own env
    arm, ix, iy, lift_ = (torch.tensor(v, dtype=torch.float64) for v in zip(*frames, strict=True))
    n = len(frames)
    batch = _env(n, QuadrotorParams(arm_length=arm, inertia_x=ix, inertia_y=iy, total_lift=lift_))
    g = torch.Generator().manual_seed(seed)
    att = (torch.rand(n, 3, generator=g, dtype=torch.float64) - 0.5) * 0.6
    rates = (torch.rand(n, 3, generator=g, dtype=torch.float64) - 0.5) * 2.0
    actions = torch.rand(5, n, 4, generator=g, dtype=torch.float64)
    td = batch.reset()
    td[keys.ATTITUDE], td[keys.RATES] = att.clone(), rates.clone()
    batched = []
    for k in range(5):
        td["action"] = actions[k]
        td = batch.step(td)["next"]
        batched.append(td[keys.ATTITUDE])
    for i, (a, x, y, t) in enumerate(frames):
        alone = _env(1, QuadrotorParams(arm_length=a, inertia_x=x, inertia_y=y, total_lift=t))
        s = alone.reset()
        s[keys.ATTITUDE], s[keys.RATES] = att[i : i + 1].clone(), rates[i : i + 1].clone()
        for k in range(5):
            s["action"] = actions[k, i : i + 1]
            s = alone.step(s)["next"]
            assert torch.equal(s[keys.ATTITUDE][0], batched[k][i]), (i, k)
