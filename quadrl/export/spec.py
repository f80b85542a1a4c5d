"""What an exported controller computes, as plain arrays: the single description that the
PyTorch reference, TorchScript, ONNX and C writers all read.

The controller maps physical inputs to applied throttles (``docs/spec.md``, "Exported
controllers")::

    x = [attitude_error / angle_limit, rates / rate_limit]     # the env's observation
    x = stage_k(... stage_1(x))                                 # history, normalisation, clip
    a = center + half_width * mlp(x)                            # the actor's mean
    a = a + mix(K_P e + K_D rates, T)   if trained with SAS     # Eqs. 14-17
    u = clip(a, 0, 1)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor


@dataclass(frozen=True)
class Affine:
    """Per-feature ``y = (x * mul - sub) / div + add`` on ``(*B, D)``, the form of TorchRL's
    ``ObservationNorm`` (either mode) and of the env's fixed scaling; each ``(D,)``."""

    mul: Tensor
    sub: Tensor
    div: Tensor
    add: Tensor

    @property
    def dim(self) -> int:
        return int(self.mul.numel())


@dataclass(frozen=True)
class History:
    """TorchRL's ``CatFrames(N, dim=-1)``: the last ``frames`` inputs of size ``in_dim``
    concatenated oldest first, ``(*B, frames * in_dim)``. After a reset the buffer is filled
    with the first input (``padding="same"``) or with ``padding_value`` (``"constant"``)."""

    frames: int
    in_dim: int
    padding: str = "same"
    padding_value: float = 0.0

    @property
    def state_dim(self) -> int:
        """Floats of memory: the ``frames - 1`` previous inputs."""
        return (self.frames - 1) * self.in_dim


@dataclass(frozen=True)
class Clip:
    """TorchRL's ``ClipTransform`` (and the clip of ``env.obs_norm``): ``clamp(x, low, high)``
    on every feature; an infinite bound is no bound."""

    low: float
    high: float


Stage = Affine | History | Clip


@dataclass(frozen=True)
class Mlp:
    """Tanh MLPs whose outputs are concatenated (one shared net, or one per rotor), mapped
    into action units: ``center + half_width * cat(net_j(x))``.

    Attributes:
        nets: per net, its ``(weight (out, in), bias (out,))`` layers; tanh between layers,
            none after the last.
        center: ``(A,)`` centre of the action range. half_width: ``(A,)`` its half-width.
    """

    nets: tuple[tuple[tuple[Tensor, Tensor], ...], ...]
    center: Tensor
    half_width: Tensor

    @property
    def in_dim(self) -> int:
        return int(self.nets[0][0][0].shape[1])


@dataclass(frozen=True)
class Sas:
    """The PD stability augmentation ``k(s)`` (Eqs. 16-17, sign of ``docs/deviations.md``)."""

    k_p: tuple[float, float, float]
    k_d: tuple[float, float, float]
    total_lift: float


@dataclass(frozen=True)
class ControllerSpec:
    """An exportable deterministic controller.

    Attributes:
        stages: observation stages, the env's own scaling first.
        mlp: the actor's mean.
        sas: the SAS law added to the actor's output, or None.
        meta: provenance and constants written into every export (variant, frames,
            checkpoint, angle and rate limits in rad and rad/s).
    """

    stages: tuple[Stage, ...]
    mlp: Mlp
    sas: Sas | None
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def state_dim(self) -> int:
        """Floats of controller memory (0 for a policy without history)."""
        return sum(s.state_dim for s in self.stages if isinstance(s, History))

    @property
    def stateful(self) -> bool:
        return any(isinstance(s, History) for s in self.stages)


def observation_scale(angle_limit: float, rate_limit: float) -> Affine:
    """The env's own normalisation (``docs/spec.md``): ``x * [1/angle_limit]*3 +
    [1/rate_limit]*3`` in float32, as ``QuadrotorAttitudeEnv`` computes it."""
    mul = torch.tensor([1.0 / angle_limit] * 3 + [1.0 / rate_limit] * 3, dtype=torch.float32)
    zero = torch.zeros(6)
    return Affine(mul=mul, sub=zero, div=torch.ones(6), add=zero)
