"""The statistical rule behind every verdict, and the convergence measure. numpy only.

The interval itself is :func:`quadrl.results.stats.t_interval` (re-exported here as
``stats.t_interval`` / ``stats.Interval`` for the claims; the same objects).

Rule (written in the report): for a claim "A is better than B" the per-seed differences
``d_i`` are oriented so that ``d > 0`` supports the claim (``d = B - A`` for a
lower-is-better measure), paired by seed (a deterministic baseline is one number for all
seeds). With ``n >= 2`` seeds the 95 % Student-t interval of the mean difference gives:

- ``holds``: the interval lies above 0;
- ``does not hold``: it lies below 0 (the opposite is supported);
- ``inconclusive``: it contains 0, or ``n < 2``.

Censoring (a run that never converged is counted at its budget, a lower bound of its true
time): a censored run on the claimed-better side rules out ``holds``, one on the other
side rules out ``does not hold``; either becomes ``inconclusive``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from quadrl.results.stats import Interval, t_interval

HOLDS = "holds"
FAILS = "does not hold"
INCONCLUSIVE = "inconclusive"
NOT_TESTED = "not tested"
"""The mechanism a claim is about did not act in that regime (the verdict rule,
:data:`quadrl.apps.reproduce.spec.BINDING_CUT`), or the quantity was not measured."""
NOT_MEASURED = "not measured"
"""Seconds (claim 8) when the runs shared the machine with other jobs."""
VERDICTS = (HOLDS, FAILS, INCONCLUSIVE, NOT_TESTED, NOT_MEASURED)
_UNTESTED = (NOT_TESTED, NOT_MEASURED)


def verdict(ci: Interval) -> str:
    """The rule of the module docstring on an interval of oriented differences."""
    if ci.n < 2 or not (math.isfinite(ci.low) and math.isfinite(ci.high)):
        return INCONCLUSIVE
    if ci.low > 0:
        return HOLDS
    if ci.high < 0:
        return FAILS
    return INCONCLUSIVE


def combine(verdicts: Iterable[str]) -> str:
    """A claim made of parts: ``holds`` if every part holds, ``does not hold`` if any part
    does not, else ``inconclusive`` (also for no parts); ``not tested`` when every part is
    not tested (parts not tested are otherwise left out)."""
    vs = list(verdicts)
    if vs and all(v in _UNTESTED for v in vs):
        return NOT_MEASURED if all(v == NOT_MEASURED for v in vs) else NOT_TESTED
    vs = [v for v in vs if v not in _UNTESTED]
    if vs and all(v == HOLDS for v in vs):
        return HOLDS
    if any(v == FAILS for v in vs):
        return FAILS
    return INCONCLUSIVE


@dataclass
class Comparison:
    """A paired test of "A is better than B" on one measure.

    Attributes:
        a: claimed-better side, value per seed.
        b: the other side, per seed (or one number for all seeds: a deterministic baseline).
        higher_is_better: orientation of the measure.
        diff: interval of the oriented differences (``> 0`` supports the claim).
        verdict: from :func:`verdict` and the censoring guards.
        notes: what changed the verdict, if anything.
    """

    a: dict[int, float]
    b: dict[int, float] | float
    higher_is_better: bool
    diff: Interval
    verdict: str
    notes: list[str] = field(default_factory=list)

    @property
    def a_ci(self) -> Interval:
        return t_interval(list(self.a.values()))

    @property
    def b_ci(self) -> Interval:
        if isinstance(self.b, dict):
            return t_interval(list(self.b.values()))
        return Interval(self.b, math.nan, math.nan, 1, math.nan)


def compare(
    a: Mapping[int, float],
    b: Mapping[int, float] | float,
    higher_is_better: bool,
    level: float = 0.95,
    censored_a: Iterable[int] = (),
    censored_b: Iterable[int] = (),
) -> Comparison:
    """Test "A is better than B", paired by seed (seeds in both, finite on both sides).

    Args:
        a: per-seed values of the claimed-better side.
        b: per-seed values of the other side, or one value (deterministic baseline).
        higher_is_better: True for a return, False for an error or a time.
        level: confidence level.
        censored_a: seeds whose A value is a censored lower bound (never converged).
        censored_b: the same for B.
    """
    a = {int(k): float(v) for k, v in a.items()}
    b_map = (
        {k: float(b) for k in a}
        if not isinstance(b, Mapping)
        else {int(k): float(v) for k, v in b.items()}
    )
    seeds = sorted(k for k in a if k in b_map and math.isfinite(a[k]) and math.isfinite(b_map[k]))
    sign = 1.0 if higher_is_better else -1.0
    d = [sign * (a[k] - b_map[k]) for k in seeds]
    ci = t_interval(d, level)
    v = verdict(ci)
    notes = []
    cens_a = sorted(set(censored_a) & set(seeds))
    cens_b = sorted(set(censored_b) & set(seeds))
    if v == HOLDS and cens_a:
        v = INCONCLUSIVE
        notes.append(f"claimed-better side censored in seeds {cens_a}: 'holds' ruled out")
    if v == FAILS and cens_b:
        v = INCONCLUSIVE
        notes.append(f"other side censored in seeds {cens_b}: 'does not hold' ruled out")
    b_out: dict[int, float] | float = dict(b_map) if isinstance(b, Mapping) else float(b)
    return Comparison(dict(a), b_out, higher_is_better, ci, v, notes)


# ------------------------------------------------------------------------- convergence
def trailing_mean(
    steps: NDArray[np.float64], values: NDArray[np.float64], window: float
) -> NDArray[np.float64]:
    """Mean of the values logged in ``(step - window, step]`` at every step (a window
    narrower than the log spacing leaves the values as they are)."""
    steps = np.asarray(steps, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    out = np.empty_like(values)
    for i, s in enumerate(steps):
        sel = (steps > s - window) & (steps <= s)
        out[i] = values[sel].mean()
    return out


def first_sustained(steps: ArrayLike, smoothed: ArrayLike, threshold: float) -> float | None:
    """First step from which every (smoothed) value is ``>= threshold``; None if the last
    one is below it (never converged within the log)."""
    s = np.asarray(steps, dtype=np.float64)
    y = np.asarray(smoothed, dtype=np.float64)
    if y.size == 0 or not y[-1] >= threshold:
        return None
    below = np.flatnonzero(~(y >= threshold))
    return float(s[0] if below.size == 0 else s[below[-1] + 1])


def final_mean(steps: ArrayLike, values: ArrayLike, total: float, fraction: float) -> float:
    """Mean of the points logged in the last ``fraction`` of ``total`` frames (the last
    point if none lies there); NaN for an empty log."""
    s = np.asarray(steps, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return math.nan
    sel = s >= (1.0 - fraction) * total
    return float(v[sel].mean() if sel.any() else v[-1])


def common_threshold(
    curves: Mapping[str, list[tuple[NDArray[np.float64], NDArray[np.float64]]]],
    finals: Mapping[str, list[float]],
    fraction: float,
) -> tuple[float, float, float]:
    """``(T, R_lo, R_hi)`` of :class:`~quadrl.apps.reproduce.spec.ConvergenceRule`.

    Args:
        curves: per variant, the smoothed ``(steps, values)`` of every run.
        finals: per variant, every run's final return (non-finite ones, runs without a
            logged return, are left out).
        fraction: where between ``R_lo`` and ``R_hi`` the threshold lies.
    """
    lows = [float(np.min(y)) for runs in curves.values() for _, y in runs if len(y)]
    finite = [np.asarray(v, dtype=np.float64) for v in finals.values()]
    seed_means = [float(v[np.isfinite(v)].mean()) for v in finite if np.isfinite(v).any()]
    if not lows or not seed_means:
        return math.nan, math.nan, math.nan
    r_lo, r_hi = min(lows), min(seed_means)
    if r_hi <= r_lo:
        return r_hi, r_lo, r_hi
    return r_lo + fraction * (r_hi - r_lo), r_lo, r_hi
