"""The actuator, sensor and disturbance models, randomisation and observation options in
the env (quadrl.envs), through its TorchRL interface."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from quadrl import keys
from quadrl.config import EnvConfig, ParamsConfig, SasConfig
from quadrl.dynamics import NonidealParams, QuadrotorParams
from quadrl.envs import QuadrotorAttitudeEnv
from quadrl.envs.factory import make_env
from quadrl.models import build_actor, build_critic, input_dims

N = 6
ALL_ON = NonidealParams(
    motor_tau_rise=0.03,
    motor_tau_fall=0.06,
    command_delay=2,
    noise_attitude_deg=0.5,
    noise_rates_deg=2.0,
    bias_attitude_deg=0.5,
    bias_rates_deg=1.0,
    disturbance_torque=0.05,
    impulse_prob=0.1,
    impulse_torque=0.1,
)


def _steps(env, actions, td=None):
    """Step ``env`` through ``actions`` from a reset; the list of ``"next"`` tds."""
    td = env.reset() if td is None else td
    out = []
    for a in actions:
        td = env.step(td.set("action", a))
        out.append(td.get("next"))
        td = td.get("next")
    return out


def test_specs_with_every_option_on():
    env = QuadrotorAttitudeEnv(
        N,
        nonideal=ALL_ON,
        observe_action=True,
        privileged=True,
        seed=0,
        randomize={
            "arm_length": (0.1, 1.2),
            "motor_tau_rise": (0.01, 0.05, "log_uniform"),
            "command_delay": (0, 3),
        },
    )
    check_env_specs(env)
    # and through the factory: SAS, CatFrames history, RewardSum
    cfg = EnvConfig(
        num_envs=N,
        params=ParamsConfig(motor_tau_rise=0.03, command_delay=1, noise_attitude_deg=0.2),
        distributions={"train": {"arm_length": [0.1, 1.2], "disturbance_torque": [0.0, 0.05]}},
        randomize="train",
        observe_action=True,
        history=3,
        privileged_critic=True,
    )
    sas = SasConfig(name="param_iii", k_p=[-2.0, -2.0, -3.0], k_d=[-0.25, -0.25, -0.35])
    tenv = make_env(cfg, sas, seed=0)
    check_env_specs(tenv)
    assert input_dims(tenv) == (30, len(tenv.base_env.privileged_layout()))


def test_lag_in_the_env_follows_the_closed_form_step_response():
    # from hover w0 = sqrt(0.5) the rotor speed approaches sqrt(command) as
    # w_k = w_c + (w0 - w_c) exp(-k dt / tau); the applied throttle is w_k^2.
    tau = 0.05
    env = QuadrotorAttitudeEnv(
        1,
        nonideal=NonidealParams(motor_tau_rise=tau, motor_tau_fall=2 * tau),
        initial_attitude_deg=(0.0, 0.0, 0.0),
        seed=0,
    )
    cmd = torch.tensor([[0.9, 0.1, 0.5, 0.5]])
    out = _steps(env, [cmd] * 10)
    w0 = math.sqrt(0.5)
    for k, nxt in enumerate(out, start=1):
        applied = nxt.get(keys.APPLIED_ACTION)[0]
        for i, t in ((0, tau), (1, 2 * tau)):
            wc = math.sqrt(float(cmd[0, i]))
            w = wc + (w0 - wc) * math.exp(-k * 0.02 / t)
            assert float(applied[i]) == pytest.approx(w * w, abs=1e-5)
        assert torch.equal(nxt.get(keys.COMMANDED_ACTION), cmd)


@pytest.mark.parametrize("k", [0, 1, 3])
def test_command_delay_shifts_the_applied_throttle_by_exactly_k_steps(k):
    env = QuadrotorAttitudeEnv(
        2, nonideal=NonidealParams(command_delay=k), initial_attitude_deg=(0, 0, 0), seed=0
    )
    g = torch.Generator().manual_seed(1)
    cmds = [0.4 + 0.2 * torch.rand(2, 4, generator=g) for _ in range(8)]
    applied = [nxt.get(keys.APPLIED_ACTION) for nxt in _steps(env, cmds)]
    for t in range(8):
        want = cmds[t - k] if t >= k else torch.full((2, 4), 0.5)  # hover before the first
        assert torch.equal(applied[t], want), t


def test_noise_changes_the_observation_but_not_the_true_state_or_the_reward():
    kwargs = {"initial_attitude_deg": (10.0, -5.0, 3.0), "seed": 7}
    clean = QuadrotorAttitudeEnv(N, **kwargs)
    noisy = QuadrotorAttitudeEnv(
        N,
        nonideal=NonidealParams(noise_attitude_deg=1.0, noise_rates_deg=5.0, bias_attitude_deg=1.0),
        **kwargs,
    )
    actions = [torch.full((N, 4), 0.5) + 0.05 * torch.randn(N, 4) for _ in range(20)]
    a, b = _steps(clean, actions), _steps(noisy, actions)
    for x, y in zip(a, b, strict=True):
        for key in (keys.ATTITUDE, keys.RATES, "reward", "terminated"):
            assert torch.equal(x.get(key), y.get(key)), key
        assert not torch.allclose(x.get(keys.OBSERVATION), y.get(keys.OBSERVATION))
        # the observation is the measured state, normalised like the true one
        obs = y.get(keys.OBSERVATION)
        m_err = y.get(keys.MEASURED_ATTITUDE) - y.get(keys.DESIRED_ATTITUDE)
        assert torch.allclose(obs[:, :3] * clean.params.angle_limit, m_err, atol=1e-6)


def test_the_pd_law_reads_the_measured_state():
    from quadrl.controllers.pd import PDController

    env = QuadrotorAttitudeEnv(
        N, nonideal=NonidealParams(bias_attitude_deg=5.0), initial_attitude_deg=(0, 0, 0), seed=0
    )
    td = env.reset()
    pd = PDController("param_iii")
    biased = pd(td.clone()).get("action")
    truth = pd(td.clone().exclude(keys.MEASURED_ATTITUDE, keys.MEASURED_RATES)).get("action")
    assert not torch.allclose(biased, truth)  # zero true error: only the bias moves it


def test_disturbance_torque_appears_in_the_angular_acceleration():
    p = QuadrotorParams()
    env = QuadrotorAttitudeEnv(
        N,
        nonideal=NonidealParams(disturbance_torque=0.1),
        initial_attitude_deg=(0.0, 0.0, 0.0),
        privileged=True,
        seed=0,
    )
    td = env.reset()
    torque = td.get(keys.DISTURBANCE_TORQUE)
    authority = torch.tensor([[0.31 * 0.000572 * 1e4] * 2 + [0.000172 * 1e4]])
    assert torch.all((torque / authority).abs() <= 0.1)
    assert float((torque / authority).abs().max()) > 0.05
    # hover throttle: the rotors' torques cancel, so after one Euler step rates = dt tau / I
    nxt = _steps(env, [torch.full((N, 4), 0.5)], td)[0]
    inertia = torch.tensor([p.inertia_x, p.inertia_y, p.inertia_z])
    assert torch.allclose(nxt.get(keys.RATES), 0.02 * torque / inertia, rtol=1e-4, atol=1e-7)
    assert torch.equal(nxt.get(keys.DISTURBANCE_TORQUE), torque)  # constant per episode
    layout = env.privileged_layout()
    i = layout.index("disturbance_x")
    assert torch.allclose(nxt.get(keys.PRIVILEGED)[:, i : i + 3], torque / authority, atol=1e-5)


def test_randomised_draws_lie_in_their_ranges_and_partial_reset_redraws_only_reset_envs():
    ranges = {
        "arm_length": (0.1, 1.2),
        "inertia_x": (0.004, 0.016, "log_uniform"),
        "motor_tau_rise": (0.01, 0.05),
        "command_delay": (0, 2),
        "noise_rates_deg": (0.5, 1.0),
    }
    env = QuadrotorAttitudeEnv(256, randomize=ranges, seed=3)
    env.reset()
    before = {k: env.per_env_params[k].clone() for k in ranges}
    for name, (low, high, *_) in ranges.items():
        v = before[name]
        assert float(v.min()) >= low and float(v.max()) <= high, name
        assert float(v.max() - v.min()) > 0.5 * (high - low), name  # spread, not constant
    assert set(before["command_delay"].tolist()) == {0.0, 1.0, 2.0}
    logs = before["inertia_x"].log()  # log-uniform: the median is the geometric mean
    assert float(logs.median()) == pytest.approx(math.log(0.008), abs=0.15)
    # the draw reaches the dynamics and the models
    assert torch.allclose(env.arm_length.double(), before["arm_length"].to(torch.float32).double())
    assert torch.equal(env.models.delay_steps, before["command_delay"].long())
    mask = torch.zeros(256, 1, dtype=torch.bool)
    mask[::3] = True
    env.reset(TensorDict({"_reset": mask}, batch_size=[256]))
    for name in ranges:
        after = env.per_env_params[name]
        keep = ~mask.squeeze(-1)
        assert torch.equal(after[keep], before[name][keep]), name
        changed = (after[~keep] != before[name][~keep]).double().mean()
        assert changed > 0.3, name  # delay draws repeat by chance (3 values)


def test_asymmetric_critic_reads_the_parameters_and_the_actor_does_not():
    env = QuadrotorAttitudeEnv(N, privileged=True, randomize={"arm_length": (0.1, 1.2)}, seed=0)
    obs_dim, priv_dim = input_dims(env)
    assert priv_dim == len(env.privileged_layout())
    actor = build_actor(env.action_spec, obs_dim)
    critic = build_critic(obs_dim, privileged_dim=priv_dim)
    assert keys.PRIVILEGED in critic.in_keys and keys.PRIVILEGED not in actor.in_keys
    td = env.reset()
    arm = env.privileged_layout().index("arm_length")
    assert torch.allclose(
        td.get(keys.PRIVILEGED)[:, arm], env.per_env_params["arm_length"].float() / 0.31 - 1
    )
    other = td.clone()
    other.set(keys.PRIVILEGED, td.get(keys.PRIVILEGED) + 1.0)
    torch.manual_seed(0)
    a1 = actor(td.clone()).get(keys.LOC)
    a2 = actor(other.clone()).get(keys.LOC)
    assert torch.equal(a1, a2)
    v1, v2 = critic(td.clone()).get("state_value"), critic(other).get("state_value")
    assert not torch.allclose(v1, v2)


def test_models_off_is_the_paper_model_bit_for_bit():
    kwargs = {"initial_attitude_deg": (20.0, -10.0, 5.0), "seed": 2}
    a = QuadrotorAttitudeEnv(N, **kwargs)
    b = QuadrotorAttitudeEnv(N, nonideal=NonidealParams(), **kwargs)
    assert a.plain and b.plain
    acts = [torch.rand(N, 4) for _ in range(5)]
    for x, y in zip(_steps(a, acts), _steps(b, acts), strict=True):
        assert set(x.keys()) == set(y.keys())
        assert (x == y).all()
    assert keys.MEASURED_ATTITUDE not in a.observation_spec


def test_observed_action_is_the_centred_commanded_throttle():
    env = QuadrotorAttitudeEnv(
        2, observe_action=True, nonideal=NonidealParams(command_delay=1), seed=0
    )
    td = env.reset()
    assert torch.allclose(td.get(keys.OBSERVATION)[:, 6:], torch.zeros(2, 4))  # hover
    cmd = torch.tensor([[0.2, 0.4, 0.6, 1.0]] * 2)
    nxt = _steps(env, [cmd], td)[0]
    assert torch.allclose(nxt.get(keys.OBSERVATION)[:, 6:], 2 * cmd - 1)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"randomize": {"motor_tau_rise": (-0.1, 0.1)}}, "motor_tau_rise"),
        ({"randomize": {"inertia_x": (0.0, 0.01, "log_uniform")}}, "log_uniform needs low > 0"),
        ({"randomize": {"arm_length": (0.1, 0.2, "gauss")}}, "dist must be one of"),
        # whole numbers are drawn uniformly: a log-uniform command delay was silently uniform
        ({"randomize": {"command_delay": (1, 4, "log_uniform")}}, "dist must be 'uniform'"),
        ({"nonideal": NonidealParams(command_delay=torch.ones(3))}, "nonideal.command_delay"),
    ],
)
def test_bad_model_and_randomisation_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        QuadrotorAttitudeEnv(4, **kwargs)


def test_hover_penalty_charges_the_collective_offset_from_each_envs_hover_throttle():
    kwargs = {"initial_attitude_deg": (5.0, 0.0, 0.0), "seed": 0}
    lift = torch.tensor([2.0, 1.6])  # hover throttles 0.5 and 0.4
    plain = QuadrotorAttitudeEnv(2, params=QuadrotorParams(total_lift=lift), **kwargs)
    charged = QuadrotorAttitudeEnv(
        2, params=QuadrotorParams(total_lift=lift), hover_penalty=0.2, **kwargs
    )
    check_env_specs(charged)
    # means 0.5 and 0.8 (the last rotor's 1.4 saturates to 1): offsets 0 and 0.4
    a = torch.tensor([[0.6, 0.5, 0.5, 0.4], [0.7, 0.7, 0.8, 1.4]])
    x, y = _steps(plain, [a]), _steps(charged, [a])
    want = torch.tensor([[0.0], [0.2 * 0.4]])
    assert torch.allclose(x[0]["reward"] - y[0]["reward"], want, atol=1e-6)
    assert torch.equal(x[0][keys.ATTITUDE], y[0][keys.ATTITUDE])
    assert charged.worst_step_reward == pytest.approx(plain.worst_step_reward + 0.2)
    with pytest.raises(ValueError, match="hover_penalty"):
        QuadrotorAttitudeEnv(2, hover_penalty=-0.1)


def test_action_rate_penalty_charges_the_throttle_change():
    kwargs = {"initial_attitude_deg": (5.0, 0.0, 0.0), "seed": 0}
    plain = QuadrotorAttitudeEnv(2, **kwargs)
    charged = QuadrotorAttitudeEnv(2, action_rate_penalty=0.1, **kwargs)
    check_env_specs(charged)
    a1 = torch.tensor([[0.6, 0.5, 0.5, 0.4]] * 2)  # |change| from hover: 0.2 in total
    a2 = torch.tensor([[0.6, 0.5, 0.5, 0.4], [0.0, 1.0, 0.5, 0.5]])  # 0 and 0.6 + 0.5 + 0.1
    x, y = _steps(plain, [a1, a2]), _steps(charged, [a1, a2])
    assert torch.allclose(x[0]["reward"] - y[0]["reward"], torch.full((2, 1), 0.02), atol=1e-6)
    want = torch.tensor([[0.0], [0.1 * (0.6 + 0.5 + 0.0 + 0.1)]])
    assert torch.allclose(x[1]["reward"] - y[1]["reward"], want, atol=1e-6)
    assert torch.equal(x[1][keys.ATTITUDE], y[1][keys.ATTITUDE])
    # crashing is still never better: the worst step includes the largest change
    assert charged.worst_step_reward == pytest.approx(plain.worst_step_reward + 0.4)


def test_the_dynamics_see_the_delayed_and_lagged_throttle():
    # an env with per-env lag and delay, and the paper's env stepped with the throttles
    # the first one reports as applied, fly the same trajectory: the applied throttle is
    # what enters Eq. (3), not the command
    kwargs = {"initial_attitude_deg": (10.0, -5.0, 3.0), "seed": 0, "dtype": torch.float64}
    models = NonidealParams(
        motor_tau_rise=torch.tensor([0.0, 0.03, 0.08]),
        motor_tau_fall=torch.tensor([0.05, 0.0, 0.12]),
        command_delay=torch.tensor([2.0, 0.0, 1.0]),
    )
    lagged = QuadrotorAttitudeEnv(3, nonideal=models, **kwargs)
    plain = QuadrotorAttitudeEnv(3, **kwargs)
    g = torch.Generator().manual_seed(3)
    cmds = [torch.rand(3, 4, generator=g, dtype=torch.float64) for _ in range(12)]
    out = _steps(lagged, cmds)
    applied = [nxt.get(keys.APPLIED_ACTION) for nxt in out]
    assert not torch.allclose(applied[-1], cmds[-1])
    for x, y in zip(out, _steps(plain, applied), strict=True):
        assert torch.equal(x.get(keys.ATTITUDE), y.get(keys.ATTITUDE))
        assert torch.equal(x.get(keys.RATES), y.get(keys.RATES))


def test_termination_reads_the_true_attitude_not_the_measured_one():
    # 44 deg of roll at hover stays inside the 45 deg envelope; a +-5 deg bias puts the
    # measured roll outside it for some envs, which must not end their episodes
    kwargs = {"initial_attitude_deg": (44.0, 0.0, 0.0), "seed": 1}
    env = QuadrotorAttitudeEnv(16, nonideal=NonidealParams(bias_attitude_deg=5.0), **kwargs)
    out = _steps(env, [torch.full((16, 4), 0.5)] * 3)
    for nxt in out:
        assert bool((nxt.get(keys.MEASURED_ATTITUDE)[:, 0] > 45.0 * math.pi / 180).any())
        assert not bool(nxt.get("terminated").any())
        assert bool((nxt.get(keys.ATTITUDE).abs() < 45.0 * math.pi / 180).all())


def test_torque_impulses_reach_the_rates_inside_their_range():
    # probability 1: every step gets a fresh kick uniform in +-0.1 x authority per axis;
    # from rest at hover the rate change of a step is dt tau / I
    p = QuadrotorParams()
    env = QuadrotorAttitudeEnv(
        64,
        nonideal=NonidealParams(impulse_prob=1.0, impulse_torque=0.1),
        initial_attitude_deg=(0.0, 0.0, 0.0),
        seed=0,
        dtype=torch.float64,
    )
    td = env.reset()
    inertia = torch.tensor([p.inertia_x, p.inertia_y, p.inertia_z], dtype=torch.float64)
    authority = torch.tensor([0.31 * 0.000572 * 1e4] * 2 + [0.000172 * 1e4], dtype=torch.float64)
    nxt = _steps(env, [torch.full((64, 4), 0.5, dtype=torch.float64)], td)[0]
    kick = nxt.get(keys.RATES) * inertia / 0.02 / authority  # the torque as a fraction
    assert float(kick.abs().max()) <= 0.1 + 1e-9
    assert float(kick.abs().max()) > 0.09 and float(kick.abs().min()) > 0
    assert bool((kick > 0).any()) and bool((kick < 0).any())
