"""Dimension-wise clipping (DWC) math: Eqs. (10)-(13) in DISC's form (Han & Sung, 2019).

The paper's Eq. (13) multiplies ``min(rho_d A, clip(rho_d) A)`` over dimensions, which scales
as ``A^D`` and loses the sign of ``A`` for even ``D``; it is read as a typo for DISC's
objective, which clips each per-dimension ratio on the side that the sign of the advantage
makes binding and multiplies the clipped ratios (docs/deviations.md, row 10).

Shapes: ``log_ratio_dims`` is ``(*B, D)`` with ``log rho_{t,d} = log pi_d(a_d|s) -
log mu_d(a_d|s)`` (``mu`` the behaviour policy); ``advantage`` and per-sample weights are
``(*B, 1)`` (TorchRL's convention); masks are ``(*B,)`` bools, ``True`` for samples that count.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from quadrl.bounds import AGGREGATIONS


def masked_mean(x: Tensor, mask: Tensor | None = None, event_dims: int = 0) -> Tensor:
    """Mean of ``x`` over its batch dimensions, counting only samples where ``mask`` holds.

    Args:
        x: ``(*B, *E)`` values, with ``len(E) == event_dims``.
        mask: ``(*B,)`` bool, or ``None`` for all samples.
        event_dims: trailing dimensions kept in the result.

    Returns:
        ``E``-shaped mean (a scalar for ``event_dims=0``); 0 where no sample counts.
    """
    dims = tuple(range(x.ndim - event_dims))
    if mask is None:
        return x.mean(dim=dims) if dims else x
    m = mask.reshape(mask.shape + (1,) * event_dims)
    count = m.sum(dim=dims).clamp_min(1)
    # select, not multiply: masked-out entries may be non-finite
    return torch.where(m, x, torch.zeros_like(x)).sum(dim=dims) / count


def clip_log_bounds(clip_epsilon: float | Tensor, like: Tensor) -> tuple[Tensor, Tensor]:
    """``(log(1 - eps), log(1 + eps))``: the PPO band ``[1 - eps, 1 + eps]`` in log space."""
    eps = torch.as_tensor(clip_epsilon, dtype=like.dtype, device=like.device)
    return torch.log1p(-eps), torch.log1p(eps)


def dimension_wise_clip(
    log_ratio_dims: Tensor, advantage: Tensor, clip_epsilon: float | Tensor
) -> tuple[Tensor, Tensor]:
    """Sign-aware per-dimension clip of DISC (the per-dimension form of Eq. (10)).

    ``f_d = min(rho_d, clip(rho_d, 1 - eps, 1 + eps))`` if ``A >= 0``, else
    ``f_d = max(rho_d, clip(rho_d, 1 - eps, 1 + eps))``. So for ``A >= 0`` only
    ``rho_d > 1 + eps`` is clipped and for ``A < 0`` only ``rho_d < 1 - eps``: the side where
    the surrogate would gain from moving further. A clipped ``f_d`` is a constant, so that
    dimension's log-density gets no gradient; the other dimensions keep theirs. With
    ``D = 1``, ``f * A = min(rho A, clip(rho) A)``, PPO's Eq. (7).

    Args:
        log_ratio_dims: ``(*B, D)`` per-dimension log-ratios ``log rho_{t,d}``.
        advantage: ``(*B, 1)`` advantages.
        clip_epsilon: ``eps`` in ``(0, 1)``.

    Returns:
        ``log_f`` ``(*B, D)``: ``log f_d``; ``clipped`` ``(*B, D)`` bool: ``f_d`` is the bound.
    """
    lo, hi = clip_log_bounds(clip_epsilon, log_ratio_dims)
    optimistic = advantage >= 0
    clipped = torch.where(optimistic, log_ratio_dims > hi, log_ratio_dims < lo)
    bound = torch.where(optimistic, hi, lo)
    log_f = torch.where(clipped, bound, log_ratio_dims)
    return log_f, clipped


def dwc_weight(
    log_ratio_dims: Tensor,
    advantage: Tensor,
    clip_epsilon: float | Tensor,
    aggregation: str = "product",
) -> tuple[Tensor, Tensor]:
    """Per-sample importance weight ``r_t`` of the DWC surrogate ``r_t * A_t``.

    ``"product"`` (DISC): ``r_t = prod_d f_{t,d}``, formed as ``exp(sum_d log f_{t,d})``.
    ``"mean"`` (ablation, what stock ``ClipPPOLoss`` does with per-dimension log-probs):
    ``r_t = mean_d f_{t,d}``, so ``r_t A_t = mean_d min(rho_d A, clip(rho_d) A)``.

    Args:
        log_ratio_dims: ``(*B, D)``. advantage: ``(*B, 1)``. clip_epsilon: ``eps``.
        aggregation: ``"product"`` or ``"mean"``.

    Returns:
        ``weight`` ``(*B, 1)`` and ``clipped`` ``(*B, D)`` bool (see :func:`dimension_wise_clip`).
    """
    log_f, clipped = dimension_wise_clip(log_ratio_dims, advantage, clip_epsilon)
    if aggregation == "product":
        weight = log_f.sum(-1, keepdim=True).exp()
    elif aggregation == "mean":
        weight = log_f.exp().mean(-1, keepdim=True)
    else:
        raise ValueError(f"aggregation must be one of {AGGREGATIONS}, got {aggregation!r}")
    return weight, clipped


def surrogate_objective(
    weight: Tensor,
    advantage: Tensor,
    mask: Tensor | None = None,
    self_normalize: bool = True,
) -> Tensor:
    """Minibatch surrogate ``J = mean_t r_t A_t`` (the first term of Eq. (13)), to maximise.

    With ``self_normalize`` (DISC) it is divided by ``stop_gradient(mean_t r_t)``, which keeps
    the step size independent of the average weight level (it changes the value, not the
    direction of the gradient).

    Args:
        weight: ``(*B, 1)`` per-sample weights ``r_t``. advantage: ``(*B, 1)``.
        mask: ``(*B,)`` bool, samples that count.
        self_normalize: divide by the detached mean weight.

    Returns:
        Scalar objective (with gradient through ``weight``).
    """
    objective = masked_mean((weight * advantage).squeeze(-1), mask)
    if self_normalize:
        objective = objective / masked_mean(weight.detach().squeeze(-1), mask)
    return objective


def importance_sampling_loss(log_ratio_dims: Tensor, mask: Tensor | None = None) -> Tensor:
    """IS loss ``J_IS = mean_t 0.5 * (sum_d log rho_{t,d})^2`` (Eq. (11), DISC's "simple KL").

    The paper's Eq. (11) is the KL estimate DISC approximates by this squared joint log-ratio;
    the DISC code uses this form, over on-policy samples only.

    Args:
        log_ratio_dims: ``(*B, D)`` per-dimension log-ratios.
        mask: ``(*B,)`` bool, the (on-policy) samples that count.

    Returns:
        Scalar ``J_IS`` (with gradient).
    """
    return masked_mean(0.5 * log_ratio_dims.sum(-1).square(), mask)


def joint_clip_zero_gradient(
    log_ratio_joint: Tensor, advantage: Tensor, clip_epsilon: float | Tensor
) -> Tensor:
    """Samples whose gradient PPO's joint clip (Eq. (7)) kills.

    ``A >= 0`` and ``rho > 1 + eps``, or ``A < 0`` and ``rho < 1 - eps``, with
    ``rho = prod_d rho_d`` the joint ratio of Eq. (10).

    Args:
        log_ratio_joint: ``(*B,)`` joint log-ratios. advantage: ``(*B, 1)``.

    Returns:
        ``(*B,)`` bool.
    """
    lo, hi = clip_log_bounds(clip_epsilon, log_ratio_joint)
    adv = advantage.squeeze(-1)
    return torch.where(adv >= 0, log_ratio_joint > hi, log_ratio_joint < lo)


def is_weighted_normalize(advantage: Tensor, trace: Tensor, eps: float = 1e-8) -> Tensor:
    """DISC's advantage normalisation for reused batches (DISC.py l. 107-109).

    With ``c_t = min(1, rho_t)`` the truncated IS weights, the IS-weighted mean
    ``mean(c A) / mean(c)`` is subtracted ("the mean of min(1, rho) A must be zero as in
    IMPALA") and the result divided by ``std(c A) + eps`` (population std, as numpy's).
    With every ``c_t = 1`` this is plain standardisation.

    Args:
        advantage: ``(*B, 1)``. trace: ``(*B, 1)`` weights ``c_t`` in ``[0, 1]``.
        eps: added to the std.

    Returns:
        ``(*B, 1)`` normalised advantages.
    """
    weighted = trace * advantage
    centre = weighted.mean() / trace.mean()
    return (advantage - centre) / (weighted.std(correction=0) + eps)


def effective_sample_size(log_weight: Tensor, mask: Tensor | None = None) -> Tensor:
    """Normalised effective sample size ``(sum w)^2 / (N sum w^2)`` in ``(0, 1]``.

    Args:
        log_weight: ``(*B,)`` log importance weights (formed in log space for stability).
        mask: ``(*B,)`` bool, samples that count.

    Returns:
        Scalar ESS / N (1 when all weights are equal).
    """
    lw = log_weight.reshape(-1)
    if mask is not None:
        lw = lw[mask.reshape(-1)]
    if lw.numel() == 0:
        return torch.ones((), dtype=log_weight.dtype, device=log_weight.device)
    return (2 * torch.logsumexp(lw, 0) - torch.logsumexp(2 * lw, 0)).exp() / lw.numel()


def updated_alpha_is(
    alpha_is: float,
    mean_j_is: float,
    is_target: float,
    is_factor: float,
    bounds: tuple[float, float],
) -> float:
    """One step of the adaptive IS-loss weight, Eq. (12).

    ``alpha * 2`` if ``J_IS > k * J_target``, ``alpha / 2`` if ``J_IS < J_target / k``,
    unchanged otherwise, then clamped to ``bounds`` (DISC: ``[2^-10, 64]``).

    Args:
        alpha_is: current weight. mean_j_is: the iteration's mean ``J_IS``.
        is_target: ``J_target``. is_factor: ``k > 1`` (paper 2, DISC code 1.5).
        bounds: ``(low, high)``.

    Returns:
        The new weight.
    """
    if not math.isfinite(mean_j_is) or mean_j_is < 0:
        raise ValueError(f"mean_j_is must be a finite number >= 0, got {mean_j_is!r}")
    if mean_j_is > is_factor * is_target:  # Eq. 12
        alpha_is *= 2.0
    elif mean_j_is < is_target / is_factor:
        alpha_is /= 2.0
    return min(max(alpha_is, bounds[0]), bounds[1])
