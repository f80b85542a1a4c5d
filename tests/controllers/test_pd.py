"""PD law (Eq. 16), mixer (Eq. 17), Table 3 presets, and the closed loop on the attitude env.

Closed-loop findings with the decisions of docs/deviations.md (Omega_m = 100 rad/s, T = 2,
explicit Euler at dt = 0.02 s, rates clamped to 258 deg/s), from [-30, -30, -30] deg:

- param_iii settles to within 0.5 deg in about 0.5 s (Table 2 airframe); it still settles at
  arm length 0.6 m and keeps oscillating (about 10-13 deg) from 0.65-0.7 m on.
- param_ii also settles (in about 0.46 s), yaw included: the paper's claim that II leaves yaw
  unsettled is not reproduced (yaw is a damped, decoupled double integrator here).
- param_i (no damping) does not settle. It does not leave the +-45 deg envelope either:
  the rate clamp turns the divergence into an irregular oscillation at the rate limit
  (rates saturated about 90 % of the time, angles up to about 36 deg). Without the clamp it
  leaves the envelope within 0.1 s.
"""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from quadrl import keys
from quadrl.controllers import (
    PRESETS,
    PDController,
    PDGains,
    PIDController,
    get_preset,
    mix,
    pd_throttle,
    pd_torque,
)
from quadrl.dynamics import DynamicsCoefficients, QuadrotorParams, angular_acceleration
from quadrl.envs import QuadrotorAttitudeEnv

START_DEG = (-30.0, -30.0, -30.0)


# ---------------------------------------------------------------- presets and gains
def test_table3_presets():
    assert PRESETS["param_i"] == PDGains((-2.0, -2.0, -3.0), (0.0, 0.0, 0.0))
    assert PRESETS["param_ii"] == PDGains((-2.0, -2.0, -3.0), (-0.2, -0.2, -0.3))
    assert PRESETS["param_iii"] == PDGains((-2.0, -2.0, -3.0), (-0.25, -0.25, -0.35))
    assert get_preset("param_ii") is PRESETS["param_ii"]


def test_unknown_preset_raises():
    with pytest.raises(
        ValueError, match=r"unknown PD preset 'param_iv'; expected one of \['param_i'"
    ):
        get_preset("param_iv")


@pytest.mark.parametrize(
    ("k_p", "k_d", "match"),
    [
        ((1.0, 2.0), (0.0, 0.0, 0.0), r"k_p needs 3 values .*got \(1.0, 2.0\)"),
        ((1.0, 2.0, 3.0), (0.0, math.nan, 0.0), "k_d must be finite numbers"),
        ((1.0, "2", 3.0), (0.0, 0.0, 0.0), "k_p must be finite numbers"),
    ],
)
def test_bad_gains_raise(k_p, k_d, match):
    with pytest.raises(ValueError, match=match):
        PDGains(k_p, k_d)


# ---------------------------------------------------------------- Eq. (16) and Eq. (17)
def test_pd_torque_by_hand():
    # tau = k_p * e + k_d * rate with Table 3's signed values (docs/deviations.md, row 7)
    e = torch.tensor([0.1, -0.2, 0.3], dtype=torch.float64)
    w = torch.tensor([1.0, 2.0, -3.0], dtype=torch.float64)
    tau = pd_torque(e, w, PRESETS["param_iii"])
    expected = [-2 * 0.1 - 0.25 * 1.0, -2 * -0.2 - 0.25 * 2.0, -3 * 0.3 - 0.35 * -3.0]
    torch.testing.assert_close(tau, torch.tensor(expected, dtype=torch.float64))


def test_mixer_by_hand():
    tau = torch.tensor([0.1, -0.2, 0.05], dtype=torch.float64)
    a = mix(tau, 2.0)
    t = 2.0
    expected = [
        (t + 0.05 - 2 * -0.2) / 4,
        (t - 0.05 - 2 * 0.1) / 4,
        (t + 0.05 + 2 * -0.2) / 4,
        (t - 0.05 + 2 * 0.1) / 4,
    ]  # Eq. 17
    torch.testing.assert_close(a, torch.tensor(expected, dtype=torch.float64))
    a1, a2, a3, a4 = a.tolist()
    assert a4 - a2 == pytest.approx(0.1)  # roll command
    assert a3 - a1 == pytest.approx(-0.2)  # pitch command
    assert a1 - a2 + a3 - a4 == pytest.approx(0.05)  # yaw command
    assert sum(a.tolist()) == pytest.approx(t)


@pytest.mark.parametrize("lift", [1.0, 2.0, 3.2])
def test_zero_torque_gives_equal_throttles_and_no_acceleration(lift):
    a = mix(torch.zeros(3, dtype=torch.float64), lift)
    assert a.tolist() == [lift / 4] * 4
    c = DynamicsCoefficients.from_params(QuadrotorParams(), dtype=torch.float64)
    assert angular_acceleration(torch.zeros(3, dtype=torch.float64), a, c).tolist() == [0.0] * 3


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_mixer_command_signs_match_the_dynamics(axis):
    # a positive torque command on one axis accelerates that axis positively, alone
    tau = torch.zeros(3, dtype=torch.float64)
    tau[axis] = 0.1
    c = DynamicsCoefficients.from_params(QuadrotorParams(), dtype=torch.float64)
    acc = angular_acceleration(torch.zeros(3, dtype=torch.float64), mix(tau, 2.0), c)
    assert acc[axis] > 0
    assert acc[[i for i in range(3) if i != axis]].abs().max() < 1e-12


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_pd_is_negative_feedback(axis, preset):
    # a positive angle error, or a positive rate, must produce a restoring acceleration
    c = DynamicsCoefficients.from_params(QuadrotorParams(), dtype=torch.float64)
    e = torch.zeros(3, dtype=torch.float64)
    e[axis] = 0.2
    zero = torch.zeros(3, dtype=torch.float64)
    acc = angular_acceleration(zero, pd_throttle(e, zero, get_preset(preset), 2.0), c)
    assert acc[axis] < 0
    if preset != "param_i":
        acc = angular_acceleration(zero, pd_throttle(zero, e, get_preset(preset), 2.0), c)
        assert acc[axis] < 0


def test_per_env_lift_broadcasts():
    e = torch.tensor([[0.1, 0.0, 0.0], [0.1, 0.0, 0.0]])
    lift = torch.tensor([1.6, 2.4])
    a = pd_throttle(e, torch.zeros(2, 3), PRESETS["param_iii"], lift)
    torch.testing.assert_close(a.sum(-1), lift)
    torch.testing.assert_close(a[1] - a[0], torch.full((4,), 0.2))


# ---------------------------------------------------------------- PDController
def test_controller_writes_clipped_throttles():
    td = TensorDict(
        {
            keys.ATTITUDE: torch.tensor([[0.1, -0.2, 0.05], [1.0, 0.0, 0.0]]),
            keys.RATES: torch.tensor([[0.5, 0.0, -1.0], [0.0, 0.0, 0.0]]),
            keys.DESIRED_ATTITUDE: torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]),
        },
        batch_size=[2],
    )
    out = PDController("param_iii", total_lift=2.0)(td.clone())
    raw = pd_throttle(td[keys.ATTITUDE], td[keys.RATES], PRESETS["param_iii"], 2.0)
    assert torch.equal(out["action"], raw.clamp(0.0, 1.0))
    # env 1: 1 rad roll error -> tau_phi = -2, a2 = (2 + 4) / 4 = 1.5 -> saturates at 1
    assert out["action"][1].tolist() == [0.5, 1.0, 0.5, 0.0]
    assert (raw[1] > 1).any() and (raw[1] < 0).any()


def test_controller_uses_the_attitude_error():
    td = TensorDict(
        {
            keys.ATTITUDE: torch.tensor([[0.3, 0.3, 0.3]]),
            keys.RATES: torch.zeros(1, 3),
            keys.DESIRED_ATTITUDE: torch.tensor([[0.3, 0.3, 0.3]]),
        },
        batch_size=[1],
    )
    assert PDController("param_i")(td)["action"].tolist() == [[0.5] * 4]


# ---------------------------------------------------------------- closed loop (Fig. 15 set-up)
def fly(preset: str, arm_length=0.31, rate_limit_deg: float = 258.0) -> dict[str, torch.Tensor]:
    """PD alone from [-30, -30, -30] deg for 8 s; arm_length may be a (N,) tensor."""
    arms = torch.as_tensor(arm_length, dtype=torch.float32).reshape(-1)
    params = QuadrotorParams(arm_length=arms, rate_limit=math.radians(rate_limit_deg))
    env = QuadrotorAttitudeEnv(
        len(arms), params=params, initial_attitude_deg=START_DEG, episode_length_s=8.0
    )
    ro = env.rollout(400, PDController(preset), break_when_any_done=True)
    return {
        "steps": torch.tensor(ro.shape[-1]),
        "angles_deg": torch.rad2deg(ro["next", keys.ATTITUDE]),  # (N, T, 3)
        "rates_deg": torch.rad2deg(ro["next", keys.RATES]),
        "terminated": ro["next", "terminated"].any(-2)[..., 0],  # (N,)
    }


def settled(angles_deg: torch.Tensor, tol: float = 0.5, last_s: float = 1.0) -> torch.Tensor:
    """(N,) whether every angle stays within tol over the last ``last_s`` seconds."""
    tail = angles_deg[:, -round(last_s / 0.02) :]
    return tail.abs().amax(dim=(-1, -2)) < tol


def test_param_iii_alone_settles_within_half_a_degree_in_8_s():
    run = fly("param_iii")
    assert int(run["steps"]) == 400 and not run["terminated"].any()
    assert settled(run["angles_deg"]).all()
    assert run["angles_deg"][0, -1].abs().max() < 0.5


def test_param_ii_alone_settles_all_three_axes():
    # Finding (see module docstring): the paper's "II settles roll and pitch, not yaw" is not
    # reproduced; II settles every axis, yaw included.
    run = fly("param_ii")
    assert int(run["steps"]) == 400 and not run["terminated"].any()
    assert settled(run["angles_deg"]).all()


def test_param_i_alone_does_not_settle():
    run = fly("param_i")
    assert not settled(run["angles_deg"], tol=0.5, last_s=1.0).any()
    assert not settled(run["angles_deg"], tol=5.0, last_s=2.0).any()  # far from it
    # What it does (documented, asserted so a change of behaviour is noticed): it keeps
    # oscillating inside the envelope, pinned at the rate clamp most of the time.
    assert int(run["steps"]) == 400 and not run["terminated"].any()
    saturated = run["rates_deg"].abs().amax(-1) > 257.9
    assert saturated.float().mean() > 0.5


def test_param_i_without_the_rate_clamp_leaves_the_envelope_at_once():
    run = fly("param_i", rate_limit_deg=1e5)
    assert run["terminated"].all() and int(run["steps"]) <= 15  # within 0.3 s


def test_param_iii_settles_up_to_0_6_m_and_oscillates_from_0_7_m():
    # Robustness case I (docs/deviations.md, findings): one batch, one airframe per env.
    arms = [0.2, 0.31, 0.45, 0.6, 0.7, 0.8, 1.0, 1.2]
    env = QuadrotorAttitudeEnv(
        len(arms),
        params=QuadrotorParams(arm_length=torch.tensor(arms)),
        initial_attitude_deg=START_DEG,
        episode_length_s=8.0,
    )
    ro = env.rollout(400, PDController("param_iii"), break_when_any_done=False)
    angles = torch.rad2deg(ro["next", keys.ATTITUDE])
    assert not ro["next", "terminated"].any()
    ok = settled(angles)
    assert ok.tolist() == [a <= 0.6 for a in arms]
    amplitude = angles[:, -100:].abs().amax(dim=(-1, -2))
    assert (amplitude[torch.tensor(arms) >= 0.7] > 3.0).all()  # several degrees, not drift


def test_controller_on_a_rollout_batch_uses_each_envs_lift():
    # TorchRL batches put the env dim first: (N, T). A (N,) lift follows the env dim.
    n, steps = 3, 5
    lifts = torch.tensor([1.6, 2.0, 2.4])
    env = QuadrotorAttitudeEnv(n, params=QuadrotorParams(total_lift=lifts), seed=0)
    ro = env.rollout(steps, PDController("param_iii", total_lift=lifts), break_when_any_done=False)
    assert ro.shape == (n, steps)
    replay = PDController("param_iii", total_lift=lifts)(ro.clone())
    assert torch.equal(replay["action"], ro["action"])


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_controller_built_once_follows_the_lift_redrawn_at_resets(dtype):
    # PDController(total_lift=env.total_lift) holds the env's tensor: a randomised
    # total_lift redrawn at a reset must reach the controller, not the first draw's value.
    n = 6
    env = QuadrotorAttitudeEnv(
        n,
        randomize={"total_lift": (1.0, 3.0)},
        init_attitude_range_deg=0.0,  # level and at rest: k(s) = T / 4 on every rotor
        episode_length_s=0.1,
        dtype=dtype,
        seed=0,
    )
    pd = PDController("param_iii", total_lift=env.total_lift)
    pid = PIDController(total_lift=env.total_lift, dt=env.params.dt)
    ro = env.rollout(20, pd, break_when_any_done=False)  # 4 episodes, 3 redraws per env
    assert int(ro["next", "done"].sum()) == 4 * n
    for policy in (pd, pid):
        td = policy(env.reset())
        lift = env.per_env_params["total_lift"].to(dtype)
        assert not torch.allclose(lift, torch.full_like(lift, 2.0))
        torch.testing.assert_close(td["action"].sum(-1), lift)
    # each step's collective is the lift of that step's episode
    episode_lift = ro["action"].sum(-1)
    assert (episode_lift[:, 0] != episode_lift[:, -1]).all()


@pytest.mark.parametrize(
    ("lift", "error", "match"),
    [
        (math.nan, ValueError, r"PDController.total_lift must be in \(0, 4\], got nan"),
        (5.0, ValueError, r"PDController.total_lift must be in \(0, 4\], got 5.0"),
        (0.0, ValueError, r"must be in \(0, 4\]"),
        (True, TypeError, "must be a float or a"),
        ("2.0", TypeError, "must be a float or a"),
        (torch.tensor([2.0, -1.0]), ValueError, r"must be in \(0, 4\]"),
        (torch.full((2, 2), 2.0), ValueError, r"shape \(2, 2\)"),
        (torch.tensor([2, 2]), ValueError, "floating"),
    ],
)
def test_controllers_refuse_a_bad_total_lift_at_construction(lift, error, match):
    # a NaN or 5.0 lift used to be taken and give NaN or saturated throttles at every step
    with pytest.raises(error, match=match):
        PDController("param_iii", total_lift=lift)
    with pytest.raises(error, match=match.replace("PDController", "PIDController")):
        PIDController(total_lift=lift)


def test_controller_refuses_gains_that_are_not_pd_gains():
    with pytest.raises(TypeError, match="PDController.gains must be PDGains or a preset name"):
        PDController(gains=42)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="k_p must be finite numbers"):
        PDGains(k_p=(True, 0.0, 0.0), k_d=(0.0, 0.0, 0.0))  # a bool is not a gain
