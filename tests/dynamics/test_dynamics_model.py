"""Eq. (3) term by term against hand numbers, per-env broadcasting, integrators, rate clamp.

The reference below is Eq. (3) written with the paper's own symbols (rotor speeds
``Omega_i = Omega_m sqrt(a_i)``, ``W_i = Omega_i^2``), independent of the folded
coefficients in ``quadrl.dynamics.model``.
"""

from __future__ import annotations

import math

import pytest
import torch

from quadrl.dynamics import (
    DynamicsCoefficients,
    QuadrotorParams,
    angular_acceleration,
    integrate,
    step_params,
)

# Deliberately unequal inertias and drags, so that a swapped axis or index shows.
P = QuadrotorParams(
    arm_length=0.4,
    thrust_coeff=0.0006,
    yaw_coeff=0.0002,
    rotor_inertia=0.005,
    inertia_x=0.008,
    inertia_y=0.011,
    inertia_z=0.03,
    drag_x=0.001,
    drag_y=0.002,
    drag_z=0.003,
    omega_max=120.0,
)


def eq3(rates, throttle, p: QuadrotorParams) -> list[float]:
    """Eq. (3) of the paper in plain floats."""
    om = [p.omega_max * math.sqrt(a) for a in throttle]
    w = [o**2 for o in om]
    om_d = om[0] - om[1] + om[2] - om[3]  # not squared
    dphi, dtheta, dpsi = rates
    lb = p.arm_length * p.thrust_coeff
    ix, iy, iz = p.inertia_x, p.inertia_y, p.inertia_z
    return [
        (lb * (w[3] - w[1]) - p.rotor_inertia * dtheta * om_d - p.drag_x * dphi
         + dtheta * dpsi * (iy - iz)) / ix,
        (lb * (w[2] - w[0]) + p.rotor_inertia * dphi * om_d - p.drag_y * dtheta
         + dphi * dpsi * (iz - ix)) / iy,
        (p.yaw_coeff * (w[0] - w[1] + w[2] - w[3]) - p.drag_z * dpsi
         + dphi * dtheta * (ix - iy)) / iz,
    ]  # fmt: skip


def acc(rates, throttle, p: QuadrotorParams = P, dtype=torch.float64) -> torch.Tensor:
    c = DynamicsCoefficients.from_params(p, dtype=dtype)
    return angular_acceleration(
        torch.tensor(rates, dtype=dtype), torch.tensor(throttle, dtype=dtype), c
    )


def close(actual: torch.Tensor, expected) -> None:
    torch.testing.assert_close(
        actual, torch.tensor(expected, dtype=actual.dtype), rtol=1e-10, atol=1e-10
    )


# ---------------------------------------------------------------- Eq. (3), one term at a time
def test_roll_control_torque():
    # rates 0: no gyro, drag or coupling. a4 - a2 = 0.4, a3 = a1 (no pitch),
    # a1 - a2 + a3 - a4 = 0.5 - 0.2 + 0.5 - 0.6 = 0.2 (yaw).
    out = acc((0.0, 0.0, 0.0), (0.5, 0.2, 0.5, 0.6))
    w2 = 120.0**2
    close(out, [0.4 * 0.0006 * w2 * 0.4 / 0.008, 0.0, 0.0002 * w2 * 0.2 / 0.03])


def test_pitch_control_torque():
    # a3 - a1 = 0.7 - 0.1 = 0.6 over I_y = 0.011; a2 = a4 (no roll); yaw 0.1-0.4+0.7-0.4.
    out = acc((0.0, 0.0, 0.0), (0.1, 0.4, 0.7, 0.4))
    w2 = 120.0**2
    close(out, [0.0, 0.4 * 0.0006 * w2 * 0.6 / 0.011, 0.0002 * w2 * 0.0 / 0.03])


def test_yaw_control_torque():
    # a1 = a3, a2 = a4: only yaw; a1 - a2 + a3 - a4 = 2 * (0.8 - 0.3) = 1.0; K_psi = c b.
    out = acc((0.0, 0.0, 0.0), (0.8, 0.3, 0.8, 0.3))
    close(out, [0.0, 0.0, 0.0002 * 120.0**2 * 1.0 / 0.03])


def test_gyroscopic_term_uses_unsquared_rotor_speeds():
    # The gyroscopic term is the difference between I_p = 0.005 and I_p = 0.
    # sqrt(a) = (0.9, 0.5, 0.6, 0.2): Omega_d = 120 * (0.9 - 0.5 + 0.6 - 0.2) = 96 rad/s.
    # (The squared form would give 120^2 * 0.88 or 120 * 0.88: both different.)
    rates, a = (0.3, -0.7, 1.1), (0.81, 0.25, 0.36, 0.04)
    gyro = acc(rates, a) - acc(rates, a, P.replace(rotor_inertia=0.0))
    om_d = 96.0
    close(gyro, [-0.005 * (-0.7) * om_d / 0.008, 0.005 * 0.3 * om_d / 0.011, 0.0])


def test_drag_term():
    rates, a = (0.3, -0.7, 1.1), (0.81, 0.25, 0.36, 0.04)
    no_drag = P.replace(drag_x=0.0, drag_y=0.0, drag_z=0.0)
    drag = acc(rates, a) - acc(rates, a, no_drag)
    close(drag, [-0.001 * 0.3 / 0.008, -0.002 * (-0.7) / 0.011, -0.003 * 1.1 / 0.03])


@pytest.mark.parametrize(
    ("rates", "expected"),
    [
        # only q r nonzero -> only roll couples: q r (I_y - I_z) / I_x
        ((0.0, -0.7, 1.1), [-0.7 * 1.1 * (0.011 - 0.03) / 0.008, 0.0, 0.0]),
        # only p r -> pitch: p r (I_z - I_x) / I_y
        ((0.3, 0.0, 1.1), [0.0, 0.3 * 1.1 * (0.03 - 0.008) / 0.011, 0.0]),
        # only p q -> yaw: p q (I_x - I_y) / I_z
        ((0.3, -0.7, 0.0), [0.0, 0.0, 0.3 * -0.7 * (0.008 - 0.011) / 0.03]),
    ],
)
def test_cross_coupling_terms(rates, expected):
    # Equal throttles: no control torque and Omega_d = 0 (no gyro); drag switched off.
    p = P.replace(drag_x=0.0, drag_y=0.0, drag_z=0.0)
    close(acc(rates, (0.5, 0.5, 0.5, 0.5), p), expected)


def test_all_terms_together_match_eq3():
    g = torch.Generator().manual_seed(0)
    rates = (torch.rand(64, 3, generator=g, dtype=torch.float64) - 0.5) * 8.0
    throttle = torch.rand(64, 4, generator=g, dtype=torch.float64)
    out = angular_acceleration(
        rates, throttle, DynamicsCoefficients.from_params(P, dtype=rates.dtype)
    )
    expected = torch.tensor(
        [eq3(r.tolist(), a.tolist(), P) for r, a in zip(rates, throttle, strict=True)],
        dtype=torch.float64,
    )
    torch.testing.assert_close(out, expected, rtol=1e-10, atol=1e-9)


def test_float32_matches_float64():
    out32 = acc((0.3, -0.7, 1.1), (0.81, 0.25, 0.36, 0.04), dtype=torch.float32)
    assert out32.dtype == torch.float32
    torch.testing.assert_close(
        out32.double(),
        torch.tensor(eq3((0.3, -0.7, 1.1), (0.81, 0.25, 0.36, 0.04), P), dtype=torch.float64),
        rtol=1e-5, atol=1e-4,
    )  # fmt: skip


# ---------------------------------------------------------------- per-env parameters
def test_per_env_tensor_params_broadcast_per_row():
    n = 5
    arm = torch.tensor([0.1, 0.3, 0.6, 0.9, 1.2], dtype=torch.float64)
    ix = torch.tensor([0.005, 0.008, 0.01, 0.02, 0.04], dtype=torch.float64)
    ip = torch.tensor([0.0, 0.001, 0.005, 0.0073, 0.01], dtype=torch.float64)
    batched = P.replace(arm_length=arm, inertia_x=ix, rotor_inertia=ip)
    assert batched.batch_size == n
    g = torch.Generator().manual_seed(1)
    rates = (torch.rand(n, 3, generator=g, dtype=torch.float64) - 0.5) * 4.0
    throttle = torch.rand(n, 4, generator=g, dtype=torch.float64)
    c = DynamicsCoefficients.from_params(batched, dtype=torch.float64)
    out = angular_acceleration(rates, throttle, c)
    for i in range(n):
        pi = P.replace(arm_length=float(arm[i]), inertia_x=float(ix[i]), rotor_inertia=float(ip[i]))
        torch.testing.assert_close(
            out[i],
            torch.tensor(eq3(rates[i].tolist(), throttle[i].tolist(), pi), dtype=torch.float64),
            rtol=1e-10, atol=1e-9,
        )  # fmt: skip
    # A leading time dimension (T, N, 3) broadcasts against the (N,) parameters.
    stacked = angular_acceleration(rates.expand(7, n, 3), throttle.expand(7, n, 4), c)
    torch.testing.assert_close(stacked, out.expand(7, n, 3))


# ---------------------------------------------------------------- mixer signs and free motion
@pytest.mark.parametrize(
    ("throttle", "mirrored", "axis"),
    [
        ((0.5, 0.4, 0.5, 0.6), (0.5, 0.6, 0.5, 0.4), 0),
        ((0.4, 0.5, 0.6, 0.5), (0.6, 0.5, 0.4, 0.5), 1),
        ((0.6, 0.4, 0.6, 0.4), (0.4, 0.6, 0.4, 0.6), 2),
    ],
    ids=["a4>a2 rolls +", "a3>a1 pitches +", "a1+a3>a2+a4 yaws +"],
)
def test_torque_signs(throttle, mirrored, axis):
    out = acc((0.0, 0.0, 0.0), throttle, QuadrotorParams())
    assert out[axis] > 0
    others = [i for i in range(3) if i != axis]
    assert out[others].abs().max() < 1e-9  # these throttles torque one axis only
    # swapping the rotors of that axis flips the sign
    assert float(acc((0.0, 0.0, 0.0), mirrored, QuadrotorParams())[axis]) == pytest.approx(
        -float(out[axis])
    )


@pytest.mark.parametrize("level", [0.0, 0.3, 0.5, 1.0])
def test_equal_throttles_give_zero_torque(level):
    assert torch.equal(acc((0.0, 0.0, 0.0), (level,) * 4), torch.zeros(3, dtype=torch.float64))


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_free_motion_only_decays_by_drag(axis):
    # One nonzero rate: every coupling term is a product of two rates, so all vanish;
    # equal throttles: no torque, Omega_d = 0. Explicit Euler: w_{k+1} = w_k (1 - dt d / I).
    p = QuadrotorParams()
    d_over_i = [p.drag_x / p.inertia_x, p.drag_y / p.inertia_y, p.drag_z / p.inertia_z][axis]
    rates = torch.zeros(1, 3, dtype=torch.float64)
    rates[0, axis] = 2.0
    att = torch.zeros(1, 3, dtype=torch.float64)
    c = DynamicsCoefficients.from_params(p, dtype=torch.float64)
    throttle = torch.full((1, 4), 0.5, dtype=torch.float64)
    w, angle = 2.0, 0.0
    for _ in range(100):
        att, rates = integrate(att, rates, throttle, c, p.dt, p.rate_limit)
        angle += p.dt * w
        w *= 1.0 - p.dt * d_over_i
    expected_rates = torch.zeros(1, 3, dtype=torch.float64)
    expected_rates[0, axis] = w
    expected_att = torch.zeros(1, 3, dtype=torch.float64)
    expected_att[0, axis] = angle
    torch.testing.assert_close(rates, expected_rates, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(att, expected_att, rtol=1e-12, atol=1e-12)
    assert w < 1.95  # it did decay


# ---------------------------------------------------------------- integrators
def test_euler_is_explicit():
    # attitude advances with the old rates, rates with the old acceleration
    c = DynamicsCoefficients.from_params(P, dtype=torch.float64)
    att = torch.tensor([[0.1, -0.2, 0.3]], dtype=torch.float64)
    rates = torch.tensor([[0.3, -0.7, 1.1]], dtype=torch.float64)
    a = torch.tensor([[0.81, 0.25, 0.36, 0.04]], dtype=torch.float64)
    att1, rates1 = integrate(att, rates, a, c, 0.01, 100.0)
    torch.testing.assert_close(att1, att + 0.01 * rates)
    torch.testing.assert_close(
        rates1, rates + 0.01 * torch.tensor([eq3(rates[0].tolist(), a[0].tolist(), P)])
    )


def _gyro_case(integrator: str, substeps: int, dt: float, steps: int):
    """p, q rotate under a constant Omega_d; exact solution known.

    Equal inertias kill the coupling terms, zero drag; throttles (0.25, 0, 0.25, 0) give no
    roll or pitch torque, s_d = 1 and a small constant yaw acceleration.
    Then p' = -g q, q' = g p with g = I_p Omega_m / I, and r' = alpha.
    """
    p = QuadrotorParams(
        inertia_x=0.008, inertia_y=0.008, inertia_z=0.008, drag_x=0.0, drag_y=0.0,
        drag_z=0.0, yaw_coeff=1e-6, dt=dt, integrator=integrator, substeps=substeps,
    )  # fmt: skip
    c = DynamicsCoefficients.from_params(p, dtype=torch.float64)
    att = torch.zeros(1, 3, dtype=torch.float64)
    rates = torch.tensor([[1.0, 0.5, 0.0]], dtype=torch.float64)
    a = torch.tensor([[0.25, 0.0, 0.25, 0.0]], dtype=torch.float64)
    for _ in range(steps):
        att, rates = integrate(att, rates, a, c, p.dt, p.rate_limit, p.integrator, p.substeps)
    g = p.rotor_inertia * p.omega_max / 0.008
    alpha = p.yaw_coeff * p.omega_max**2 * 0.5 / 0.008
    t = dt * steps
    p0, q0 = 1.0, 0.5
    exact_rates = [
        p0 * math.cos(g * t) - q0 * math.sin(g * t),
        p0 * math.sin(g * t) + q0 * math.cos(g * t),
        alpha * t,
    ]
    exact_att = [
        (p0 * math.sin(g * t) + q0 * (math.cos(g * t) - 1.0)) / g,
        (p0 * (1.0 - math.cos(g * t)) + q0 * math.sin(g * t)) / g,
        0.5 * alpha * t**2,
    ]
    err_rates = (rates[0] - torch.tensor(exact_rates, dtype=torch.float64)).abs().max()
    err_att = (att[0] - torch.tensor(exact_att, dtype=torch.float64)).abs().max()
    return float(err_att), float(err_rates)


def test_rk4_and_substeps_beat_euler_on_a_known_solution():
    euler = _gyro_case("euler", 1, 0.005, 20)
    euler_sub = _gyro_case("euler", 10, 0.005, 20)
    rk4 = _gyro_case("rk4", 1, 0.005, 20)
    rk4_sub = _gyro_case("rk4", 4, 0.005, 20)
    assert euler[1] > 0.1  # explicit Euler spirals outward noticeably here (g h = 0.46)
    assert euler_sub[0] < 0.3 * euler[0] and euler_sub[1] < 0.3 * euler[1]
    assert rk4[0] < 1e-2 * euler[0] and rk4[1] < 1e-2 * euler[1]
    # fourth order: 4 sub-steps cut the error by about 4^4
    assert rk4_sub[0] < rk4[0] / 50 and rk4_sub[1] < rk4[1] / 50


@pytest.mark.parametrize(("integrator", "substeps"), [("rk4", 1), ("euler", 5), ("rk4", 3)])
def test_integrators_agree_with_euler_for_small_dt(integrator, substeps):
    c = DynamicsCoefficients.from_params(P, dtype=torch.float64)
    g = torch.Generator().manual_seed(2)
    att = torch.rand(16, 3, generator=g, dtype=torch.float64) - 0.5
    rates = (torch.rand(16, 3, generator=g, dtype=torch.float64) - 0.5) * 4.0
    a = torch.rand(16, 4, generator=g, dtype=torch.float64)
    gaps = []
    for dt in (1e-4, 1e-5):
        e_att, e_rates = integrate(att, rates, a, c, dt, 100.0)
        o_att, o_rates = integrate(att, rates, a, c, dt, 100.0, integrator, substeps)
        # small against the step itself ...
        assert (o_rates - e_rates).abs().max() < 1e-2 * (e_rates - rates).abs().max()
        assert (o_att - e_att).abs().max() < 1e-2 * (e_att - att).abs().max()
        gaps.append(float(torch.cat((o_att - e_att, o_rates - e_rates)).abs().max()))
    # ... and shrinking as dt^2 (the schemes share the first-order term)
    assert gaps[1] < gaps[0] / 50


def test_unknown_integrator_raises():
    c = DynamicsCoefficients.from_params(P)
    with pytest.raises(ValueError, match="'midpoint'"):
        integrate(torch.zeros(1, 3), torch.zeros(1, 3), torch.zeros(1, 4), c, 0.02, 1.0, "midpoint")


# ---------------------------------------------------------------- rate clamp
def _saturate(integrator: str, substeps: int, steps: int = 5):
    p = QuadrotorParams(integrator=integrator, substeps=substeps)
    c = DynamicsCoefficients.from_params(p, dtype=torch.float64)
    att = torch.zeros(2, 3, dtype=torch.float64)
    rates = torch.zeros(2, 3, dtype=torch.float64)
    # row 0: full positive roll and pitch torque; row 1: full negative
    a = torch.tensor([[0.0, 0.0, 1.0, 1.0], [1.0, 1.0, 0.0, 0.0]], dtype=torch.float64)
    history = [(att, rates)]
    for _ in range(steps):
        att, rates = integrate(att, rates, a, c, p.dt, p.rate_limit, p.integrator, p.substeps)
        history.append((att, rates))
    return p, history


@pytest.mark.parametrize("substeps", [1, 4])
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_rates_are_clamped(integrator, substeps):
    p, history = _saturate(integrator, substeps)
    limit = math.radians(258.0)
    assert p.rate_limit == pytest.approx(limit)
    assert all(float(r.abs().max()) <= limit for _, r in history)
    _, rates = history[-1]
    # full torque (about 220 rad/s^2) saturates both axes within 5 steps, at exactly the limit
    assert rates[0, :2].tolist() == [limit, limit]
    assert rates[1, :2].tolist() == [-limit, -limit]


@pytest.mark.parametrize("substeps", [1, 4])
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_saturated_angle_advances_at_the_rate_limit(integrator, substeps):
    # Once the rates sit at the clamp, no scheme may move the angles faster than
    # rate_limit: the increment over one step is exactly dt * rate_limit.
    p, history = _saturate(integrator, substeps)
    (prev_att, prev_rates), (att, _) = history[-2], history[-1]
    assert prev_rates[0, :2].tolist() == [p.rate_limit] * 2  # saturated before the step
    expected = torch.tensor([[1.0, 1.0], [-1.0, -1.0]], dtype=torch.float64) * p.dt * p.rate_limit
    torch.testing.assert_close((att - prev_att)[:, :2], expected, rtol=1e-12, atol=1e-12)


def test_step_params_matches_integrate():
    p = P.replace(integrator="rk4", substeps=2)
    att, rates = torch.tensor([[0.1, 0.2, -0.1]]), torch.tensor([[0.5, -0.5, 1.0]])
    a = torch.tensor([[0.2, 0.4, 0.6, 0.8]])
    c = DynamicsCoefficients.from_params(p)
    expected = integrate(att, rates, a, c, p.dt, p.rate_limit, "rk4", 2)
    for got, want in zip(step_params(att, rates, a, p), expected, strict=True):
        assert torch.equal(got, want)
