"""The ``env=robust`` preset: its ranges, and that it trains with every algo and sas."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from quadrl import keys
from quadrl.config import ConfigError
from quadrl.dynamics.randomization import overlapping, parse_distribution
from quadrl.envs.factory import make_env
from quadrl.training.factory import build_learner
from quadrl.training.loop import train
from quadrl.training.run import prepare
from quadrl.transforms import StabilityAugmentationTransform


def test_robust_preset_heldout_airframes_do_not_overlap_training(compose_cfg):
    cfg = compose_cfg("env=robust")
    typed, _, _ = prepare(cfg)
    train_d = parse_distribution(typed.env.distributions["train"])
    held = parse_distribution(typed.env.distributions["heldout"])
    assert typed.env.randomize == "train"
    assert overlapping(train_d, held) == []
    assert set(held) <= set(train_d)  # held out on fields that training varies
    # the paper's arm range lies inside training, the worst case (1.5 m) is held out
    assert train_d["arm_length"].low <= 0.1 and train_d["arm_length"].high >= 1.2
    assert held["arm_length"].low <= 1.5 <= held["arm_length"].high


@pytest.mark.parametrize(
    ("algo", "sas"), [("ppo", "none"), ("ppo_dwc_pd", "param_iii"), ("ppo_dwc", "param_i")]
)
# the third pair takes the sas= override that is not its algo's default
def test_robust_preset_trains_with_algo_and_sas(compose_cfg, tiny, tmp_path, algo, sas):
    cfg = compose_cfg(*tiny, "env=robust", f"algo={algo}", f"sas={sas}")
    typed, container, _ = prepare(cfg)
    result = train(typed, tmp_path, container, max_iterations=1)
    assert result.iterations == 1
    assert all(r["frames"] > 0 for r in result.history)


def test_unknown_distribution_name_is_a_config_error(compose_cfg):
    cfg = compose_cfg("env=robust", "env.randomize=trian")
    with pytest.raises(ConfigError, match="env.randomize='trian' is invalid"):
        prepare(cfg)


# every model on (the preset has lag, delay, noise, bias, torques, randomisation of every
# field, the action in the observation, history, the privileged critic and the action-rate
# penalty), plus a delay line of two, observation normalisation and return scaling
EVERY_OPTION = [
    "env=robust",
    "env.num_envs=8",
    "env.params.command_delay=2",
    "env.obs_norm=true",
    "env.reward_scaling=true",
]


@pytest.mark.parametrize("sas", ["sas=none", "sas=param_iii", "sas.fused=false"])
def test_check_env_specs_with_every_option_on(compose_cfg, sas):
    over = [*EVERY_OPTION, "algo=ppo_dwc_pd"] if sas == "sas.fused=false" else EVERY_OPTION
    typed, _, _ = prepare(compose_cfg(*over, sas))
    env = make_env(typed.env, typed.sas, seed=0)
    base = env.base_env
    m = base.models
    assert m.lag and m.delay and m.noise and m.bias and m.disturbance and m.impulses
    assert m.max_delay == 2 and base.action_rate_penalty > 0
    assert set(base.randomize) == set(typed.env.distributions["train"])
    in_transform = any(isinstance(t, StabilityAugmentationTransform) for t in env.transform)
    assert (base.fused_sas is not None, in_transform) == {
        "sas=none": (False, False),
        "sas=param_iii": (True, False),
        "sas.fused=false": (False, True),
    }[sas]
    check_env_specs(env, seed=0)
    td = env.rollout(5)
    assert td.get(keys.OBSERVATION).shape == (8, 5, 40)  # 4 frames x (6 + 4 actions)
    assert td.get(keys.PRIVILEGED).shape == (8, 5, len(base.privileged_layout()))


def test_the_learners_critic_reads_the_privileged_entry_and_its_actor_does_not(compose_cfg):
    typed, _, _ = prepare(compose_cfg("env=robust", "env.num_envs=8"))
    torch.manual_seed(0)
    learner = build_learner(typed, torch.device("cpu"))
    assert keys.PRIVILEGED in learner.critic.in_keys
    assert keys.PRIVILEGED not in learner.actor.in_keys
    td = learner.env.reset()
    other = td.clone().set(keys.PRIVILEGED, td.get(keys.PRIVILEGED) + 1.0)
    with torch.no_grad():
        assert torch.equal(
            learner.actor(td.clone()).get(keys.LOC), learner.actor(other.clone()).get(keys.LOC)
        )
        v1 = learner.critic(td.clone()).get("state_value")
        v2 = learner.critic(other.clone()).get("state_value")
        assert not torch.allclose(v1, v2)
        # the loss module and GAE evaluate the same asymmetric critic
        v3 = learner.advantage.value_network(other.clone()).get("state_value")
        assert torch.equal(v2, v3)


@pytest.mark.parametrize(
    ("override", "match"),
    [
        ("env.params.motor_tau_rise=-0.01", r"env.params.motor_tau_rise=-0.01: .* >= 0"),
        ("env.params.motor_tau_fall=nan", "env.params.motor_tau_fall=nan"),
        ("env.params.command_delay=-1", "env.params.command_delay=-1"),
        ("env.params.impulse_prob=1.5", r"env.params.impulse_prob=1.5: .*in \[0, 1\]"),
        ("env.params.noise_rates_deg=-1", "env.params.noise_rates_deg=-1"),
        ("env.params.bias_attitude_deg=-0.5", "env.params.bias_attitude_deg=-0.5"),
        ("env.params.disturbance_torque=-0.1", "env.params.disturbance_torque=-0.1"),
        (
            "env.distributions.train.arm_length=[0.5,0.2]",
            r"train\['arm_length'\] needs .*low <= high",
        ),
        ("env.distributions.train.arm_length=5", r"train\['arm_length'\] needs"),
        ("env.distributions.train.arm_length=[0.1,0.2,gauss]", "dist must be one of"),
        ("env.distributions.train.inertia_x=[0,0.01,log_uniform]", "log_uniform needs low > 0"),
        ("env.distributions.train.motor_tau_rise=[-0.01,0.05]", r"train\['motor_tau_rise'\]"),
        ("env.distributions.train.command_delay=[0.5,2]", "command_delay must be a whole number"),
        ("env.distributions.train.total_lift=[1.0,5.0]", r"total_lift must be in \(0, 4\]"),
        ("env.distributions.heldout.arm_length=[0.0,0.2]", r"heldout\['arm_length'\]"),
        ("+env.distributions.train.impulse_prob=[0.5,1.5]", r"train\['impulse_prob'\]"),
        ("+env.distributions.train.bogus=[0,1]", "unknown parameter 'bogus'"),
        ("env.history=0", "env.history=0 is invalid"),
        ("env.history=-3", "env.history=-3 is invalid"),
        ("env.randomize=trian", "env.randomize='trian' is invalid"),
        ("env.action_rate_penalty=-0.1", "env.action_rate_penalty=-0.1 is invalid"),
    ],
)
def test_bad_model_values_are_one_line_config_errors(compose_cfg, override, match):
    with pytest.raises(ConfigError, match=match) as err:
        prepare(compose_cfg("env=robust", override))
    assert "\n" not in str(err.value)
