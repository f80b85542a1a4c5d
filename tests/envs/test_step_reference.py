"""The env's step and reset against the pre-issue-8 implementation, bit for bit.

:class:`ReferenceEnv` keeps, verbatim, the reset, the step and the dynamics (Eq. 3 with
Python-float coefficients, Eq. 4, Eq. 18) as they were before the per-step cost was cut
(quadrl ``22144df``). Collected batches of the current env and of the reference, same seed,
same actions, must be equal in every bit of every entry (``-0.0`` against ``0.0``
included), through partial resets, staggered starts, randomised airframes, the fused SAS
law and the non-ideal models. With ``info_keys=False`` the batch lacks exactly
``"arm_length"``, ``"applied_action"`` and, with a fixed target, ``"desired_attitude"``,
and every other entry is the same. The last section holds the bare env (the reward sum
fused, its own partial reset) to TorchRL's ``RewardSum`` transform and partial reset.
"""

from __future__ import annotations

from typing import Any

import pytest
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import Compose, RewardSum, TransformedEnv

from quadrl import keys
from quadrl.dynamics import DynamicsCoefficients
from quadrl.envs import QuadrotorAttitudeEnv
from quadrl.transforms import StabilityAugmentationTransform

INFO = (keys.ARM_LENGTH, keys.APPLIED_ACTION)


# ---------------------------------------------------------------- the reference (22144df)
def _angular_acceleration(rates, throttle, c, external=None):
    p, q, r = rates.unbind(-1)
    a1, a2, a3, a4 = throttle.unbind(-1)
    s1, s2, s3, s4 = throttle.sqrt().unbind(-1)
    s_d = s1 - s2 + s3 - s4
    acc_p = c.roll_gain * (a4 - a2) - c.gyro_x * q * s_d - c.drag_x * p + c.cross_x * q * r
    acc_q = c.pitch_gain * (a3 - a1) + c.gyro_y * p * s_d - c.drag_y * q + c.cross_y * p * r
    acc_r = c.yaw_gain * (a1 - a2 + a3 - a4) - c.drag_z * r + c.cross_z * p * q
    acc = torch.stack((acc_p, acc_q, acc_r), dim=-1)
    return acc if external is None else acc + external


def _integrate(attitude, rates, throttle, c, dt, rate_limit, integrator, substeps, external):
    h = dt / substeps
    for _ in range(substeps):
        if integrator == "euler":
            acc = _angular_acceleration(rates, throttle, c, external)
            attitude = attitude + h * rates
            rates = rates + h * acc
        else:
            k1a, k1r = rates, _angular_acceleration(rates, throttle, c, external)
            r2 = (rates + 0.5 * h * k1r).clamp(-rate_limit, rate_limit)
            k2r = _angular_acceleration(r2, throttle, c, external)
            r3 = (rates + 0.5 * h * k2r).clamp(-rate_limit, rate_limit)
            k3r = _angular_acceleration(r3, throttle, c, external)
            r4 = (rates + h * k3r).clamp(-rate_limit, rate_limit)
            k4r = _angular_acceleration(r4, throttle, c, external)
            attitude = attitude + (h / 6.0) * (k1a + 2.0 * r2 + 2.0 * r3 + r4)
            rates = rates + (h / 6.0) * (k1r + 2.0 * k2r + 2.0 * k3r + k4r)
        rates = rates.clamp(-rate_limit, rate_limit)
    return attitude, rates


def _transition(attitude, rates, throttle, desired, step_count, c, external, obs_scale, **kw):
    attitude, rates = _integrate(
        attitude, rates, throttle, c, kw["dt"], kw["rate_limit"], kw["integrator"],
        kw["substeps"], external,
    )  # fmt: skip
    error = attitude - desired
    reward = rates.square().sum(-1, keepdim=True).mul_(-kw["beta"])
    reward.sub_(error.norm(dim=-1, keepdim=True), alpha=kw["alpha"])
    step_count = step_count + 1
    terminated = attitude.abs().amax(-1, keepdim=True) > kw["angle_limit"]
    truncated = step_count >= kw["max_steps"]
    obs = None
    if obs_scale is not None:
        obs = torch.cat((error, rates), dim=-1).mul_(obs_scale)
    return attitude, rates, error, reward, step_count, terminated, truncated, obs


class ReferenceEnv(QuadrotorAttitudeEnv):
    """The env with the reset, step and dynamics of quadrl ``22144df``."""

    def _refresh_coefficients(self) -> None:
        super()._refresh_coefficients()
        c = self.coefficients  # then: Python floats for the scalar coefficients
        self.coefficients = DynamicsCoefficients(
            **{
                k: float(v) if isinstance(v, torch.Tensor) and v.ndim == 0 else v
                for k, v in vars(c).items()
            }
        )

    def _uniform(self, half_range, shape):
        u = torch.rand(shape, generator=self._generator, device=self.device, dtype=self.state_dtype)
        return (2.0 * u - 1.0) * half_range

    def _reset(self, tensordict, **kwargs):
        n = self.num_envs
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():  # noqa: SIM118
            mask = tensordict.get("_reset").reshape(n)
        if self.randomize:
            self._redraw(mask)
        if self.initial_attitude is not None:
            attitude = self.initial_attitude.clone()
        else:
            attitude = self._uniform(self.init_attitude_range, (n, 3))
        rates = self._uniform(self.init_rate_range, (n, 3))
        if self.desired_attitude_range is not None:
            desired = self._uniform(self.desired_attitude_range, (n, 3))
        else:
            desired = self.desired_attitude.clone()
        zeros = torch.zeros(n, 1, dtype=torch.int64, device=self.device)
        step_count = zeros
        if self.stagger_start and mask is None:
            step_count = torch.randint(
                0, self.max_steps, (n, 1), generator=self._generator, device=self.device
            )
        state = self.models.reset_state(self.total_lift / 4.0, self._generator)
        hover = (self.total_lift / 4.0).unsqueeze(-1).expand(self.num_envs, 4)
        return TensorDict(
            {
                **state,
                **self._sense(attitude, rates, desired, state, hover),
                keys.ATTITUDE: attitude,
                keys.RATES: rates,
                keys.DESIRED_ATTITUDE: desired,
                keys.ARM_LENGTH: self.arm_length.unsqueeze(-1),
                keys.STEP_COUNT: step_count,
                keys.APPLIED_ACTION: torch.zeros(n, 4, dtype=self.state_dtype, device=self.device),
                "done": zeros.bool(),
                "terminated": zeros.bool(),
                "truncated": zeros.bool(),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def advance(self, tensordict, action, saturated=False):
        if self.validate_actions:
            if action.shape != (self.num_envs, 4) or not action.is_floating_point():
                self._check_action(action)
            if not bool(torch.isfinite(action.sum())):
                self._check_action(action)
        command = action.clamp(0.0, 1.0)
        # the one change of meaning since the copy was frozen: an action of another dtype
        # (float32 into this float64 env) is applied in the env's dtype
        command = command.to(self.state_dtype)
        throttle, model_state = command, dict[Any, Any]()
        if self.models.actuated:
            throttle, model_state = self.models.actuate(tensordict, command)
        external = None
        if self.models.disturbed:
            external = self.models.external_acceleration(tensordict, self._generator)
        p = self.params
        desired = tensordict.get(keys.DESIRED_ATTITUDE)
        attitude, rates, error, reward, step_count, terminated, truncated, obs = _transition(
            tensordict.get(keys.ATTITUDE), tensordict.get(keys.RATES), throttle, desired,
            tensordict.get(keys.STEP_COUNT), self.coefficients, external,
            self._obs_scale if self._plain else None, dt=p.dt, rate_limit=p.rate_limit,
            integrator=p.integrator, substeps=p.substeps, alpha=self.alpha, beta=self.beta,
            angle_limit=p.angle_limit, max_steps=self.max_steps,
        )  # fmt: skip
        if self.action_rate_penalty > 0:
            change = (command - tensordict.get(keys.COMMANDED_ACTION)).abs().sum(-1, keepdim=True)
            reward.sub_(change, alpha=self.action_rate_penalty)
            model_state[keys.COMMANDED_ACTION] = command
        if self.hover_penalty > 0:
            offset = command.mean(-1, keepdim=True) - self.hover_throttle
            reward.sub_(offset.abs(), alpha=self.hover_penalty)
        if bool(terminated.any()):
            reward = reward - terminated * self._penalty(step_count)
        if obs is not None:
            sensed: dict[Any, Any] = {keys.OBSERVATION: obs}
        else:
            for key in (keys.DISTURBANCE_TORQUE, keys.SENSOR_BIAS):
                value = tensordict.get(key, None)
                if value is not None:
                    model_state[key] = value
            sensed = dict(self._sense(attitude, rates, desired, model_state, command))
        return TensorDict._new_unsafe(
            {
                **sensed,
                **model_state,
                keys.ATTITUDE: attitude,
                keys.RATES: rates,
                keys.DESIRED_ATTITUDE: desired,
                keys.ARM_LENGTH: tensordict.get(keys.ARM_LENGTH),
                keys.STEP_COUNT: step_count,
                keys.APPLIED_ACTION: throttle,
                "reward": reward,
                "done": terminated | truncated,
                "terminated": terminated,
                "truncated": truncated,
            },
            batch_size=self.batch_size,
            device=self.device,
        )


# ---------------------------------------------------------------- comparison
def bits(x: torch.Tensor) -> torch.Tensor:
    """The tensor's bit patterns (so that -0.0 and 0.0, or two NaNs, are told apart)."""
    if x.is_floating_point():
        return x.view({2: torch.int16, 4: torch.int32, 8: torch.int64}[x.element_size()])
    return x


def assert_bitwise_equal(a: TensorDictBase, b: TensorDictBase, leave_out=()) -> None:
    ka = set(a.keys(True, True))
    kb = set(b.keys(True, True))
    gone = {k for k in kb if (k[-1] if isinstance(k, tuple) else k) in leave_out}
    assert ka == kb - gone, ka ^ (kb - gone)
    for k in ka:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert torch.equal(bits(a[k]), bits(b[k])), k


class RandomActions:
    """A seeded policy: uniform actions in ``[low, high]`` (outside [0, 1] for throttles,
    so that the saturation acts)."""

    def __init__(self, n: int, low: float, high: float, seed: int = 1) -> None:
        self.g = torch.Generator().manual_seed(seed)
        self.n, self.low, self.high = n, low, high

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        u = torch.rand(self.n, 4, generator=self.g)
        return td.set("action", self.low + (self.high - self.low) * u)


def collect(
    cls, n: int, steps: int, sas: bool, batches: int = 2, fused: bool = True, **kwargs
) -> list:
    env = cls(n, seed=3, **kwargs)
    transforms = [RewardSum()]
    if sas and fused:
        env.fuse_sas(StabilityAugmentationTransform("param_iii"))
    elif sas:
        transforms.insert(0, StabilityAugmentationTransform("param_iii"))
    return _random_batches(TransformedEnv(env, Compose(*transforms)), n, steps, sas, batches)


def _random_batches(env, n: int, steps: int, sas: bool, batches: int) -> list:
    """``batches`` collected batches of ``steps`` steps of :class:`RandomActions` (residuals
    in +-0.5 with the SAS, throttles in [-0.2, 1.2] without)."""
    low, high = (-0.5, 0.5) if sas else (-0.2, 1.2)
    collector = Collector(
        env,
        RandomActions(n, low, high),
        frames_per_batch=n * steps,
        total_frames=n * steps * batches,
        split_trajs=False,
        track_traj_ids=False,
    )
    out = [b.clone() for b in collector]
    collector.shutdown()
    return out


CASES = {
    "paper, stagger, SAS": ({"stagger_start": True, "episode_length_s": 0.3}, True),
    "paper, throttles": ({"init_rate_range_deg": 20.0, "episode_length_s": 0.24}, False),
    "randomised airframe, targets": (
        {
            "randomize": {"arm_length": (0.2, 0.6), "inertia_x": (0.006, 0.012)},
            "desired_attitude_range_deg": 10.0,
            "stagger_start": True,
            "episode_length_s": 0.3,
        },
        True,
    ),
    "non-ideal, penalties, observed action": (
        {
            "nonideal": None,  # filled below
            "observe_action": True,
            "action_rate_penalty": 0.1,
            "hover_penalty": 0.2,
            "privileged": True,
            "episode_length_s": 0.3,
        },
        True,
    ),
    "rk4, float64": ({"dtype": torch.float64, "episode_length_s": 0.2}, False),
}


def _kwargs(name: str) -> tuple[dict, bool]:
    kwargs, sas = CASES[name]
    kwargs = dict(kwargs)
    if "nonideal" in kwargs:
        from quadrl.dynamics import NonidealParams

        kwargs["nonideal"] = NonidealParams(
            motor_tau_rise=0.03,
            motor_tau_fall=0.05,
            command_delay=2,
            noise_attitude_deg=0.5,
            bias_rates_deg=1.0,
            disturbance_torque=0.02,
            impulse_prob=0.05,
            impulse_torque=0.1,
        )
    if name.startswith("rk4"):
        from quadrl.dynamics import QuadrotorParams

        kwargs["params"] = QuadrotorParams(integrator="rk4", substeps=2)
    return kwargs, sas


@pytest.mark.parametrize("name", list(CASES))
def test_collected_batches_equal_the_reference_bit_for_bit(name):
    kwargs, sas = _kwargs(name)
    new = collect(QuadrotorAttitudeEnv, 64, 20, sas, **kwargs)
    ref = collect(ReferenceEnv, 64, 20, sas, **kwargs)
    resets = sum(int(b["next", "done"].sum()) for b in ref)
    assert resets > 0  # the partial resets are exercised
    for a, b in zip(new, ref, strict=True):
        assert_bitwise_equal(a, b)


@pytest.mark.parametrize(
    "name",
    [
        "paper, stagger, SAS",
        "randomised airframe, targets",
        "non-ideal, penalties, observed action",
    ],
)
@pytest.mark.parametrize("fused", [True, False])
def test_without_info_keys_only_the_info_entries_go(name, fused):
    kwargs, sas = _kwargs(name)
    lean = collect(QuadrotorAttitudeEnv, 64, 20, sas, fused=fused, info_keys=False, **kwargs)
    ref = collect(ReferenceEnv, 64, 20, sas, fused=fused, **kwargs)
    fixed_target = "desired_attitude_range_deg" not in kwargs
    gone = (*INFO, keys.DESIRED_ATTITUDE) if fixed_target else INFO
    for a, b in zip(lean, ref, strict=True):
        assert_bitwise_equal(a, b, leave_out=gone)


def test_info_keys_default_keeps_the_spec_and_off_drops_exactly_the_info_entries():
    ref = ReferenceEnv(4, seed=0)
    env = QuadrotorAttitudeEnv(4, seed=0)
    assert list(env.observation_spec.keys()) == list(ref.observation_spec.keys())
    assert list(env.reset().keys()) == list(ref.reset().keys())
    lean = QuadrotorAttitudeEnv(4, seed=0, info_keys=False)
    spec_keys = list(ref.observation_spec.keys())
    kept = [k for k in spec_keys if k not in (*INFO, keys.DESIRED_ATTITUDE)]
    assert list(lean.observation_spec.keys()) == kept
    moving = QuadrotorAttitudeEnv(4, seed=0, info_keys=False, desired_attitude_range_deg=5.0)
    assert keys.DESIRED_ATTITUDE in list(moving.observation_spec.keys())
    td = lean.reset()
    assert set(td.keys()) == set(kept) | {"done", "terminated", "truncated"}
    torch.testing.assert_close(lean.target(td), lean.desired_attitude)
    # an env that carries its target does not make one up for a tensordict without it
    with pytest.raises(KeyError, match="holds no 'desired_attitude'"):
        moving.target(moving.reset().exclude(keys.DESIRED_ATTITUDE))
    with pytest.raises(TypeError, match="info_keys must be a bool"):
        QuadrotorAttitudeEnv(4, info_keys=1)


def test_the_comparison_catches_a_one_ulp_change():
    """The check above can fail: the reference with one coefficient moved by one ulp, or
    with a negative zero where the env writes a positive one, is told apart."""
    kwargs, sas = _kwargs("paper, stagger, SAS")
    new = collect(QuadrotorAttitudeEnv, 64, 20, sas, **kwargs)

    class Nudged(ReferenceEnv):
        def _refresh_coefficients(self) -> None:
            super()._refresh_coefficients()
            c = vars(self.coefficients).copy()
            c["drag_x"] = float(torch.nextafter(torch.tensor(c["drag_x"]), torch.tensor(1.0)))
            self.coefficients = DynamicsCoefficients(**c)

    nudged = collect(Nudged, 64, 20, sas, **kwargs)
    with pytest.raises(AssertionError):
        for a, b in zip(new, nudged, strict=True):
            assert_bitwise_equal(a, b)
    zero = TensorDict({"x": torch.zeros(2)}, [2])
    with pytest.raises(AssertionError):
        assert_bitwise_equal(zero, TensorDict({"x": -torch.zeros(2)}, [2]))


# ---------------------------------------------------------------- the training collector
def _training_batches(algo: str, reference: bool) -> list:
    """Two batches of the training collector (``build_learner``'s env as the loop steps
    it, the bare env with the reward sum fused and its own partial reset; the collection
    policy; the loop's collector options), seed 0; ``reference``: the chain as it was, the
    base env's step, reset and dynamics those of :class:`ReferenceEnv`, every key on, in a
    ``TransformedEnv`` with TorchRL's ``RewardSum`` (so TorchRL's partial reset)."""
    from pathlib import Path

    from hydra import compose, initialize_config_dir

    from quadrl.config import register_configs
    from quadrl.envs.factory import collection_env, make_env
    from quadrl.models import collection_policy
    from quadrl.training import loop
    from quadrl.training.factory import build_learner
    from quadrl.training.run import prepare

    register_configs()
    conf = str(Path(__file__).resolve().parents[2] / "conf")
    overrides = [f"algo={algo}", "env.num_envs=64", "torch_threads=1", "env.stagger_start=true"]
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        cfg, _, _ = prepare(compose("config", overrides=overrides))
    torch.manual_seed(cfg.seed)
    learner = build_learner(cfg, torch.device("cpu"))
    env = collection_env(learner.env)  # as the loop steps it: the bare env
    assert env is learner.env.base_env
    if reference:  # then: TorchRL's RewardSum transform and TorchRL's partial reset
        env = make_env(
            cfg.env, cfg.sas, "cpu", seed=cfg.seed, gamma=cfg.algo.gamma, track_returns=False
        )
        env.append_transform(RewardSum())
        env.base_env.__class__ = ReferenceEnv
        env.base_env._refresh_coefficients()  # Python-float coefficients, as then
    torch.manual_seed(1)  # the policy's draws
    collector = Collector(
        env,
        collection_policy(learner.actor, distribution_keys=False),
        frames_per_batch=64 * 40,
        total_frames=64 * 80,
        split_trajs=False,
        auto_register_policy_transforms=False,
        **loop.collector_options(),
    )
    out = [b.clone() for b in collector]
    collector.shutdown()
    return out


@pytest.mark.parametrize("algo", ["ppo", "ppo_dwc_pd"])
def test_the_training_collector_collects_the_reference_batches(algo):
    """Same seed, the training path: every entry the lean training env writes equals the
    reference's bit for bit (policy outputs and the episode returns included)."""
    new = _training_batches(algo, reference=False)
    ref = _training_batches(algo, reference=True)
    assert sum(int(b["next", "done"].sum()) for b in ref) > 0
    for a, b in zip(new, ref, strict=True):
        assert_bitwise_equal(a, b, leave_out=(*INFO, keys.DESIRED_ATTITUDE))


# ------------------------------------- the fused reward sum and partial reset, vs TorchRL's
def collect_bare(n: int, steps: int, sas: bool, batches: int = 2, **kwargs) -> list:
    """:func:`collect`'s chain with RewardSum fused into the env and no TransformedEnv:
    the collector steps the bare env, which resets through its own ``maybe_reset``."""
    env = QuadrotorAttitudeEnv(n, seed=3, **kwargs)
    if sas:
        env.fuse_sas(StabilityAugmentationTransform("param_iii"))
    env.fuse_reward_sum(RewardSum())
    return _random_batches(env, n, steps, sas, batches)


@pytest.mark.parametrize("name", list(CASES))
def test_fused_reward_sum_and_own_reset_equal_torchrl_bit_for_bit(name):
    """The bare env (RewardSum fused, :meth:`QuadrotorAttitudeEnv.maybe_reset`) collects
    the batches of ``TransformedEnv(env, RewardSum())`` (TorchRL's transform and reset)."""
    kwargs, sas = _kwargs(name)
    bare = collect_bare(64, 20, sas, **kwargs)
    torchrl = collect(QuadrotorAttitudeEnv, 64, 20, sas, **kwargs)
    resets = sum(int(b["next", "done"].sum()) for b in torchrl)
    assert resets > 0
    for a, b in zip(bare, torchrl, strict=True):
        assert_bitwise_equal(a, b)
    returns = torchrl[-1]["next", "episode_reward"]
    assert bool((returns != 0).any()) and bool((returns != torchrl[-1]["next", "reward"]).any())


def _done_step(name: str, n: int = 32):
    """An env (reward sum fused) and a ``step_mdp`` output with some envs done and an
    ``"action"`` the reset does not write."""
    kwargs, sas = _kwargs(name)
    env = QuadrotorAttitudeEnv(n, seed=5, **kwargs)
    if sas:
        env.fuse_sas(StabilityAugmentationTransform("param_iii"))
    env.fuse_reward_sum(RewardSum())
    policy = RandomActions(n, -0.5, 0.5) if sas else RandomActions(n, -0.2, 1.2)
    td = env.reset()
    for _ in range(300):
        out, td = env.step_and_maybe_reset(policy(td))
        done = out["next", "done"]
        if 0 < int(done.sum()) < n:
            return env, env._step_mdp(out)
    raise AssertionError("no partial done in 300 steps")


@pytest.mark.parametrize("name", list(CASES))
def test_own_maybe_reset_equals_envbase_maybe_reset(name):
    """The env's ``maybe_reset`` against ``EnvBase.maybe_reset`` on the same step_mdp
    output and generator state: every entry bit for bit, the reset rows of the entries
    the reset does not write (the action) zeroed as TorchRL pads them, and the input's
    tensors untouched (a collector still holds them as the step's ``"next"``)."""
    from torchrl.envs import EnvBase

    env, td = _done_step(name)
    before = {k: v.clone() for k, v in td.items(True, True)}
    state = env._generator.get_state()
    params = {k: v.clone() for k, v in env._param_tensors.items()}
    ours = env.maybe_reset(td.clone(False))
    env._generator.set_state(state)
    env._param_tensors.update({k: v.clone() for k, v in params.items()})
    env._refresh_coefficients()
    theirs = EnvBase.maybe_reset(env, td.clone(False))
    assert_bitwise_equal(ours, theirs)
    for k, v in before.items():
        assert torch.equal(bits(td.get(k)), bits(v)), k
    done = before["done"].squeeze(-1)
    assert bool((ours["action"][done] == 0).all()) and bool((ours["action"][~done] != 0).any())
    assert not bool(ours["done"].any())
    assert bool((ours["episode_reward"][done] == 0).all())
    assert torch.equal(ours["episode_reward"][~done], before["episode_reward"][~done])


def test_maybe_reset_without_done_returns_the_input():
    env = QuadrotorAttitudeEnv(8, seed=0)
    td = env.reset()
    assert env.maybe_reset(td) is td


def test_fuse_reward_sum_refuses_what_it_cannot_absorb():
    env = QuadrotorAttitudeEnv(4, seed=0)
    with pytest.raises(TypeError, match="needs a RewardSum"):
        env.fuse_reward_sum(StabilityAugmentationTransform("param_iii"))
    with pytest.raises(ValueError, match="'reward' only"):
        env.fuse_reward_sum(RewardSum(in_keys=["other"], out_keys=["other_sum"]))
    with pytest.raises(ValueError, match="cannot write"):
        env.fuse_reward_sum(RewardSum(in_keys=["reward"], out_keys=[keys.ATTITUDE]))
    env.fuse_reward_sum(RewardSum(in_keys=["reward"], out_keys=["ret"]))
    assert env.fused_return_key == "ret" and "ret" in env.full_state_spec.keys()  # noqa: SIM118
    with pytest.raises(RuntimeError, match="already sums"):
        env.fuse_reward_sum(RewardSum())


def test_a_tensordict_without_the_sum_starts_it_at_the_reward():
    """RewardSum reads a missing running sum as 0.0; so does the fused step."""
    env = QuadrotorAttitudeEnv(8, seed=0)
    env.fuse_reward_sum(RewardSum())
    ref = TransformedEnv(QuadrotorAttitudeEnv(8, seed=0), RewardSum())
    action = torch.full((8, 4), 0.5)
    a = env.step(env.reset().exclude("episode_reward").set("action", action))
    b = ref.step(ref.reset().exclude("episode_reward").set("action", action))
    assert_bitwise_equal(a, b)


def test_collection_env_is_the_bare_env_only_when_no_transform_is_left():
    from quadrl.config import EnvConfig, SasConfig
    from quadrl.controllers.laws import get_preset
    from quadrl.envs.factory import collection_env, make_env

    g = get_preset("param_iii")
    sas = SasConfig(name="param_iii", k_p=list(g.k_p), k_d=list(g.k_d))
    for sas_cfg in (SasConfig(), sas):
        default = make_env(EnvConfig(num_envs=4), sas_cfg, seed=0)
        assert collection_env(default) is default.base_env
        assert default.base_env.fused_return_key == "episode_reward"
    unfused = make_env(EnvConfig(num_envs=4), SasConfig(**{**vars(sas), "fused": False}), seed=0)
    assert collection_env(unfused) is unfused
    history = make_env(EnvConfig(num_envs=4, history=3), sas, seed=0)
    assert collection_env(history) is history
    assert history.base_env.fused_return_key is None  # RewardSum stays in its chain
    assert isinstance(history.transform[-1], RewardSum)
    untracked = make_env(EnvConfig(num_envs=4), sas, seed=0, track_returns=False)
    assert untracked.base_env.fused_return_key is None
    single = TransformedEnv(QuadrotorAttitudeEnv(4, seed=0), RewardSum())  # not a Compose
    assert collection_env(single) is single


def test_maybe_reset_with_a_nested_entry_takes_torchrl_path():
    """A nested entry (a collector's ``("collector", "traj_ids")``) goes through
    ``EnvBase.maybe_reset``: the same result as calling it."""
    from torchrl.envs import EnvBase

    env, td = _done_step("paper, stagger, SAS")
    td.set(("collector", "traj_ids"), torch.arange(td.shape[0]))
    state = env._generator.get_state()
    ours = env.maybe_reset(td.clone())
    env._generator.set_state(state)
    theirs = EnvBase.maybe_reset(env, td.clone())
    assert_bitwise_equal(ours, theirs)
    assert ("collector", "traj_ids") in ours.keys(True, True)


@pytest.mark.parametrize(
    "name", ["paper, stagger, SAS", "paper, throttles", "non-ideal, penalties, observed action"]
)
def test_maybe_reset_without_the_host_check_reads_nothing_on_the_host(name, monkeypatch):
    """The CUDA path (``_host_done_check`` off, forced here on the CPU): at a step with a
    done env the same result as the host-checked path (same generator state); at a step
    without one the input's values; and no tensor is read on the host (``bool``, ``item``,
    ``tolist`` would be a device sync on CUDA)."""
    env, td = _done_step(name)
    state = env._generator.get_state()
    checked = env.maybe_reset(td.clone(False))
    env._generator.set_state(state)
    env._host_done_check = False

    def host_read(*args, **kwargs):
        raise AssertionError("a tensor was read on the host")

    with monkeypatch.context() as m:
        for attr in ("__bool__", "item", "tolist"):
            m.setattr(torch.Tensor, attr, host_read)
        unchecked = env.maybe_reset(td.clone(False))
        quiet = td.clone(False).set("done", torch.zeros_like(td["done"]))
        quiet.set("terminated", torch.zeros_like(td["done"]))
        quiet.set("truncated", torch.zeros_like(td["done"]))
        same = env.maybe_reset(quiet)
    assert_bitwise_equal(unchecked, checked)
    assert_bitwise_equal(same, quiet)


def test_a_randomised_airframe_still_reads_its_redraw_on_the_host(monkeypatch):
    """What the README says of the CUDA path: the redraw of randomised parameters at a
    reset validates them on the host (the parameters' checks)."""
    env, td = _done_step("randomised airframe, targets")
    env._host_done_check = False

    def host_read(*args, **kwargs):
        raise AssertionError("a tensor was read on the host")

    with monkeypatch.context() as m:
        m.setattr(torch.Tensor, "__bool__", host_read)
        with pytest.raises(AssertionError, match="read on the host"):
            env.maybe_reset(td.clone(False))


# ------------------------------------------- the env's own step_and_maybe_reset, vs TorchRL's
def _step_both(env, td):
    """The env's ``step_and_maybe_reset`` and ``EnvBase``'s on clones of ``td`` from the same
    generator state; both outputs, and the generator left as the env's path leaves it."""
    from torchrl.envs import EnvBase

    state = env._generator.get_state()
    params = {k: v.clone() for k, v in env._param_tensors.items()}
    ours = env.step_and_maybe_reset(td.clone(False))
    after, new_params = env._generator.get_state(), dict(env._param_tensors)
    env._generator.set_state(state)
    env._param_tensors.update({k: v.clone() for k, v in params.items()})
    env._refresh_coefficients()
    theirs = EnvBase._step_and_maybe_reset(env, td.clone(False))
    assert torch.equal(env._generator.get_state(), after)
    env._param_tensors.update(new_params)
    env._refresh_coefficients()
    return ours, theirs


@pytest.mark.parametrize("name", list(CASES))
def test_own_step_and_maybe_reset_equals_torchrl_bit_for_bit(name):
    """Step by step over episodes that end (partial resets included): the step's output
    under ``"next"`` and the next root equal TorchRL's, entry by entry and in the same key
    order (what the collector stacks), with the policy's entries carried as step_mdp does."""
    kwargs, sas = _kwargs(name)
    n = 32
    env = QuadrotorAttitudeEnv(n, seed=5, **kwargs)
    if sas:
        env.fuse_sas(StabilityAugmentationTransform("param_iii"))
    env.fuse_reward_sum(RewardSum())
    policy = RandomActions(n, -0.5, 0.5) if sas else RandomActions(n, -0.2, 1.2)
    td, resets = env.reset(), 0
    for _ in range(40):
        td = policy(td).set("sample_log_prob", torch.randn(n))  # an entry only the root has
        (out, root), (ref_out, ref_root) = _step_both(env, td)
        for a, b in ((out, ref_out), (root, ref_root)):
            assert list(a.keys(True, True)) == list(b.keys(True, True))
            assert_bitwise_equal(a, b)
        assert "reward" not in root.keys() and "next" not in root.keys()  # noqa: SIM118
        resets += int(out["next", "done"].sum())
        td = root
    assert resets > 0


def test_own_step_and_maybe_reset_hands_the_unusual_to_torchrl(monkeypatch):
    """What the env's path does not handle goes through ``EnvBase``'s: a ``"_step"`` mask,
    a preset ``"next"``, a nested entry and type checks (each would be wrong or unchecked
    on the lean path); a spec change rebuilds its key lists."""
    from torchrl.envs import EnvBase

    n = 8
    env = QuadrotorAttitudeEnv(n, seed=0)
    calls = []
    original = EnvBase._step_and_maybe_reset

    def spy(self, tensordict):
        calls.append(True)
        return original(self, tensordict)

    monkeypatch.setattr(EnvBase, "_step_and_maybe_reset", spy)
    td = env.reset().set("action", torch.full((n, 4), 0.5))
    env.step_and_maybe_reset(td.clone())
    assert not calls  # the common case: the env's own path
    unusual = [
        td.clone().set("_step", torch.ones(n, dtype=torch.bool)),
        td.clone().set("next", TensorDict({"extra": torch.zeros(n, 1)}, batch_size=[n])),
        td.clone().set(("collector", "traj_ids"), torch.arange(n)),
    ]
    for case in unusual:
        env.step_and_maybe_reset(case)
    assert len(calls) == len(unusual)
    env.run_type_checks = True
    env.step_and_maybe_reset(td.clone())
    assert len(calls) == len(unusual) + 1
    env.run_type_checks = False
    env.fuse_reward_sum(RewardSum())  # a new observation entry: new key lists
    out, root = env.step_and_maybe_reset(env.reset().set("action", torch.full((n, 4), 0.5)))
    assert "episode_reward" in root.keys()  # noqa: SIM118
    assert torch.equal(root["episode_reward"], out["next", "reward"])
