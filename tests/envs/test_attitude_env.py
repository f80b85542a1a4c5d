"""QuadrotorAttitudeEnv: specs, reward, batch independence, partial reset, seeding, bad input."""

from __future__ import annotations

import math
import re

import pytest
import torch
from torchrl.envs import TransformedEnv, check_env_specs
from torchrl.envs.utils import step_mdp

from quadrl import keys
from quadrl.controllers import PDController
from quadrl.dynamics import QuadrotorParams
from quadrl.envs import QuadrotorAttitudeEnv
from quadrl.transforms import StabilityAugmentationTransform

STATE_KEYS = [keys.ATTITUDE, keys.RATES, keys.OBSERVATION, keys.STEP_COUNT, keys.ARM_LENGTH]


def fixed(action: torch.Tensor):
    def policy(td):
        return td.set("action", action.clone())

    return policy


# ---------------------------------------------------------------- specs
@pytest.mark.parametrize("num_envs", [1, 1024])
@pytest.mark.parametrize("sas", [False, True], ids=["bare", "sas"])
def test_check_env_specs(num_envs, sas):
    env = QuadrotorAttitudeEnv(num_envs, seed=0, init_rate_range_deg=30.0)
    if sas:
        env = TransformedEnv(env, StabilityAugmentationTransform("param_iii"))
    check_env_specs(env, seed=0)
    assert env.batch_size == (num_envs,)
    assert env.action_spec.shape == (num_envs, 4)


def test_specs_with_randomized_params_and_targets():
    env = QuadrotorAttitudeEnv(
        64, seed=0, randomize={"arm_length": (0.2, 0.6)}, desired_attitude_range_deg=10.0
    )
    check_env_specs(env, seed=0)


# ---------------------------------------------------------------- one step by hand
def test_one_step_reward_observation_by_hand():
    env = QuadrotorAttitudeEnv(
        1, initial_attitude_deg=(10.0, -20.0, 5.0), desired_attitude_deg=(2.0, 3.0, -4.0)
    )
    td = env.reset()
    td.set(keys.RATES, torch.tensor([[0.5, -1.0, 2.0]]))
    a = torch.tensor([[0.3, 0.6, 0.4, 0.7]])
    out = env.step(td.set("action", a))["next"]
    p = QuadrotorParams()
    att = torch.deg2rad(torch.tensor([10.0, -20.0, 5.0])) + p.dt * torch.tensor([0.5, -1.0, 2.0])
    err = att - torch.deg2rad(torch.tensor([2.0, 3.0, -4.0]))
    rates = out[keys.RATES][0]
    torch.testing.assert_close(out[keys.ATTITUDE][0], att)
    expected_reward = -err.norm() - 0.01 * rates.square().sum()  # Eq. 18
    torch.testing.assert_close(out["reward"][0, 0], expected_reward)
    obs = torch.cat((err / p.angle_limit, rates / p.rate_limit))
    torch.testing.assert_close(out[keys.OBSERVATION][0], obs)
    assert torch.equal(out[keys.APPLIED_ACTION], a)
    assert out[keys.STEP_COUNT].item() == 1
    assert out[keys.ARM_LENGTH].item() == pytest.approx(0.31)


def test_actions_outside_unit_interval_saturate():
    env = QuadrotorAttitudeEnv(1, initial_attitude_deg=(0.0, 0.0, 0.0))
    td = env.reset().set("action", torch.tensor([[1.5, -0.5, 0.2, 7.0]]))
    out = env.step(td)
    assert out["next", keys.APPLIED_ACTION].tolist() == [[1.0, 0.0, pytest.approx(0.2), 1.0]]
    assert torch.equal(out["action"], torch.tensor([[1.5, -0.5, 0.2, 7.0]]))  # as sent


def test_terminates_outside_envelope():
    env = QuadrotorAttitudeEnv(
        3, initial_attitude_deg=[[0.0, 0.0, 44.0], [0.0, -44.0, 0.0], [44.0, 0.0, 0.0]]
    )
    td = env.reset()
    # 1 rad/s for 0.02 s adds 1.15 deg: envs 0 and 1 leave the envelope (yaw +, pitch -),
    # env 2 turns back inside.
    td.set(keys.RATES, torch.tensor([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]]))
    out = env.step(td.set("action", torch.full((3, 4), 0.5)))["next"]
    assert out["terminated"][:, 0].tolist() == [True, True, False]
    assert out["done"][:, 0].tolist() == [True, True, False]
    assert out["truncated"][:, 0].tolist() == [False, False, False]


def test_truncates_at_episode_length():
    env = QuadrotorAttitudeEnv(2, initial_attitude_deg=(5.0, 5.0, 5.0), episode_length_s=1.0)
    ro = env.rollout(60, fixed(torch.full((2, 4), 0.5)), break_when_any_done=False)
    done = ro["next", "done"][0, :, 0]
    assert done.nonzero().flatten().tolist() == [49]  # 1 s / 0.02 s = 50 steps
    assert ro["next", "truncated"][0, 49].item() and not ro["next", "terminated"][0, 49].item()
    assert ro[keys.STEP_COUNT][0, 50].item() == 0


# ---------------------------------------------------------------- batch independence
def _per_env_params(n: int, k: int, single: QuadrotorParams) -> QuadrotorParams:
    g = torch.Generator().manual_seed(5)

    def vary(value: float, spread: float) -> torch.Tensor:
        t = value * (1.0 + spread * (torch.rand(n, generator=g) - 0.5))
        t[k] = value
        return t

    return single.replace(
        arm_length=vary(single.arm_length, 1.5),
        inertia_x=vary(single.inertia_x, 0.5),
        inertia_z=vary(single.inertia_z, 0.5),
        rotor_inertia=vary(single.rotor_inertia, 0.5),
        drag_y=vary(single.drag_y, 0.5),
        total_lift=vary(single.total_lift, 0.2),
    )


@pytest.mark.parametrize("sas", [False, True], ids=["bare+pd", "sas+residual"])
def test_single_env_trajectory_is_identical_alone_and_in_a_batch_of_1024(sas):
    n, k, steps = 1024, 517, 120
    single = QuadrotorParams(arm_length=0.45, inertia_x=0.009, total_lift=1.8, rotor_inertia=0.006)
    batched = _per_env_params(n, k, single)
    att0 = torch.rand(n, 3, generator=torch.Generator().manual_seed(6)) * 60.0 - 30.0
    att0[k] = torch.tensor([-30.0, 20.0, -10.0])
    # The lone env gets row k of the batch's parameters, in the same representation
    # (scalar vs tensor representations: see the next test).
    row_k = single.replace(
        **{
            f: getattr(batched, f)[k : k + 1]
            for f in QuadrotorParams.physical_fields()
            if isinstance(getattr(batched, f), torch.Tensor)
        }
    )
    env_1 = QuadrotorAttitudeEnv(1, params=row_k, initial_attitude_deg=att0[k], seed=1)
    env_n = QuadrotorAttitudeEnv(n, params=batched, initial_attitude_deg=att0, seed=1)
    assert torch.equal(env_n.arm_length[k], torch.tensor(0.45))
    assert not torch.equal(env_n.arm_length, torch.full((n,), 0.45))
    if sas:
        env_1 = TransformedEnv(env_1, StabilityAugmentationTransform("param_ii"))
        env_n = TransformedEnv(env_n, StabilityAugmentationTransform("param_ii"))
        residual = torch.linspace(-0.1, 0.1, 4)
        pol_1, pol_n = fixed(residual.expand(1, 4)), fixed(residual.expand(n, 4))
    else:
        pol_1 = PDController("param_ii", total_lift=env_1.total_lift)
        pol_n = PDController("param_ii", total_lift=env_n.total_lift)
    ro_1 = env_1.rollout(steps, pol_1, break_when_any_done=False)
    ro_n = env_n.rollout(steps, pol_n, break_when_any_done=False)
    assert ro_1.shape == (1, steps) and ro_n.shape == (n, steps)
    for key in [*STATE_KEYS, "action", ("next", keys.APPLIED_ACTION), ("next", "reward"),
                ("next", keys.ATTITUDE), ("next", keys.RATES), ("next", "done")]:  # fmt: skip
        assert torch.equal(ro_1[key][0], ro_n[key][k]), key
    # the other airframes really did fly differently
    assert not torch.equal(ro_n["next", keys.ATTITUDE][k], ro_n["next", keys.ATTITUDE][k + 1])


def test_scalar_and_per_env_params_give_the_same_trajectory():
    # The same airframe as plain floats and as (N,) float64 tensors (the same numbers) must
    # fly bit for bit alike: how a config spells a value must not change the physics.
    single = QuadrotorParams(arm_length=0.45, inertia_x=0.009, total_lift=1.8, rotor_inertia=0.006)
    as_tensors = single.replace(
        **{
            f: torch.full((4,), float(getattr(single, f)), dtype=torch.float64)
            for f in QuadrotorParams.physical_fields()
        }
    )
    ros = []
    for params in (single, as_tensors):
        env = QuadrotorAttitudeEnv(4, params=params, initial_attitude_deg=(-30.0, 20.0, -10.0))
        pd = PDController("param_ii", total_lift=1.8)
        ros.append(env.rollout(100, pd, break_when_any_done=False))
    assert torch.equal(ros[0]["next", keys.ATTITUDE], ros[1]["next", keys.ATTITUDE])
    assert torch.equal(ros[0]["next", keys.RATES], ros[1]["next", keys.RATES])


# ---------------------------------------------------------------- partial reset
RANDOMIZE = {"arm_length": (0.2, 0.6), "inertia_x": (0.006, 0.012), "total_lift": (1.6, 2.4)}


def _run(env, td, steps):
    for _ in range(steps):
        td = step_mdp(env.step(PDController("param_iii", total_lift=env.total_lift)(td)))
    return td


def test_partial_reset_touches_only_the_done_envs():
    n = 8
    make = lambda: QuadrotorAttitudeEnv(  # noqa: E731
        n, seed=3, randomize=RANDOMIZE, init_rate_range_deg=20.0
    )
    env, twin = make(), make()
    td = _run(env, env.reset(), 10)
    td_twin = _run(twin, twin.reset(), 10)
    before = td.clone()
    params_before = {k: v.clone() for k, v in env.per_env_params.items()}
    gain_before = env.coefficients.roll_gain.clone()

    mask = torch.zeros(n, 1, dtype=torch.bool)
    mask[[1, 5]] = True
    td.set("_reset", mask)
    td = env.reset(td)
    hit, kept = mask[:, 0], ~mask[:, 0]
    for key in STATE_KEYS:
        assert torch.equal(td[key][kept], before[key][kept]), key
    assert (td[keys.STEP_COUNT][hit] == 0).all()
    assert (td[keys.STEP_COUNT][kept] == 10).all()
    assert (td[keys.ATTITUDE][hit] != before[keys.ATTITUDE][hit]).all()
    for name in RANDOMIZE:
        assert torch.equal(env.per_env_params[name][kept], params_before[name][kept]), name
        assert (env.per_env_params[name][hit] != params_before[name][hit]).all(), name
    low, high = RANDOMIZE["arm_length"]
    assert ((env.arm_length >= low) & (env.arm_length <= high)).all()
    assert torch.equal(env.coefficients.roll_gain[kept], gain_before[kept])
    assert (env.coefficients.roll_gain[hit] != gain_before[hit]).all()
    torch.testing.assert_close(td[keys.ARM_LENGTH][:, 0], env.arm_length.float())
    # untouched airframes fly on exactly as the twin env that was never reset
    td = _run(env, td, 15)
    td_twin = _run(twin, td_twin, 15)
    for key in (keys.ATTITUDE, keys.RATES, keys.STEP_COUNT):
        assert torch.equal(td[key][kept], td_twin[key][kept]), key
        assert not torch.equal(td[key][hit], td_twin[key][hit]), key


def test_auto_reset_in_rollout_resets_only_the_crashed_env():
    # env 0 is pushed out of the envelope by full roll torque; env 1 hovers level.
    env = QuadrotorAttitudeEnv(
        2, initial_attitude_deg=[[30.0, 0.0, 0.0], [5.0, 0.0, 0.0]], episode_length_s=10.0
    )
    action = torch.tensor([[0.5, 0.0, 0.5, 1.0], [0.5, 0.5, 0.5, 0.5]])
    ro = env.rollout(30, fixed(action), break_when_any_done=False)
    crash = ro["next", "terminated"][0, :, 0].nonzero().flatten().tolist()
    assert crash and crash[0] < 10
    j = crash[0]
    assert ro[keys.STEP_COUNT][0, j + 1].item() == 0  # env 0 starts over
    assert ro[keys.ATTITUDE][0, j + 1].tolist() == pytest.approx([math.radians(30.0), 0.0, 0.0])
    assert ro[keys.STEP_COUNT][1, :, 0].tolist() == list(range(30))  # env 1 never reset
    assert torch.allclose(ro["next", keys.ATTITUDE][1], torch.deg2rad(torch.tensor([5.0, 0, 0])))


# ---------------------------------------------------------------- seeding
def _seeded_rollout(seed: int, reseed: int | None = None):
    env = QuadrotorAttitudeEnv(
        16,
        seed=seed,
        randomize=RANDOMIZE,
        init_rate_range_deg=30.0,
        desired_attitude_range_deg=10.0,
        episode_length_s=0.4,  # 20 steps: the 50-step rollout crosses two auto-resets
    )
    if reseed is not None:
        env.set_seed(reseed)
    pd = PDController("param_iii")
    return env.rollout(50, pd, break_when_any_done=False)


def test_same_seed_gives_identical_rollouts():
    a, b = _seeded_rollout(7), _seeded_rollout(7)
    assert (a == b).all()
    c = _seeded_rollout(123, reseed=7)
    assert (a == c).all()


def test_different_seeds_differ():
    a, b = _seeded_rollout(7), _seeded_rollout(8)
    for key in (keys.ATTITUDE, keys.RATES, keys.DESIRED_ATTITUDE, keys.ARM_LENGTH):
        assert not torch.equal(a[key], b[key]), key
        # the difference survives the auto-resets at steps 20 and 40
        assert not torch.equal(a[key][:, 45], b[key][:, 45]), key


# ---------------------------------------------------------------- bad input
@pytest.fixture
def env4():
    return QuadrotorAttitudeEnv(4, seed=0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_action_raises(env4, bad):
    td = env4.reset()
    action = torch.full((4, 4), 0.5)
    action[2, 1] = bad
    with pytest.raises(ValueError, match=re.escape("action contains NaN or inf (env indices [2])")):
        env4.step(td.set("action", action))


@pytest.mark.parametrize("shape", [(4, 3), (4, 1), (4, 5), (4, 4, 1)])
def test_wrong_shape_action_raises(env4, shape):
    td = env4.reset()
    with pytest.raises(
        ValueError, match=re.escape(f"must have shape (num_envs=4, 4), got {shape}")
    ):
        env4.step(td.set("action", torch.full(shape, 0.5)))


BAD_ARGS = [
    (
        {"initial_attitude_deg": (46.0, 0.0, 0.0)},
        "initial_attitude_deg=(46.0, 0.0, 0.0) is invalid: "
        "expected finite angles inside the +-45 deg envelope",
    ),
    (
        {"initial_attitude_deg": (0.0, -50.0, 0.0)},
        "initial_attitude_deg=(0.0, -50.0, 0.0) is invalid",
    ),
    (
        {"initial_attitude_deg": (0.0, 0.0)},
        "initial_attitude_deg must have shape (3,) or (num_envs=4, 3), got (2,)",
    ),
    (
        {"initial_attitude_deg": (math.nan, 0.0, 0.0)},
        "initial_attitude_deg=(nan, 0.0, 0.0) is invalid: expected finite angles",
    ),
    (
        {"init_attitude_range_deg": 50.0},
        "init_attitude_range_deg=50.0 is invalid: expected finite values in [0, 45] deg",
    ),
    (
        {"init_attitude_range_deg": -1.0},
        "init_attitude_range_deg=-1.0 is invalid: expected finite values in [0, 45] deg",
    ),
    (
        {"desired_attitude_deg": (0.0, 0.0, 90.0)},
        "desired_attitude_deg=(0.0, 0.0, 90.0) is invalid: "
        "expected finite angles inside the +-45 deg envelope",
    ),
    (
        {"randomize": {"arm_lenght": (0.2, 0.6)}},
        "randomize: unknown parameter 'arm_lenght'",
    ),
    (
        {"randomize": {"dt": (0.01, 0.02)}},
        "randomize: unknown parameter 'dt'",
    ),
    (
        {"randomize": {"arm_length": (0.6, 0.2)}},
        "randomize['arm_length'] needs finite low <= high, got (0.6, 0.2)",
    ),
    (
        {"randomize": {"inertia_x": (-0.01, 0.01)}},
        "inertia_x must be > 0.0, got -0.01",
    ),
    (
        {"params": QuadrotorParams(arm_length=torch.full((3,), 0.3))},
        "params hold per-env tensors of length 3, but num_envs=4",
    ),
    (
        {"alpha": -1.0},
        "alpha=-1.0 is invalid: expected a finite number >= 0",
    ),
    (
        {"termination_penalty": math.nan},
        "termination_penalty=nan is invalid: expected a finite number >= 0",
    ),
    (
        {"episode_length_s": 0.0},
        "episode_length_s=0.0 is invalid: expected a finite number > 0",
    ),
]


@pytest.mark.parametrize(("kwargs", "match"), BAD_ARGS)
def test_bad_constructor_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=re.escape(match)):
        QuadrotorAttitudeEnv(4, **kwargs)


@pytest.mark.parametrize("num_envs", [0, -1, 2.0, True])
def test_bad_num_envs_raises(num_envs):
    with pytest.raises(
        ValueError, match=re.escape(f"num_envs={num_envs!r} is invalid: expected an int >= 1")
    ):
        QuadrotorAttitudeEnv(num_envs)


def test_unknown_randomize_key_lists_the_valid_ones():
    with pytest.raises(ValueError, match="expected one of .*'arm_length'.*'total_lift'"):
        QuadrotorAttitudeEnv(2, randomize={"mass": (1.0, 2.0)})


# ---------------------------------------------------------------- device
def _deterministic_rollout(device, sas: bool):
    n = 256
    att0 = torch.rand(n, 3, generator=torch.Generator().manual_seed(0)) * 80.0 - 40.0
    arm = torch.linspace(0.1, 1.2, n)
    env = QuadrotorAttitudeEnv(
        n, device=device, params=QuadrotorParams(arm_length=arm), initial_attitude_deg=att0
    )
    if sas:
        env = TransformedEnv(env, StabilityAugmentationTransform("param_iii"))
        policy = fixed(torch.full((n, 4), 0.02, device=device))
    else:
        policy = PDController("param_iii")
    return env.rollout(150, policy, break_when_any_done=False)


@pytest.mark.gpu
@pytest.mark.parametrize("sas", [False, True], ids=["bare+pd", "sas"])
def test_same_rollout_on_cuda_and_cpu(cuda_device, sas):
    gpu = _deterministic_rollout(cuda_device, sas)
    cpu = _deterministic_rollout("cpu", sas)
    assert gpu[keys.ATTITUDE].device.type == "cuda"
    assert gpu["next", "reward"].device.type == "cuda"
    for key in (("next", keys.ATTITUDE), ("next", keys.RATES), ("next", "reward")):
        torch.testing.assert_close(gpu[key].cpu(), cpu[key], rtol=1e-4, atol=1e-4)


@pytest.mark.gpu
def test_specs_and_randomized_reset_on_cuda(cuda_device):
    env = QuadrotorAttitudeEnv(
        1024, device=cuda_device, seed=0, randomize=RANDOMIZE, init_rate_range_deg=30.0
    )
    check_env_specs(env, seed=0)
    tenv = TransformedEnv(env, StabilityAugmentationTransform("param_iii"))
    check_env_specs(tenv, seed=0)
    ro = tenv.rollout(50, break_when_any_done=False)
    assert ro.device.type == "cuda" and env.coefficients.roll_gain.device.type == "cuda"
    assert torch.isfinite(ro["next", keys.ATTITUDE]).all()


def test_staggered_starts_spread_episode_ends_over_steps():
    # 512 envs, 1 s episodes (50 steps), hover throttle so that nobody crashes: without
    # staggering every env truncates on the same step; with it, no step sees more than a
    # small fraction of the episode ends, in the first episodes and in the later ones.
    from quadrl.envs import QuadrotorAttitudeEnv as Env

    def truncations(stagger: bool) -> torch.Tensor:
        env = Env(
            512,
            episode_length_s=1.0,
            init_attitude_range_deg=0.0,
            stagger_start=stagger,
            seed=3,
        )
        td = env.reset()
        out = []
        for _ in range(150):
            td["action"] = torch.full((512, 4), 0.5)
            stepped, td = env.step_and_maybe_reset(td)
            out.append(int(stepped["next", "truncated"].sum()))
        return torch.tensor(out)

    plain, spread = truncations(False), truncations(True)
    assert int(plain.max()) == 512  # all together
    assert int(spread.sum()) >= 2 * 512  # every env still ends an episode every 50 steps
    assert int(spread.max()) <= 0.06 * 512, spread.max()  # uniform: about 512 / 50 per step
    assert int((spread > 0).sum()) >= 100


@pytest.mark.parametrize(
    "env_dtype, action_dtype", [(torch.float32, torch.float64), (torch.float64, torch.float32)]
)
@pytest.mark.parametrize("sas", [False, True])
def test_an_action_of_another_dtype_is_applied_in_the_envs_dtype(env_dtype, action_dtype, sas):
    # every floating entry keeps the env's dtype (its specs'), and the step equals the one
    # with the action converted beforehand
    def step(action):
        env = QuadrotorAttitudeEnv(num_envs=3, dtype=env_dtype, seed=5)
        if sas:
            env.fuse_sas(StabilityAugmentationTransform("param_iii"))
        td = env.reset()
        return env.step(td.set("action", action))["next"]

    action = torch.tensor([[0.2, -0.1, 0.05, 1.3]] * 3, dtype=action_dtype)
    out, ref = step(action), step(action.to(env_dtype))
    for key, value in out.items(True, True):
        if value.is_floating_point():
            assert value.dtype == env_dtype, key
            assert torch.equal(value, ref[key]), key
