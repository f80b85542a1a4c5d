"""Observation normalisation and return-based reward scaling as DISC does them.

DISC (``seungyulhan/disc``, ``baselines/DISC/DISC.py`` l. 151-161, 182-185) keeps a running
mean and variance of the observations and of the discounted return, feeds the policy
``clip((o - mean) / sqrt(var + eps), -10, 10)`` and trains on ``clip(r / sqrt(var_ret + eps),
-10, 10)``. The observation part is TorchRL's own ``VecNorm`` (V2 API, infinite memory,
batch-reduced updates: every sample weighs the same, like DISC's ``RunningMeanStd``)
followed by TorchRL's ``ClipTransform``. TorchRL has no return-based reward scaling: its
``VecNorm`` on the reward would also centre it, which with a termination penalty changes
which behaviour is optimal, and ``RewardScaling`` has fixed constants; hence
:class:`ReturnScaling` (SB3's ``VecNormalize`` reward rule, the same as DISC's).

The statistics are module buffers, so they are in the env transform's ``state_dict`` (and
with it in every checkpoint). :func:`observation_norm_state` writes the observation
normalisation in the plain form documented in ``docs/training.md`` ("Normalisation in
checkpoints") for evaluation and export.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from torch import Tensor, nn
from torchrl.envs.transforms import ClipTransform, Transform, VecNorm

from quadrl import keys

OBS_NORM_EPS = 1e-4
"""Lower bound of the observation scale (TorchRL ``VecNorm``'s default ``eps``)."""


def observation_normalization(clip: float = 10.0) -> list[Transform]:
    """``VecNorm`` on ``"observation"`` then a clip to ``+-clip`` (DISC l. 154-157)."""
    if not clip > 0:
        raise ValueError(f"obs_norm_clip must be > 0, got {clip!r}")
    norm = VecNorm(
        in_keys=[keys.OBSERVATION],
        decay=1.0,
        eps=OBS_NORM_EPS,
        reduce_batch_dims=True,
        new_api=True,
    )
    return [norm, ClipTransform(in_keys=[keys.OBSERVATION], low=-clip, high=clip)]


def observation_norm_state(transform: Transform) -> dict[str, Any] | None:
    """The observation normalisation inside ``transform`` (a ``Compose``) as plain tensors.

    Returns:
        ``None`` without one; else ``{"key": "observation", "loc": (6,), "scale": (6,),
        "clip": float}``: the policy's input is ``clamp((obs - loc) / scale, -clip, clip)``.
        Before the first update ``loc = 0``, ``scale = 1``.
    """
    parts = list(transform) if hasattr(transform, "__iter__") else [transform]
    norm = next((t for t in parts if type(t).__name__ == "VecNormV2"), None)
    if norm is None:
        return None
    clip = next((t for t in parts if isinstance(t, ClipTransform)), None)
    if getattr(norm, "_loc", None) is None:
        loc, scale = torch.zeros(6), torch.ones(6)
    else:
        loc = norm.loc[keys.OBSERVATION].detach().clone().cpu()
        scale = norm.scale[keys.OBSERVATION].detach().clone().cpu()
    return {
        "key": keys.OBSERVATION,
        "loc": loc,
        "scale": scale,
        "clip": float(clip.high) if clip is not None else float("inf"),
    }


class ObservationNormalizer(nn.Module):
    """Frozen observation normalisation for a deployed policy: ``(*B, 6) -> (*B, 6)``.

    Args:
        loc: ``(6,)`` mean. scale: ``(6,)`` std (> 0). clip: bound of the output.
    """

    def __init__(self, loc: Tensor, scale: Tensor, clip: float) -> None:
        super().__init__()
        self.loc: Tensor
        self.scale: Tensor
        self.register_buffer("loc", torch.as_tensor(loc, dtype=torch.float32).flatten().clone())
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32).flatten().clone())
        if self.loc.shape != self.scale.shape or not bool((self.scale > 0).all()):
            raise ValueError("obs_norm needs loc and scale of one shape with scale > 0")
        self.clip = float(clip)

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> ObservationNormalizer:
        return cls(state["loc"], state["scale"], state["clip"])

    def forward(self, obs: Tensor) -> Tensor:
        return ((obs - self.loc) / self.scale).clamp(-self.clip, self.clip)


class ReturnScaling(Transform):
    """Reward divided by the running std of the discounted return, then clipped.

    Per env ``R_t = gamma R_{t-1} + r_t`` (reset to 0 after an episode end); the variance of
    every ``R_t`` seen so far (all envs, equal weights) gives ``r' = clip(r / sqrt(var_R +
    eps), -clip, clip)`` (DISC l. 159-161, 182-185). Not centred: shifting every reward
    would change the value of terminating.

    Args:
        num_envs: N, the batch of the parent env.
        gamma: discount of the tracked return (the algorithm's).
        clip: bound of the scaled reward (> 0).
        eps: added to the variance.
    """

    def __init__(self, num_envs: int, gamma: float, clip: float = 10.0, eps: float = 1e-8):
        super().__init__(in_keys=["reward"], out_keys=["reward"])
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
        if not clip > 0:
            raise ValueError(f"reward_scaling_clip must be > 0, got {clip!r}")
        self.gamma, self.clip, self.eps = float(gamma), float(clip), float(eps)
        self.ret: Tensor
        self.mean: Tensor
        self.var: Tensor
        self.count: Tensor
        self.register_buffer("ret", torch.zeros(num_envs, 1, dtype=torch.float64))
        self.register_buffer("mean", torch.zeros((), dtype=torch.float64))
        self.register_buffer("var", torch.ones((), dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def _update(self, x: Tensor) -> None:
        """Chan et al.'s parallel mean/variance update (``RunningMeanStd`` in DISC)."""
        n = float(x.numel())
        b_mean, b_var = x.mean(), x.var(unbiased=False)
        total = self.count + n
        delta = b_mean - self.mean
        m2 = self.var * self.count + b_var * n + delta.square() * self.count * n / total
        self.mean.copy_(self.mean + delta * n / total)
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        reward = next_tensordict.get("reward")
        ret = self.ret.to(reward.device) * self.gamma + reward.to(torch.float64)
        self._update(ret)
        scale = (self.var + self.eps).sqrt().to(reward.dtype)
        next_tensordict.set("reward", (reward / scale).clamp(-self.clip, self.clip))
        done = next_tensordict.get("done").reshape(ret.shape)
        self.ret.copy_(torch.where(done, torch.zeros_like(ret), ret))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        # a new episode's return starts at 0, also for an env reset before its episode
        # ended (a full reset mid-episode); envs that ended were zeroed in their last step
        mask = tensordict.get("_reset", None) if tensordict is not None else None
        if mask is None:
            self.ret.zero_()
        else:
            self.ret.masked_fill_(mask.reshape(self.ret.shape).to(self.ret.device), 0.0)
        return tensordict_reset

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("ReturnScaling acts on env steps only (it tracks per-env returns)")
