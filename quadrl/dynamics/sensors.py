"""Attitude and rate sensor model: per-episode bias plus white Gaussian noise. Pure torch."""

from __future__ import annotations

import torch
from torch import Tensor


def draw_bias(half_range: Tensor, generator: torch.Generator | None = None) -> Tensor:
    """``(N, 6)`` biases uniform in ``+-half_range`` (``half_range`` ``(N, 6)``, rad and
    rad/s), drawn once per episode."""
    u = torch.rand(
        half_range.shape, generator=generator, device=half_range.device, dtype=half_range.dtype
    )
    return (2.0 * u - 1.0) * half_range


def measure(
    state: Tensor, bias: Tensor, std: Tensor, generator: torch.Generator | None = None
) -> Tensor:
    """``(N, 6)`` measured ``[attitude, rates]``: true state + bias + ``N(0, std^2)`` noise.

    Args:
        state: ``(N, 6)`` true attitude (rad) and rates (rad/s).
        bias: ``(N, 6)`` per-episode bias (same units).
        std: ``(N, 6)`` noise standard deviations (same units).
    """
    noise = torch.randn(state.shape, generator=generator, device=state.device, dtype=state.dtype)
    return state + bias + std * noise
