"""Divergence guard: a non-finite loss, gradient norm or parameter stops training.

Checked after every update and before the iteration is logged or checkpointed, so that the
checkpoint on disk stays the last good one (resumable and evaluable) and the CSV holds no
NaN rows.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
from torch import nn

from quadrl.errors import DivergenceError


def check_finite(
    stats: dict[str, float],
    module: nn.Module,
    iteration: int,
    checkpoint: Path,
    saved_iteration: int | None,
) -> None:
    """Raise :class:`DivergenceError` naming the iteration and what went non-finite.

    Args:
        stats: the update's means (``loss_*``, ``grad_norm``, ...); a NaN in any minibatch
            makes its mean NaN.
        module: the loss module whose parameters (actor, critic, alpha_IS) are checked.
        iteration: the 1-based iteration that was just updated.
        checkpoint: where the last good checkpoint lives.
        saved_iteration: that checkpoint's iteration, None if none was written yet.
    """
    stats_bad = [k for k, v in stats.items() if isinstance(v, float) and not math.isfinite(v)]
    stats_bad.sort(key=lambda k: (not k.startswith("loss_"), k != "grad_norm"))  # causes first
    params_bad = [
        name for name, p in module.named_parameters() if not bool(torch.isfinite(p).all())
    ]
    if not stats_bad and not params_bad:
        return
    parts = []
    if stats_bad:  # a NaN loss makes every later term NaN too: the first few say enough
        more = f" and {len(stats_bad) - 4} more" if len(stats_bad) > 4 else ""
        parts.append(", ".join(stats_bad[:4]) + more)
    if params_bad:
        more = ", ..." if len(params_bad) > 2 else ""
        parts.append(f"{len(params_bad)} parameter tensor(s) ({', '.join(params_bad[:2])}{more})")
    kept = (
        f"the last good checkpoint (iteration {saved_iteration}) is kept unchanged at {checkpoint}"
        if saved_iteration is not None
        else "no checkpoint had been written yet"
    )
    raise DivergenceError(
        f"training diverged at iteration {iteration}: non-finite {'; '.join(parts)}; {kept}. "
        "Lower optim.lr or optim.max_grad_norm and start a new run"
    )
