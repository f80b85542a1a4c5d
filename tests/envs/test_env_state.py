"""The env's ``state_dict`` / ``load_state_dict``: a restored env continues bit for bit,
with every non-ideal model, randomisation and episode end in play; bad states are refused
with a message naming the part; ``fused_sas_lift``."""

from __future__ import annotations

import pytest
import torch
from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector
from torchrl.envs import TransformedEnv

from quadrl.dynamics import NonidealParams, QuadrotorParams
from quadrl.envs import QuadrotorAttitudeEnv
from quadrl.transforms import StabilityAugmentationTransform

N = 8
EVERY_MODEL = NonidealParams(
    motor_tau_rise=0.03,
    motor_tau_fall=0.06,
    command_delay=2,
    noise_attitude_deg=0.5,
    noise_rates_deg=2.0,
    bias_attitude_deg=0.5,
    bias_rates_deg=1.0,
    disturbance_torque=0.05,
    impulse_prob=0.2,
    impulse_torque=0.1,
)


def make_env(seed: int) -> QuadrotorAttitudeEnv:
    # 0.1 s = 5-step episodes and random starts of the step count: envs reset (and redraw
    # their airframe and models) at different steps, several times per rollout
    return QuadrotorAttitudeEnv(
        N,
        nonideal=EVERY_MODEL,
        randomize={
            "arm_length": (0.2, 0.6),
            "motor_tau_rise": (0.01, 0.05, "log_uniform"),
            "command_delay": (0, 3),
            "bias_rates_deg": (0.5, 2.0),
        },
        observe_action=True,
        privileged=True,
        action_rate_penalty=0.1,
        episode_length_s=0.1,
        stagger_start=True,
        seed=seed,
    )


def rollout(env, td, actions):
    """Step through ``actions`` with TorchRL's auto-reset; the ``"next"`` of every step and
    the carried tensordict after the last."""
    out = []
    for action in actions:
        step, td = env.step_and_maybe_reset(td.set("action", action))
        out.append(step.get("next").clone())
    return out, td


def same(a, b) -> bool:
    keys = set(a.keys(include_nested=True, leaves_only=True))
    if keys != set(b.keys(include_nested=True, leaves_only=True)):
        return False
    return all(torch.equal(a.get(k), b.get(k)) for k in keys)


@pytest.fixture
def actions():
    g = torch.Generator().manual_seed(7)
    return [torch.rand(N, 4, generator=g) for _ in range(40)]


def test_a_restored_env_continues_bit_for_bit(actions):
    env = make_env(0)
    _, td = rollout(env, env.reset(), actions[:13])  # mid-episode, after resets
    state, carried = env.state_dict(), td.clone()
    expected, _ = rollout(env, td, actions[13:])
    assert any(bool(s.get("done").any()) for s in expected), "no env reset after the cut"

    restored = make_env(123)  # another seed: only the loaded state can make it continue
    restored.reset()
    restored.load_state_dict(state)
    got, _ = rollout(restored, carried.clone(), actions[13:])
    assert all(same(e, g) for e, g in zip(expected, got, strict=True))

    # the control: the same carried state in the seed-123 env without the env's state
    other = make_env(123)
    other.reset()
    diverged, _ = rollout(other, carried.clone(), actions[13:])
    assert not all(same(e, g) for e, g in zip(expected, diverged, strict=True))


def test_state_dict_is_a_copy_and_the_generator_is_a_cpu_tensor(actions):
    env = make_env(0)
    _, td = rollout(env, env.reset(), actions[:5])
    state = env.state_dict()
    kept = {k: v.clone() for k, v in state["params"].items()}
    rollout(env, td, actions[5:])  # redraws parameters in place of the old ones
    assert all(torch.equal(state["params"][k], kept[k]) for k in kept)
    assert state["generator"].device.type == "cpu" and state["generator"].dtype == torch.uint8
    # every per-env value: airframe and models alike
    assert set(state["params"]) == set(QuadrotorParams.physical_fields()) | set(
        NonidealParams.fields()
    )


def test_a_state_of_another_env_is_refused_with_the_part_named():
    state = make_env(0).state_dict()
    smaller = QuadrotorAttitudeEnv(N - 1, nonideal=EVERY_MODEL, seed=0)
    with pytest.raises(ValueError, match=r"params\.\w+ has shape \(8,\), expected \(7,\)"):
        smaller.load_state_dict(state)
    partial = {"params": dict(state["params"]), "generator": state["generator"]}
    del partial["params"]["arm_length"]
    with pytest.raises(ValueError, match=r"missing \['arm_length'\]"):
        make_env(1).load_state_dict(partial)
    partial["params"]["arm_length"] = state["params"]["arm_length"]
    partial["params"]["wing_span"] = state["params"]["arm_length"]
    with pytest.raises(ValueError, match=r"unexpected \['wing_span'\]"):
        make_env(1).load_state_dict(partial)


def test_torchrl_collector_round_trip_of_an_untransformed_env_still_works():
    # Collector.state_dict holds an empty env state for an env that is not a
    # TransformedEnv and passes it back on load: that must restore nothing, not fail
    env = QuadrotorAttitudeEnv(N, randomize={"arm_length": (0.2, 0.6)}, seed=0)
    net = torch.nn.Sequential(torch.nn.Linear(6, 4), torch.nn.Sigmoid())
    policy = TensorDictModule(net, in_keys=["observation"], out_keys=["action"])
    collector = Collector(
        env,
        policy,
        frames_per_batch=N * 4,
        total_frames=N * 8,
        auto_register_policy_transforms=False,
    )
    before = env.state_dict()
    collector.load_state_dict(collector.state_dict())
    after = env.state_dict()
    assert torch.equal(before["generator"], after["generator"])
    collector.shutdown()


def test_fused_sas_lift_is_the_transforms_or_the_envs_per_env_lift():
    env = QuadrotorAttitudeEnv(N, randomize={"total_lift": (1.5, 2.5)}, seed=0)
    assert env.fused_sas_lift is None  # no law inside the step
    env.fuse_sas(StabilityAugmentationTransform("param_iii"))
    lift = env.fused_sas_lift
    assert isinstance(lift, torch.Tensor) and lift.shape == (N,)
    env.reset()  # a redraw: the law follows the env's current airframe
    assert torch.equal(env.fused_sas_lift, env.total_lift)
    explicit = QuadrotorAttitudeEnv(N, seed=0)
    explicit.fuse_sas(StabilityAugmentationTransform("param_iii", total_lift=1.8))
    assert explicit.fused_sas_lift == 1.8
    # the transform path holds the lift in the transform: the base env has no fused law
    wrapped = TransformedEnv(QuadrotorAttitudeEnv(N, seed=0), StabilityAugmentationTransform())
    assert wrapped.base_env.fused_sas_lift is None
