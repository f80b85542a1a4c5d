"""Observation normalisation and history in the env pipeline are exported (generically, from
the transform chain), with a context struct in C; unknown transforms are refused by name."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs import (
    CatFrames,
    ClipTransform,
    Compose,
    ObservationNorm,
    SignTransform,
    TransformedEnv,
    VecNorm,
)
from torchrl.envs.transforms import VecNormV2

from quadrl import keys
from quadrl.config import EnvConfig
from quadrl.envs.factory import make_base_env, make_sas
from quadrl.export import (
    Clip,
    ControllerSpec,
    ExportError,
    ReferenceController,
    export,
    load_spec,
    spec_from_env,
)
from quadrl.export.pipeline import find_head, mlp_from_head
from quadrl.export.verify import CController, find_cc, max_error
from quadrl.gym import sas_config
from quadrl.models import build_actor
from quadrl.policies import deterministic_policy, load_policy
from quadrl.transforms.normalization import observation_normalization

FORMATS = [
    "torchscript",
    "onnx",
    pytest.param("c", marks=pytest.mark.skipif(find_cc() is None, reason="no C compiler")),
]
SUFFIX = {"torchscript": "pt", "onnx": "onnx", "c": "h"}

N, T = 128, 24
TASK = EnvConfig(
    num_envs=N, episode_length_s=0.2, init_attitude_range_deg=44.0, init_rate_range_deg=150.0
)


def build(transforms, obs_dim: int, sas: str | None = "param_iii", seed: int = 0, spec=True):
    env = TransformedEnv(make_base_env(TASK, seed=seed), Compose(*transforms))
    sas_t = make_sas(sas_config(sas))
    if sas_t is not None:
        env.append_transform(sas_t)
    torch.manual_seed(seed)
    actor = build_actor(env.action_spec, obs_dim=obs_dim)
    with torch.no_grad():
        actor.module[0].module.nets[0][-1].weight.mul_(30.0)
    policy = deterministic_policy(actor)
    return env, policy, spec_of(env, policy) if spec else None


def spec_of(env, policy) -> ControllerSpec:
    head = find_head(policy)
    stages, sas_spec = spec_from_env(env, head)
    p = env.base_env.params
    meta = {"angle_limit_rad": p.angle_limit, "rate_limit_rad_s": p.rate_limit, "variant": "t"}
    return ControllerSpec(tuple(stages), mlp_from_head(head), sas_spec, meta)


def check_against_pipeline(env, policy, spec) -> None:
    """Stepwise: the reference, its state reset where an episode starts, gives the throttle
    the env applied, through resets and terminations."""
    with torch.no_grad():
        td = env.rollout(T, policy, break_when_any_done=False)
    ref = ReferenceController(spec)
    state = ref.initial_state(N) if ref.stateful else None
    restarts = 0
    for t in range(T):
        step = td[:, t]
        if state is not None:
            fresh = step[keys.STEP_COUNT].squeeze(-1) == 0
            restarts += int(fresh.sum()) if t else 0
            state = torch.where(fresh.unsqueeze(-1), ref.initial_state(N), state)
        err = step[keys.ATTITUDE] - step[keys.DESIRED_ATTITUDE]
        with torch.no_grad():
            out = (
                ref(err, step[keys.RATES], state)
                if state is not None
                else ref(err, step[keys.RATES])
            )
        u, state = out if state is not None else (out, None)
        torch.testing.assert_close(u, step["next", keys.APPLIED_ACTION], atol=2e-6, rtol=0)
    assert not ref.stateful or restarts > N  # episodes restarted inside the rollout


def norm(standard_normal: bool) -> ObservationNorm:
    g = torch.Generator().manual_seed(1)
    loc = torch.randn(6, generator=g) * 0.2
    scale = torch.rand(6, generator=g) + 0.5
    return ObservationNorm(
        loc=loc, scale=scale, standard_normal=standard_normal, in_keys=["observation"]
    )


@pytest.mark.parametrize("standard_normal", [True, False])
def test_observation_norm_is_exported(standard_normal):
    env, policy, spec = build([norm(standard_normal)], obs_dim=6)
    assert len(spec.stages) == 2 and not spec.stateful
    check_against_pipeline(env, policy, spec)


@pytest.mark.filterwarnings("ignore::FutureWarning", "ignore:Support of VecNormV2:UserWarning")
@pytest.mark.parametrize("new_api", [False, True], ids=["VecNorm", "VecNormV2"])
def test_vecnorm_statistics_are_exported_frozen(new_api):
    if new_api:
        vn = VecNormV2(in_keys=["observation"], decay=0.99, reduce_batch_dims=True)
    else:
        vn = VecNorm(in_keys=["observation"], decay=0.99)
    env, policy, _ = build([vn], obs_dim=6, spec=False)
    with pytest.raises(ExportError, match="no statistics"):
        spec_of(env, policy)
    with torch.no_grad():
        env.rollout(30, policy, break_when_any_done=False)  # gather statistics
    vn.freeze()
    spec = spec_of(env, policy)
    loc = vn.to_observation_norm().loc
    assert float(loc.abs().max()) > 1e-3  # the statistics are not the identity
    check_against_pipeline(env, policy, spec)


@pytest.mark.parametrize("padding", ["same", "constant"])
def test_history_gets_state_and_matches_catframes(padding):
    frames = CatFrames(3, dim=-1, in_keys=["observation"], padding=padding, padding_value=0.25)
    env, policy, spec = build([norm(True), frames], obs_dim=18)
    assert spec.stateful and spec.state_dim == 12
    check_against_pipeline(env, policy, spec)


@pytest.fixture(scope="module")
def history_spec():
    frames = CatFrames(4, dim=-1, in_keys=["observation"])
    return build([norm(True), frames], obs_dim=24, sas=None)[2]


@pytest.mark.parametrize(
    "fmt",
    [
        "torchscript",
        "onnx",
        pytest.param("c", marks=pytest.mark.skipif(find_cc() is None, reason="no C compiler")),
    ],
)
def test_stateful_exports_match_reference(fmt, history_spec, tmp_path):
    path = export(
        history_spec, fmt, tmp_path / f"h.{ {'torchscript': 'pt', 'onnx': 'onnx', 'c': 'h'}[fmt] }"
    )
    assert max_error(history_spec, fmt, path, n=10_000) <= 1e-5
    if fmt == "c":
        text = path.read_text()
        assert "typedef struct {" in text and "} quadrl_context;" in text
        assert "static inline void quadrl_init(quadrl_context *ctx)" in text
        assert "quadrl_act(" not in text  # the stateless entry point would be wrong here
        ctrl = CController(path, stateful=True)
        e = np.zeros((2, 3), np.float32)
        r = np.zeros((2, 3), np.float32)
        ctrl.reset(2)
        first = ctrl.step(e + 0.1, r)
        ctrl.step(e - 0.3, r)
        ctrl.reset(2)  # init forgets the history
        np.testing.assert_array_equal(ctrl.step(e + 0.1, r), first)
        # another prefix renames the context type, its macros and entry points too
        other = export(history_spec, "c", tmp_path / "h2.h", c_prefix="hist")
        text = other.read_text()
        assert "} hist_context;" in text and "#define HIST_HISTORY_FLOATS" in text
        assert max_error(history_spec, "c", other, n=2_000, c_prefix="hist") <= 1e-5


@pytest.mark.parametrize("fmt", FORMATS)
def test_observation_clip_is_exported(fmt, tmp_path):
    clip = ClipTransform(in_keys=["observation"], low=-0.5, high=0.25)
    env, policy, spec = build([norm(True), clip], obs_dim=6)
    assert spec.stages[-1] == Clip(-0.5, 0.25)
    check_against_pipeline(env, policy, spec)
    path = export(spec, fmt, tmp_path / f"p.{SUFFIX[fmt]}")
    assert max_error(spec, fmt, path, n=4000) <= 1e-5
    # the clip is active on these inputs: without it the throttles differ
    unclipped = ControllerSpec(spec.stages[:-1], spec.mlp, spec.sas, spec.meta)
    e, r = torch.full((1, 3), 0.3), torch.full((1, 3), -5.0)
    with torch.no_grad():
        diff = ReferenceController(spec)(e, r) - ReferenceController(unclipped)(e, r)
    assert float(diff.abs().max()) > 1e-3


@pytest.mark.filterwarnings("ignore::FutureWarning", "ignore:Support of VecNormV2:UserWarning")
def test_training_observation_normalization_is_exported():
    """``env.obs_norm``'s chain (VecNorm, then its clip) in the env itself."""
    env, policy, _ = build(observation_normalization(clip=1.5), obs_dim=6, spec=False)
    with torch.no_grad():
        env.rollout(30, policy, break_when_any_done=False)  # gather statistics
    env.transform[0].freeze()
    spec = spec_of(env, policy)
    assert [type(s).__name__ for s in spec.stages] == ["Affine", "Affine", "Clip"]
    check_against_pipeline(env, policy, spec)


def test_action_clip_is_refused():
    clip = ClipTransform(in_keys_inv=["action"], low=0.1, high=0.9)
    with pytest.raises(ExportError, match="ClipTransform on the action"):
        build([clip], obs_dim=6)


def test_unknown_observation_transform_is_refused_by_name():
    with pytest.raises(ExportError, match="SignTransform"):
        build([SignTransform(in_keys=["observation"])], obs_dim=6)


@pytest.mark.filterwarnings("ignore:Support of VecNormV2:UserWarning")
@pytest.mark.parametrize("fmt", FORMATS)
def test_checkpoint_with_history_and_obs_norm_is_exported(fmt, ckpt_history_norm, tmp_path):
    """A training checkpoint whose env held CatFrames, VecNorm and return scaling (saved
    state per training env): history, then the policy's frozen normalisation and its clip,
    equal to the loaded policy in its env through resets, in every format."""
    spec = load_spec(ckpt_history_norm)
    assert [type(s).__name__ for s in spec.stages] == ["Affine", "History", "Affine", "Clip"]
    assert spec.state_dim == 6 and spec.sas is not None
    loaded = load_policy(ckpt_history_norm)
    env = loaded.make_env(
        N, episode_length_s=0.2, init_attitude_range_deg=44.0, init_rate_range_deg=150.0
    )
    env.set_seed(0)
    check_against_pipeline(env, loaded.policy, spec)
    path = export(spec, fmt, tmp_path / f"p.{SUFFIX[fmt]}")
    assert max_error(spec, fmt, path, n=4000) <= 1e-5
    # the normalisation matters: without it the throttles differ
    bare = ControllerSpec(spec.stages[:2], spec.mlp, spec.sas, spec.meta)
    e, r = torch.full((1, 3), 0.05), torch.full((1, 3), 1.0)
    with torch.no_grad():
        a = ReferenceController(spec)(e, r, ReferenceController(spec).initial_state(1))[0]
        b = ReferenceController(bare)(e, r, ReferenceController(bare).initial_state(1))[0]
    assert float((a - b).abs().max()) > 1e-4


def test_actor_input_size_must_match_pipeline():
    with pytest.raises(ExportError, match="takes 6 inputs, the pipeline gives 18"):
        env = TransformedEnv(
            make_base_env(TASK), Compose(CatFrames(3, dim=-1, in_keys=["observation"]))
        )
        actor = build_actor(env.action_spec, obs_dim=6)
        spec_from_env(env, find_head(deterministic_policy(actor)))


@pytest.mark.filterwarnings("ignore:Support of VecNormV2:UserWarning")
def test_per_env_statistics_are_refused():
    vn = VecNormV2(in_keys=["observation"], decay=0.99)  # statistics per env by default
    env, policy, _ = build([vn], obs_dim=6, spec=False)
    with torch.no_grad():
        env.rollout(5, policy, break_when_any_done=False)
    vn.freeze()
    with pytest.raises(ExportError, match="differ across envs"):
        spec_of(env, policy)


def test_observed_action_is_refused_by_name():
    env = TransformedEnv(make_base_env(TASK, observe_action=True), Compose())
    actor = build_actor(env.action_spec, obs_dim=10)
    with pytest.raises(ExportError, match="env.observe_action=true"):
        spec_from_env(env, find_head(deterministic_policy(actor)))
