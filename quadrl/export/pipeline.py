"""A checkpoint to a :class:`~quadrl.export.spec.ControllerSpec`, read from the env's own
transform chain and the loaded policy, so that observation normalisation (with its clip)
or history added to the pipeline is exported, or refused by name, never silently
dropped."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from torchrl.envs import (
    CatFrames,
    ClipTransform,
    Compose,
    ObservationNorm,
    RewardSum,
    StepCounter,
    Transform,
    TransformedEnv,
    VecNorm,
)
from torchrl.envs.transforms import VecNormV2

from quadrl import keys
from quadrl.checkpoint import resolve_checkpoint
from quadrl.export.spec import (
    Affine,
    Clip,
    ControllerSpec,
    History,
    Mlp,
    Sas,
    Stage,
    observation_scale,
)
from quadrl.models import GaussianHead
from quadrl.policies import load_policy
from quadrl.transforms import StabilityAugmentationTransform
from quadrl.transforms.normalization import ObservationNormalizer


class ExportError(ValueError):
    """The checkpoint holds something the exporters cannot reproduce."""


# transforms that never change what the policy reads or what reaches the rotors
_IGNORED: tuple[type, ...] = (RewardSum, StepCounter)

StageConverter = Callable[[Transform, int], list[Stage]]
"""``(transform, current observation size) -> stages``."""


def _observation_norm(t: Transform, dim: int) -> list[Stage]:
    assert isinstance(t, ObservationNorm)
    if not t.initialized:
        raise ExportError("ObservationNorm has no loc/scale (call init_stats before training)")
    loc, scale = (_per_feature(torch.as_tensor(v), dim) for v in (t.loc, t.scale))
    if not bool(torch.isfinite(loc).all() and torch.isfinite(scale).all()):
        raise ExportError("observation normalisation has no statistics yet (non-finite loc/scale)")
    one, zero = torch.ones(dim), torch.zeros(dim)
    if t.standard_normal:  # (x - loc) / scale
        return [Affine(mul=one, sub=loc, div=scale, add=zero)]
    return [Affine(mul=scale, sub=zero, div=one, add=loc)]  # x * scale + loc


def _per_feature(v: torch.Tensor, dim: int) -> torch.Tensor:
    v = v.detach().float()
    if v.ndim > 1:  # statistics kept per env: one controller needs them equal
        rows = v.reshape(-1, v.shape[-1])
        if not bool((rows == rows[0]).all()):
            raise ExportError(
                f"normalisation statistics differ across envs (shape {tuple(v.shape)}): "
                "export needs one set (e.g. VecNormV2(reduce_batch_dims=True))"
            )
        v = rows[0]
    return v.expand(dim).clone()


def _vec_norm(t: Transform, dim: int) -> list[Stage]:
    assert isinstance(t, VecNorm | VecNormV2)
    try:
        frozen = t.to_observation_norm()  # the running statistics as they are now
    except (AttributeError, RuntimeError, NotImplementedError):
        raise ExportError(f"{type(t).__name__} has no statistics yet (nothing collected)") from None
    if isinstance(frozen, Compose):
        raise ExportError("VecNorm over several keys: only the observation can be exported")
    return _observation_norm(frozen, dim)


def _cat_frames(t: Transform, dim: int) -> list[Stage]:
    assert isinstance(t, CatFrames)
    if t.dim != -1:
        raise ExportError(f"CatFrames(dim={t.dim}): only dim=-1 (features) can be exported")
    if getattr(t, "future", False):
        raise ExportError("CatFrames(future=True) reads future frames: not a controller")
    return [History(int(t.N), dim, str(t.padding), float(t.padding_value))]


def _clip(t: Transform, dim: int) -> list[Stage]:
    assert isinstance(t, ClipTransform)
    low = -math.inf if t.low is None else float(t.low)
    high = math.inf if t.high is None else float(t.high)
    return [Clip(low, high)]


STAGE_CONVERTERS: dict[type, StageConverter] = {
    ObservationNorm: _observation_norm,
    VecNorm: _vec_norm,
    VecNormV2: _vec_norm,
    CatFrames: _cat_frames,
    ClipTransform: _clip,
}
"""How each observation transform is exported; add an entry to support a new one."""


def _transforms(env: TransformedEnv) -> list[Transform]:
    t = env.transform
    return list(t.transforms) if isinstance(t, Compose) else [t]


def spec_from_env(
    env: TransformedEnv, head: GaussianHead, in_key: Any = keys.OBSERVATION
) -> tuple[list[Stage], Sas | None]:
    """Observation stages and SAS of ``env``'s transform chain for an actor reading
    ``in_key``; raises :class:`ExportError` naming any transform it cannot reproduce."""
    base = env.base_env
    if getattr(base, "observe_action", False):
        raise ExportError(
            "the policy reads its previous throttle command (env.observe_action=true): the "
            "exported controllers take only the attitude error and the rates"
        )
    p = base.params
    stages: list[Stage] = [observation_scale(p.angle_limit, p.rate_limit)]
    key: Any = keys.OBSERVATION
    dim = 6
    sas = None
    if getattr(base, "fused_sas", None) is not None:  # the SAS law inside the env step
        gains = base.fused_sas
        sas = Sas(k_p=gains.k_p, k_d=gains.k_d, total_lift=_one_lift(base.fused_sas_lift))
    for t in _transforms(env):
        if isinstance(t, StabilityAugmentationTransform):
            sas = Sas(k_p=t.gains.k_p, k_d=t.gains.k_d, total_lift=_one_lift(t.total_lift))
            continue
        if isinstance(t, _IGNORED):
            continue
        touched = {*t.in_keys, *t.out_keys, *t.in_keys_inv, *t.out_keys_inv}
        convert = next((f for cls, f in STAGE_CONVERTERS.items() if isinstance(t, cls)), None)
        if convert is None:
            if touched & {key, "action", keys.ATTITUDE, keys.RATES, keys.DESIRED_ATTITUDE}:
                raise ExportError(
                    f"cannot export the env transform {type(t).__name__} (keys "
                    f"{sorted(map(str, touched))}): add a converter to STAGE_CONVERTERS"
                )
            continue
        if t.in_keys_inv or t.out_keys_inv:  # e.g. a ClipTransform on the action
            raise ExportError(
                f"cannot export the env transform {type(t).__name__} on the action (keys "
                f"{sorted(map(str, [*t.in_keys_inv, *t.out_keys_inv]))}): only observation "
                "transforms are exported"
            )
        if list(t.in_keys) != [key]:
            if key in touched:
                raise ExportError(f"{type(t).__name__} reads {t.in_keys}: only {key!r} is exported")
            continue
        for st in convert(t, dim):
            stages.append(st)
            if isinstance(st, History):
                dim *= st.frames
        key = t.out_keys[0]
    if in_key != key:
        raise ExportError(
            f"the actor reads {in_key!r}, but the observation pipeline ends in {key!r}"
        )
    if head_in_dim(head) != dim:
        raise ExportError(f"the actor takes {head_in_dim(head)} inputs, the pipeline gives {dim}")
    return stages, sas


def _one_lift(lift: Any) -> float:
    if isinstance(lift, torch.Tensor):
        if lift.numel() > 1 and not bool((lift == lift.flatten()[0]).all()):
            raise ExportError("per-env total_lift: export needs one airframe")
        return float(lift.flatten()[0])
    return float(lift)


def head_in_dim(head: GaussianHead) -> int:
    linear = next(m for m in head.nets[0].modules() if isinstance(m, torch.nn.Linear))
    return int(linear.in_features)


def mlp_from_head(head: GaussianHead) -> Mlp:
    """The actor's mean network as plain tensors; only Linear/Tanh stacks are exportable."""
    nets = []
    for net in head.nets:
        layers = []
        mods = list(net.children())
        for i, m in enumerate(mods):
            if isinstance(m, torch.nn.Linear):
                layers.append((m.weight.detach().float().clone(), m.bias.detach().float().clone()))
            elif not isinstance(m, torch.nn.Tanh) or i == len(mods) - 1:
                raise ExportError(f"actor layer {type(m).__name__} at {i}: only Linear/Tanh MLPs")
        nets.append(tuple(layers))
    return Mlp(
        nets=tuple(nets),
        center=head.center.detach().float().clone(),
        half_width=head.half_width.detach().float().clone(),
    )


def find_head(module: torch.nn.Module) -> GaussianHead:
    heads = [m for m in module.modules() if isinstance(m, GaussianHead)]
    if len(heads) != 1:
        raise ExportError(f"expected one GaussianHead in the policy, found {len(heads)}")
    return heads[0]


def normalizer_stages(norm: ObservationNormalizer, dim: int) -> list[Stage]:
    """A loaded policy's frozen observation normalisation (``env.obs_norm``: TorchRL's
    ``VecNorm`` then its clip, :mod:`quadrl.transforms.normalization`) as stages."""
    loc, scale = (_per_feature(v, dim) for v in (norm.loc, norm.scale))
    stages: list[Stage] = [Affine(mul=torch.ones(dim), sub=loc, div=scale, add=torch.zeros(dim))]
    if math.isfinite(norm.clip):
        stages.append(Clip(-norm.clip, norm.clip))
    return stages


def load_spec(path: str | Path) -> ControllerSpec:
    """The deterministic controller of a training checkpoint (file or run dir).

    Builds the env from the checkpoint's config as :func:`quadrl.policies.load_policy`
    does (the SAS law and the observation history, no normalisation: the loaded policy
    carries it, frozen at the checkpoint's statistics) and reads the actor through
    :func:`~quadrl.policies.load_policy`. The training chain's saved state is not needed:
    what it holds beyond that (history buffers, return statistics) is per training env.
    """
    ckpt = resolve_checkpoint(path)
    loaded = load_policy(ckpt)
    env = loaded.make_env(1)
    head = find_head(loaded.policy)
    norms = [m for m in loaded.policy.modules() if isinstance(m, ObservationNormalizer)]
    if len(norms) > 1:
        raise ExportError(f"{ckpt}: the policy normalises its input {len(norms)} times")
    in_key = loaded.policy.in_keys[0] if len(loaded.policy.in_keys) == 1 else None
    stages, sas = spec_from_env(env, head, in_key)
    if norms:  # the policy's own first module, on the env's final observation
        stages += normalizer_stages(norms[0], head_in_dim(head))
    p = env.base_env.params
    meta = {
        "variant": loaded.name,
        "frames": loaded.frames,
        "checkpoint": str(ckpt),
        "angle_limit_rad": p.angle_limit,
        "rate_limit_rad_s": p.rate_limit,
        "angle_limit_deg": math.degrees(p.angle_limit),
        "rate_limit_deg_s": math.degrees(p.rate_limit),
    }
    return ControllerSpec(tuple(stages), mlp_from_head(head), sas, meta)
