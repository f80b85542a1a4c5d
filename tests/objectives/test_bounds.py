"""One definition of each bound (issue 11) of the learning hyperparameters and of the env's
reward weights, penalties and episode length: the config schema and the constructors raise
from the same :mod:`quadrl.bounds` check, under their own names, so the two cannot disagree
about what is valid."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from quadrl import bounds
from quadrl.config import AlgoConfig, DwcConfig, EnvConfig, SasConfig
from quadrl.envs import QuadrotorAttitudeEnv
from quadrl.errors import ConfigError
from quadrl.objectives import BatchReuseBuffer, DimensionWiseClipPPOLoss
from quadrl.transforms import StabilityAugmentationTransform

ROOT = Path(__file__).resolve().parents[2] / "quadrl"

# (bad value, config builder, config key, constructor call, constructor name)
CASES = (
    [
        (1.5, lambda v: AlgoConfig(clip_epsilon=v), "algo.clip_epsilon", None, None),
        (0.0, lambda v: DwcConfig(clip_epsilon=v), "algo.dwc.clip_epsilon", "clip_epsilon", None),
        ("sum", lambda v: DwcConfig(aggregation=v), "algo.dwc.aggregation", "aggregation", None),
        (1.0, lambda v: DwcConfig(is_factor=v), "algo.dwc.is_factor", "is_factor", None),
        (0.0, lambda v: DwcConfig(is_target=v), "algo.dwc.is_target", "is_target", None),
        (
            100.0,
            lambda v: DwcConfig(alpha_is_init=v),
            "algo.dwc.alpha_is_init",
            "alpha_is_init",
            None,
        ),
        (2.0, lambda v: AlgoConfig(gamma=v), "algo.gamma", None, None),
        (
            0,
            lambda v: DwcConfig(reuse_capacity=v),
            "algo.dwc.reuse_capacity",
            None,
            lambda v: BatchReuseBuffer(capacity=v),
        ),
        (
            0.0,
            lambda v: DwcConfig(reuse_max_deviation=v),
            "algo.dwc.reuse_max_deviation",
            None,
            lambda v: BatchReuseBuffer(max_ratio_deviation=v),
        ),
        (
            -0.1,
            lambda v: SasConfig(name="x", k_p=[1.0] * 3, k_d=[1.0] * 3, residual_limit=v),
            "sas.residual_limit",
            None,
            lambda v: StabilityAugmentationTransform("param_iii", residual_limit=v),
        ),
    ]
    + [
        # the env's reward weights, penalties and episode length (the constructor's arguments)
        (
            bad,
            lambda v, k=name: EnvConfig(**{k: v}),
            f"env.{name}",
            None,
            lambda v, k=name: (
                QuadrotorAttitudeEnv(v) if k == "num_envs" else QuadrotorAttitudeEnv(2, **{k: v})
            ),
        )
        for name, bad in [
            ("alpha", -1.0),
            ("beta", float("nan")),
            ("termination_penalty", -2.0),
            ("init_rate_range_deg", -5.0),
            ("action_rate_penalty", -0.1),
            ("hover_penalty", float("inf")),
            ("episode_length_s", 0.0),
            ("episode_length_s", 5.01),  # between two 0.02 s steps: refused, not rounded
            ("num_envs", 0),
            ("init_attitude_range_deg", 50.0),
            ("desired_attitude_range_deg", -1.0),
        ]
    ]
    + [
        (
            bad,
            lambda v: EnvConfig(desired_attitude_deg=v),
            "env.desired_attitude_deg",
            None,
            lambda v: QuadrotorAttitudeEnv(2, desired_attitude_deg=v),
        )
        for bad in ([0.0, 0.0, 46.0], [float("nan"), 0.0, 0.0])
    ]
)


def test_the_envelope_edge_is_a_valid_target_for_schema_and_env_alike():
    assert EnvConfig(desired_attitude_deg=[45.0, 0.0, 0.0]).desired_attitude_deg[0] == 45.0
    QuadrotorAttitudeEnv(1, desired_attitude_deg=(45.0, 0.0, 0.0))


def test_an_episode_length_of_whole_steps_within_round_off_is_taken():
    assert bounds.whole_steps(500 * 0.02, 0.02) == 500
    assert QuadrotorAttitudeEnv(1, episode_length_s=0.06).max_steps == 3


@pytest.mark.parametrize(("value", "config", "key", "_loss_arg", "build"), CASES)
def test_schema_and_constructor_report_the_same_bound(value, config, key, _loss_arg, build):
    with pytest.raises(ConfigError) as schema:
        config(value)
    message = str(schema.value)
    assert message.startswith(f"{key}={value!r} is invalid: expected ")
    expected = message.split("is invalid: expected ", 1)[1]
    if build is not None:
        with pytest.raises(ValueError) as lib:
            build(value)
        assert str(lib.value).endswith(f"is invalid: expected {expected}")
        assert not isinstance(lib.value, ConfigError)


@pytest.mark.parametrize(("value", "config", "key", "loss_arg", "_build"), CASES)
def test_the_loss_uses_the_same_bound(loc_actor, value, config, key, loss_arg, _build):
    if loss_arg is None:
        return
    kwargs = {"clip_epsilon": 0.2, loss_arg: value}
    with pytest.raises(ValueError, match=f"^{loss_arg}=") as lib:
        DimensionWiseClipPPOLoss(loc_actor(2), None, entropy_bonus=False, **kwargs)
    with pytest.raises(ConfigError) as schema:
        config(value)
    tail = str(schema.value).split("is invalid: expected ", 1)[1]
    assert str(lib.value).split("is invalid: expected ", 1)[1] == tail


def test_the_schema_spells_none_of_these_bounds_itself():
    """config.py checks these keys only through quadrl.bounds (no second ``_require``)."""
    tree = ast.parse((ROOT / "config.py").read_text())
    keys = {case[2] for case in CASES}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "_require":
            names = {a.value for a in node.args if isinstance(a, ast.Constant)}
            assert not names & keys, (node.lineno, names & keys)


def test_bounds_imports_nothing_of_quadrl():
    tree = ast.parse((ROOT / "bounds.py").read_text())
    mods = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    mods += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    assert not [m for m in mods if m and m.startswith("quadrl")], mods
    assert bounds.AGGREGATIONS == ("product", "mean")
