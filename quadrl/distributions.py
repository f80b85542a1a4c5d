"""Per-dimension views of a factorised action distribution (Eq. 9).

DWC needs ``log pi_d(a_d | s)`` for each action dimension ``d`` separately, not only the
joint ``log pi(a | s) = sum_d log pi_d(a_d | s)``. Both a TorchRL ``IndependentNormal``
(an ``Independent`` over a per-dimension ``Normal``) and a plain per-dimension ``Normal``
are supported.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor
from torch.distributions import Distribution, Independent


def per_dimension_distribution(dist: Distribution) -> Distribution:
    """The per-dimension factor distribution of ``dist`` (Eq. 9).

    Args:
        dist: an ``Independent`` with one reinterpreted batch dimension (e.g. TorchRL's
            ``IndependentNormal``), or a distribution whose ``event_shape`` is ``()`` (e.g.
            a plain ``Normal`` with batch shape ``(*B, D)``).

    Returns:
        A distribution with batch shape ``(*B, D)`` and event shape ``()``.

    Raises:
        TypeError: if ``dist`` does not factorise over the last action dimension.
    """
    base = dist
    if isinstance(dist, Independent):
        if dist.reinterpreted_batch_ndims != 1:
            raise TypeError(
                "expected an Independent distribution over one action dimension, got "
                f"reinterpreted_batch_ndims={dist.reinterpreted_batch_ndims}"
            )
        base = dist.base_dist
    if base.event_shape != torch.Size([]):
        raise TypeError(
            f"cannot split {type(dist).__name__} with event shape {tuple(dist.event_shape)} "
            "into per-dimension factors: use an IndependentNormal or a per-dimension Normal"
        )
    return base


def per_dimension_log_prob(dist: Distribution, action: Tensor) -> Tensor:
    """Per-dimension log-density ``log pi_d(a_d | s)`` of ``action`` (Eq. 9).

    Args:
        dist: see :func:`per_dimension_distribution`.
        action: ``(*B, D)`` actions.

    Returns:
        ``(*B, D)`` log-densities; their sum over ``D`` is the joint log-density.
    """
    log_prob = per_dimension_distribution(dist).log_prob(action)
    if log_prob.shape != action.shape:
        raise ValueError(
            f"per-dimension log-prob has shape {tuple(log_prob.shape)}, expected the action "
            f"shape {tuple(action.shape)}"
        )
    return log_prob


_LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


def gaussian_log_prob(loc: Tensor, scale: Tensor, value: Tensor) -> Tensor:
    """Per-dimension Gaussian log-density ``log N(value; loc, scale)`` (Eq. 9), ``(*B, D)``.

    The arithmetic of ``torch.distributions.Normal.log_prob`` op for op (so the numbers are
    bitwise those of TorchRL's ``IndependentNormal`` before its sum over ``D``), without
    building a distribution object: the collection policy and the lean losses call it once
    per step / minibatch on tensors they already hold.

    Args:
        loc: ``(*B, D)`` means. scale: ``(*B, D)`` standard deviations (> 0).
        value: ``(*B, D)`` actions.
    """
    var = scale**2
    return -((value - loc) ** 2) / (2 * var) - scale.log() - _LOG_SQRT_2PI


def gaussian_entropy(scale: Tensor) -> Tensor:
    """Per-dimension Gaussian entropy ``0.5 + 0.5 log(2 pi) + log(scale)``, ``(*B, D)``
    (``torch.distributions.Normal.entropy`` op for op)."""
    return 0.5 + 0.5 * math.log(2 * math.pi) + torch.log(scale)


def joint_distribution(dist: Distribution) -> Distribution:
    """``dist`` as one distribution over the whole action vector (event shape ``(D,)``).

    Used for the entropy of the joint policy, ``H = sum_d H_d``.
    """
    if isinstance(dist, Independent):
        return dist
    return Independent(per_dimension_distribution(dist), 1)
