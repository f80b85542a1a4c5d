"""Actuator, disturbance and sensor models as pure functions (quadrl.dynamics)."""

from __future__ import annotations

import math

import pytest
import torch

from quadrl.dynamics import (
    DynamicsCoefficients,
    NonidealParams,
    QuadrotorParams,
    angular_acceleration,
)
from quadrl.dynamics.actuators import delay_command, lag_decay, rotor_lag
from quadrl.dynamics.disturbances import control_authority, draw_impulses, draw_torque
from quadrl.dynamics.sensors import measure

DT = 0.02


def test_rotor_lag_step_response_matches_the_closed_form():
    # w' = (w_c - w) / tau from w(0) = 0 under a unit step: w(t) = 1 - exp(-t / tau);
    # and a fall from 1 to 0 with its own constant: w(t) = exp(-t / tau_fall).
    tau_rise, tau_fall = 0.05, 0.12
    rise, fall = lag_decay(torch.tensor([tau_rise]), DT), lag_decay(torch.tensor([tau_fall]), DT)
    w = torch.zeros(1, 4, dtype=torch.float64)
    up = torch.ones(1, 4, dtype=torch.float64)
    for k in range(1, 31):
        w = rotor_lag(w, up, rise.double(), fall.double())
        assert torch.allclose(w, torch.full_like(w, 1 - math.exp(-k * DT / tau_rise)), atol=1e-6)
    w = torch.ones(1, 4, dtype=torch.float64)
    for k in range(1, 31):
        w = rotor_lag(w, torch.zeros_like(w), rise.double(), fall.double())
        assert torch.allclose(w, torch.full_like(w, math.exp(-k * DT / tau_fall)), atol=1e-6)


def test_rotor_lag_picks_the_constant_per_rotor_direction():
    rise, fall = lag_decay(torch.tensor([0.02]), DT), lag_decay(torch.tensor([0.2]), DT)
    w = torch.full((1, 4), 0.5)
    cmd = torch.tensor([[1.0, 0.0, 1.0, 0.0]])
    out = rotor_lag(w, cmd, rise, fall)
    assert out[0, 0] == pytest.approx(1 - 0.5 * math.exp(-1.0), abs=1e-6)  # rise, tau = dt
    assert out[0, 1] == pytest.approx(0.5 * math.exp(-0.1), abs=1e-6)  # fall, tau = 10 dt


def test_zero_time_constant_is_no_lag():
    decay = lag_decay(torch.tensor([0.0, 0.05]), DT)
    assert decay[0] == 0.0 and 0 < decay[1] < 1
    w = torch.rand(2, 4)
    cmd = torch.rand(2, 4)
    out = rotor_lag(w, cmd, decay, decay)
    assert torch.equal(out[0], cmd[0])


def test_delay_line_returns_the_command_of_k_steps_ago():
    delay = torch.tensor([0, 1, 3])
    buf = torch.full((3, 3, 4), -1.0)
    cmds = [torch.full((3, 4), float(t)) for t in range(8)]
    applied = []
    for c in cmds:
        a, buf = delay_command(buf, c, delay)
        applied.append(a)
    for t in range(8):
        for env, k in enumerate(delay.tolist()):
            want = float(t - k) if t >= k else -1.0
            assert torch.all(applied[t][env] == want), (t, env)


def test_disturbance_torque_adds_tau_over_inertia_with_its_sign():
    p = QuadrotorParams()
    c = DynamicsCoefficients.from_params(p)
    rates = torch.zeros(1, 3)
    hover = torch.full((1, 4), 0.5)
    torque = torch.tensor([[0.02, -0.05, 0.01]])  # N m
    inertia = torch.tensor([[p.inertia_x, p.inertia_y, p.inertia_z]])
    acc0 = angular_acceleration(rates, hover, c)
    acc = angular_acceleration(rates, hover, c, torque / inertia)
    assert torch.allclose(acc - acc0, torch.tensor([[2.5, -6.25, 1.0 / 3.0]]), atol=1e-5)


def test_torques_are_sized_by_the_control_authority():
    p = QuadrotorParams(arm_length=torch.tensor([0.2, 1.0]))
    auth = control_authority(p, 2, "cpu", torch.float64)
    assert auth[1, 0] == pytest.approx(1.0 * 0.000572 * 100.0**2)
    assert auth[0, 2] == pytest.approx(0.000172 * 100.0**2)
    g = torch.Generator().manual_seed(0)
    frac = torch.tensor([0.1, 0.1], dtype=torch.float64)
    draws = torch.stack([draw_torque(auth, frac, g) for _ in range(500)])
    ratio = (draws / auth).abs()
    assert float(ratio.max()) <= 0.1 and float(ratio.max()) > 0.09
    kicks = torch.stack(
        [draw_impulses(auth, torch.tensor([0.0, 0.3]), frac, g) for _ in range(2000)]
    )
    assert torch.all(kicks[:, 0] == 0)
    assert (kicks[:, 1].abs().sum(-1) > 0).double().mean() == pytest.approx(0.3, abs=0.04)


def test_measurement_adds_bias_and_noise_of_the_given_std():
    g = torch.Generator().manual_seed(0)
    state = torch.zeros(20000, 6, dtype=torch.float64)
    bias = torch.tensor([0.1, 0.0, 0.0, 0.0, 0.0, -0.2], dtype=torch.float64).expand(20000, 6)
    std = torch.tensor([0.01, 0.02, 0.0, 0.0, 0.0, 0.05], dtype=torch.float64).expand(20000, 6)
    m = measure(state, bias, std, g)
    assert torch.allclose(m.mean(0), bias[0], atol=2e-3)
    assert torch.allclose(m.std(0), std[0], atol=2e-3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"motor_tau_rise": -0.01}, "motor_tau_rise must be finite and >= 0, got -0.01"),
        ({"command_delay": 1.5}, "command_delay must be a whole number"),
        ({"impulse_prob": 1.5}, r"impulse_prob must be finite and in \[0, 1\]"),
        ({"noise_rates_deg": math.nan}, "noise_rates_deg must be finite"),
        ({"disturbance_torque": "big"}, "disturbance_torque must be a number"),
    ],
)
def test_bad_model_parameters_raise_naming_the_field(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        NonidealParams(**kwargs)
