"""PIDController: settling, integral action, resets, anti-windup and a hand-computed step."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import TransformedEnv
from torchrl.envs.transforms import Transform

from quadrl import keys
from quadrl.controllers import DEFAULT_PID_GAINS, PDController, PIDController, PIDGains
from quadrl.controllers.laws import PDGains, mix
from quadrl.envs.attitude import QuadrotorAttitudeEnv

DT = 0.02
HAND_GAINS = PIDGains(k_p=(-2.0, -2.0, -3.0), k_i=(-1.0, -1.0, -1.0), k_d=(-0.2, -0.2, -0.3))


class RotorTrim(Transform):
    """Constant throttle offset on the rotors: a mis-trimmed motor, a constant disturbance."""

    def __init__(self, offset: torch.Tensor) -> None:
        super().__init__(in_keys_inv=["action"], out_keys_inv=["action"])
        self.offset = offset

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict.set("action", tensordict.get("action") + self.offset)
        return tensordict


def state(attitude, rates=(0.0, 0.0, 0.0), desired=(0.0, 0.0, 0.0), step_count=0) -> TensorDict:
    """A (N,) tensordict from (N, 3) or (3,) values; step_count an int or a (N,) list."""
    att = torch.as_tensor(attitude, dtype=torch.float32).reshape(-1, 3)
    n = att.shape[0]
    steps = torch.as_tensor(step_count, dtype=torch.int64).expand(n).reshape(n, 1).clone()
    return TensorDict(
        {
            keys.ATTITUDE: att,
            keys.RATES: torch.as_tensor(rates, dtype=torch.float32).expand(n, 3).clone(),
            keys.DESIRED_ATTITUDE: torch.as_tensor(desired, dtype=torch.float32)
            .expand(n, 3)
            .clone(),
            keys.STEP_COUNT: steps,
        },
        batch_size=[n],
    )


def error_deg(rollout: TensorDictBase) -> torch.Tensor:
    """(N, T, 3) |attitude - desired| of the states after each step, in deg."""
    nxt = rollout["next"]
    return (nxt[keys.ATTITUDE] - nxt[keys.DESIRED_ATTITUDE]).rad2deg().abs()


# ---------------------------------------------------------------- closed loop on the env
def test_default_gains_settle_on_nominal_airframe():
    starts = [[-30.0, -20.0, -10.0], [-15.0, -10.0, -10.0]]
    env = QuadrotorAttitudeEnv(2, episode_length_s=10.0, initial_attitude_deg=starts, seed=0)
    ro = env.rollout(500, policy=PIDController(), break_when_any_done=False)
    assert ro.shape == (2, 500)
    assert not bool(ro["next", "terminated"].any())  # never leaves the +-45 deg envelope
    err = error_deg(ro)
    assert float(err[:, 0].max()) > 5.0  # it did start away from the target
    assert float(err[:, -100:].max()) < 0.5  # last 2 s of 10 s


def test_integral_removes_the_steady_state_error_pd_leaves_under_a_rotor_trim():
    # Rotor 1 runs 0.03 throttle high and rotor 4 0.03 low. Mixer (Eq. 17): the plant sees
    # torque offsets a4 - a2 = -0.03 (roll), a3 - a1 = -0.03 (pitch), a1 - a2 + a3 - a4 = +0.06
    # (yaw). PD holds them with k_p e: e = 0.03 / 2, 0.03 / 2, 0.06 / 3 rad = 0.859, 0.859, 1.146
    # deg. PID cancels them with k_i I = (+0.03, +0.03, -0.06) and e -> 0.
    trim = torch.tensor([[0.03, 0.0, 0.0, -0.03]])
    results = {}
    for name, pol in (("pd", PDController("param_iii")), ("pid", PIDController())):
        base = QuadrotorAttitudeEnv(
            1, episode_length_s=10.0, initial_attitude_deg=[-15.0, -10.0, -10.0], seed=0
        )
        ro = TransformedEnv(base, RotorTrim(trim)).rollout(500, policy=pol)
        assert not bool(ro["next", "terminated"].any())
        results[name] = error_deg(ro)[0, -100:].mean(0)
        if name == "pid":
            k_i = torch.tensor(DEFAULT_PID_GAINS.k_i)
            assert torch.allclose(
                k_i * pol.integral[0], torch.tensor([0.03, 0.03, -0.06]), atol=2e-3
            )
    expected_pd = torch.tensor([0.015, 0.015, 0.02]).rad2deg()
    assert torch.allclose(results["pd"], expected_pd, rtol=0.02)
    assert float(results["pid"].max()) < 0.02


def test_rollout_and_collector_reset_the_integrator_at_every_episode_start():
    # Fixed small start (no saturation): with a reset, every episode repeats the actions of
    # the first one; without it, the integral carried over changes them.
    def make_env():
        return QuadrotorAttitudeEnv(
            2,
            episode_length_s=0.2,
            initial_attitude_deg=[[-3.0, 2.0, 1.0], [2.0, -1.0, 3.0]],
            seed=0,
        )

    pid = PIDController()
    ro = make_env().rollout(30, policy=pid, break_when_any_done=False)
    collector = Collector(
        make_env, pid, frames_per_batch=60, total_frames=60, auto_register_policy_transforms=False
    )
    batch = next(iter(collector))
    collector.shutdown()
    for data in (ro, batch):
        action, steps = data["action"], data[keys.STEP_COUNT].squeeze(-1)
        assert steps.shape == (2, 30) and (steps[:, [0, 10, 20]] == 0).all()
        assert torch.allclose(action[:, 0:10], action[:, 10:20], atol=1e-6)
        assert torch.allclose(action[:, 0:10], action[:, 20:30], atol=1e-6)
    # control: the same states fed in order without the resets give other actions at t = 10
    carried = batch.select(*pid.in_keys).clone()
    carried[keys.STEP_COUNT][:, 1:] = 1
    no_reset = PIDController()
    acts = torch.stack([no_reset(carried[:, t].clone())["action"] for t in range(30)], dim=1)
    assert torch.allclose(acts[:, :10], batch["action"][:, :10], atol=1e-6)
    assert not torch.allclose(acts[:, 10], batch["action"][:, 10], atol=1e-4)


# ---------------------------------------------------------------- the module alone
def test_partial_reset_only_clears_envs_whose_step_count_is_zero():
    pid = PIDController(HAND_GAINS)
    e = torch.tensor([[0.01, -0.02, 0.03], [0.02, 0.01, -0.01], [-0.01, 0.01, 0.02]])
    for _ in range(3):
        pid(state(e, step_count=[4, 4, 4]))
    assert torch.allclose(pid.integral, 3 * DT * e)
    pid(state(e, step_count=[0, 5, 0]))
    expected = torch.stack((DT * e[0], 4 * DT * e[1], DT * e[2]))
    assert torch.allclose(pid.integral, expected)
    pid.reset(torch.tensor([False, True, False]))
    assert torch.allclose(pid.integral, expected * torch.tensor([[1.0], [0.0], [1.0]]))
    pid.reset()
    assert pid.integral is None


def test_batch_size_change_reinitialises_the_integrator():
    pid = PIDController(HAND_GAINS)
    pid(state([[0.01, 0.02, 0.03]] * 3, step_count=5))
    out = pid(state([[0.01, 0.02, 0.03]] * 2, step_count=5))
    assert pid.integral.shape == (2, 3)
    assert torch.allclose(pid.integral, DT * torch.tensor([[0.01, 0.02, 0.03]] * 2))
    assert out["action"].shape == (2, 4)


def test_hand_computed_step():
    # e = attitude - desired = (0.1, -0.05, 0.02); rates (0.5, -0.2, 0.1); fresh episode,
    # unsaturated, so I = e dt = (0.002, -0.001, 0.0004) and
    # tau_phi   = -2(0.1)   - 1(0.002)   - 0.2(0.5)  = -0.302
    # tau_theta = -2(-0.05) - 1(-0.001)  - 0.2(-0.2) =  0.141
    # tau_psi   = -3(0.02)  - 1(0.0004)  - 0.3(0.1)  = -0.0904
    # Eq. 17, T = 2: a1 = (2 + tau_psi - 2 tau_theta) / 4 = 0.4069, a2 = (2 - tau_psi - 2 tau_phi)
    # / 4 = 0.6736, a3 = (2 + tau_psi + 2 tau_theta) / 4 = 0.5479, a4 = (2 - tau_psi + 2 tau_phi)
    # / 4 = 0.3716.
    pid = PIDController(HAND_GAINS, total_lift=2.0, dt=DT)
    td = state((0.15, -0.05, 0.02), rates=(0.5, -0.2, 0.1), desired=(0.05, 0.0, 0.0))
    out = pid(td)["action"]
    assert torch.allclose(out, torch.tensor([[0.4069, 0.6736, 0.5479, 0.3716]]), atol=1e-4)
    assert torch.allclose(pid.integral, torch.tensor([[0.002, -0.001, 0.0004]]), atol=1e-7)
    # second step, same state: I = 2 e dt changes tau by k_i e dt = (-0.002, 0.001, -0.0004)
    td[keys.STEP_COUNT] += 1
    out2 = pid(td)["action"]
    delta = mix(torch.tensor([[-0.002, 0.001, -0.0004]]), 0.0)
    assert torch.allclose(out2 - out, delta, atol=1e-6)


def test_no_derivative_kick_on_a_setpoint_step():
    # derivative on the measured rate: a step of the target by d changes the output only by
    # (k_p + k_i dt) d through the mixer, with no k_d d / dt term.
    gains = PIDGains(k_p=(-2.0, -2.0, -3.0), k_i=(-1.0, -1.0, -1.0), k_d=(-0.5, -0.5, -0.5))
    a, b = PIDController(gains), PIDController(gains)
    before = a(state((0.0, 0.0, 0.0), desired=(0.0, 0.0, 0.0), step_count=3))["action"]
    after = b(state((0.0, 0.0, 0.0), desired=(0.01, 0.0, 0.0), step_count=3))["action"]
    tau = torch.tensor([[(-2.0 - 1.0 * DT) * -0.01, 0.0, 0.0]])
    assert torch.allclose(after - before, mix(tau, 0.0), atol=1e-6)


def test_anti_windup_freezes_the_integral_while_saturated():
    pid = PIDController(DEFAULT_PID_GAINS)
    held = state((0.7, 0.0, 0.0), step_count=1)  # 40 deg roll held: tau_phi = -2.8, saturated
    for _ in range(500):
        out = pid(held.clone())
    assert out["action"][0, 3] == 0.0 and out["action"][0, 1] == 1.0
    assert float(pid.integral[0, 0]) == 0.0  # integrating would push a4 below 0 and a2 above 1
    assert torch.allclose(pid.integral[0, 1:], torch.zeros(2))


def test_anti_windup_still_integrates_when_that_leaves_saturation():
    # Same error e_phi = 0.1 (k_i e < 0 pushes tau_phi down), saturated either way by the rate
    # term k_d * rate = -0.2 * (+-8) = -+1.6 on top of k_p e = -0.4:
    # rate +8: tau_phi = -2.0 (a4 < 0, a2 > 1), integrating pushes deeper: frozen;
    # rate -8: tau_phi = +1.2 (a4 > 1, a2 < 0), integrating pulls back: allowed.
    for rate, expected in ((8.0, 0.0), (-8.0, 0.1 * DT)):
        pid = PIDController(DEFAULT_PID_GAINS)
        for step in range(5):
            pid(state((0.1, 0.0, 0.0), rates=(rate, 0.0, 0.0), step_count=step))
        assert float(pid.integral[0, 0]) == pytest.approx(5 * expected, abs=1e-7)


def test_integral_clamp_bounds_k_i_times_integral():
    # a small held error never saturates the mixer, so only the clamp stops the growth
    limit = 0.1
    pid = PIDController(DEFAULT_PID_GAINS, integral_torque_limit=limit)
    held = state((0.01, -0.01, 0.01), step_count=1)
    for _ in range(1000):
        out = pid(held.clone())
    k_i = torch.tensor(DEFAULT_PID_GAINS.k_i)
    assert torch.allclose((k_i * pid.integral).abs(), torch.full((1, 3), limit))
    assert bool(((out["action"] > 0) & (out["action"] < 1)).all())


def test_per_env_gains_match_separate_controllers():
    g1, g2 = HAND_GAINS, DEFAULT_PID_GAINS
    both = PIDController([g1, g2])
    td = state([[0.1, -0.05, 0.02], [0.05, 0.1, -0.2]], rates=(0.3, 0.1, -0.1), step_count=2)
    out = both(td.clone())["action"]
    for j, g in enumerate((g1, g2)):
        single = PIDController(g)(td[j : j + 1].clone())["action"]
        assert torch.allclose(out[j : j + 1], single)


def test_zero_integral_gain_is_the_pd_law():
    pd = PDGains(k_p=(-2.0, -2.0, -3.0), k_d=(-0.25, -0.25, -0.35))
    pid = PIDController(PIDGains.from_pd(pd, k_i=(0.0, 0.0, 0.0)))
    td = state([[0.3, -0.2, 0.1]], rates=(0.5, 1.0, -0.3), step_count=7)
    assert torch.allclose(pid(td.clone())["action"], PDController(pd)(td.clone())["action"])
    assert float(pid.integral.abs().max()) == 0.0


@pytest.mark.parametrize(
    "kwargs",
    [
        {"k_p": (-1.0, -1.0), "k_i": (0.0, 0.0, 0.0), "k_d": (0.0, 0.0, 0.0)},
        {"k_p": (-1.0, -1.0, -1.0), "k_i": (0.0, math.nan, 0.0), "k_d": (0.0, 0.0, 0.0)},
        {"k_p": (2.0, -1.0, -1.0), "k_i": (0.0, 0.0, 0.0), "k_d": (0.0, 0.0, 0.0)},
    ],
)
def test_gains_are_validated(kwargs):
    with pytest.raises(ValueError):
        PIDGains(**kwargs)


def test_missing_step_count_and_bad_arguments_raise():
    with pytest.raises(KeyError, match="step_count"):
        PIDController()(state((0.0, 0.0, 0.0)).exclude(keys.STEP_COUNT))
    with pytest.raises(ValueError, match="dt"):
        PIDController(dt=0.0)
    with pytest.raises(ValueError, match="integral_torque_limit"):
        PIDController(integral_torque_limit=-1.0)
