"""Across-run statistics: mean, sample std and the Student-t interval. numpy and scipy.

One definition serves the per-scenario aggregates of ``summary.json``
(:func:`aggregate`, element by element over the first axis), the seed intervals and paired
tests of the reproduction report and the robustness report (:func:`t_interval`, one set of
values). Non-finite values (``NaN`` undefined, ``inf`` never happened) are left out; with
fewer than two finite values the std and the interval are NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


def student_t_quantile(p: float, df: float) -> float:
    """Quantile of Student's t with ``df`` degrees of freedom (``scipy.stats.t.ppf``).

    Args:
        p: probability in (0, 1).
        df: degrees of freedom, > 0.
    """
    if not 0 < p < 1:
        raise ValueError(f"p must be in (0, 1), got {p!r}")
    if not df > 0:
        raise ValueError(f"df must be > 0, got {df!r}")
    import scipy.stats  # here: a second of import that a config refusal need not pay

    return float(scipy.stats.t.ppf(p, df))


def aggregate(values: ArrayLike, level: float = 0.95) -> dict[str, Any]:
    """Mean, sample std and two-sided ``level`` Student-t interval over the first axis.

    Non-finite entries are left out element by element; ``n`` says how many finite values
    each statistic used. With ``n < 2`` the std and the interval are NaN.

    Args:
        values: ``(n, *S)`` one row per run or seed.
        level: confidence level of the interval, in (0, 1).

    Returns:
        ``{"mean", "std", "ci_low", "ci_high"}`` arrays of shape ``S`` and ``"n"`` (ints).
    """
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    v = np.asarray(values, dtype=np.float64)
    if v.ndim == 0 or v.shape[0] == 0:
        raise ValueError(f"aggregate needs at least one row, got shape {v.shape}")
    finite = np.isfinite(v)
    n = finite.sum(axis=0)
    x = np.where(finite, v, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, x.sum(axis=0) / n, np.nan)
        dev = np.where(finite, v - mean, 0.0)
        std = np.where(n > 1, np.sqrt((dev**2).sum(axis=0) / (n - 1)), np.nan)
        t = np.vectorize(
            lambda k: student_t_quantile(0.5 + level / 2, k - 1) if k > 1 else np.nan,
            otypes=[np.float64],
        )(n)
        half = t * std / np.sqrt(n)
    return {"mean": mean, "std": std, "ci_low": mean - half, "ci_high": mean + half, "n": n}


@dataclass(frozen=True)
class Interval:
    """Mean and Student-t interval of the finite values (NaN bounds when ``n < 2``)."""

    mean: float
    low: float
    high: float
    n: int
    std: float


def t_interval(values: ArrayLike, level: float = 0.95) -> Interval:
    """:func:`aggregate` of one set of values (flattened; non-finite ones left out).

    Args:
        values: any shape; every finite entry is one observation.
        level: confidence level of the interval, in (0, 1).
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return Interval(math.nan, math.nan, math.nan, 0, math.nan)
    a = aggregate(v, level)
    return Interval(
        float(a["mean"]), float(a["ci_low"]), float(a["ci_high"]), int(a["n"]), float(a["std"])
    )
