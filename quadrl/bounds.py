"""The valid values of the hyperparameters that a library constructor and the config
schema both take (the learning ones, and the env's reward weights, penalties and episode
length): each bound is defined once, here, and reported under the caller's
name for the value (a constructor argument, or the config key).

The rule (``docs/architecture.md``, Validation): a bound lives with the lowest layer that
takes the value. The airframe's bounds are the dynamics' own (``QuadrotorParams``,
:func:`quadrl.dynamics.nonideal.check_value`); the losses', the reuse buffer's and the SAS
transform's are here, below both :mod:`quadrl.config` (which checks a config at load time,
before any work) and the constructors (which check what Python callers pass). Each check
raises ``ValueError("<name>=<value> is invalid: expected <what>")``; the schema re-raises
it as :class:`~quadrl.errors.ConfigError`.
"""

from __future__ import annotations

import math
from typing import Any

AGGREGATIONS = ("product", "mean")
"""How DWC combines the per-dimension clipped ratios (Eq. 11): ``product`` (DISC) or
``mean``."""


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def require(cond: bool, name: str, value: Any, expected: str) -> None:
    """Raise ``ValueError("<name>=<value!r> is invalid: expected <expected>")`` unless
    ``cond``."""
    if not cond:
        raise ValueError(f"{name}={value!r} is invalid: expected {expected}")


def nonnegative(value: Any, name: str) -> None:
    """A finite number ``>= 0`` (reward weights and penalties, ranges in degrees)."""
    require(_finite(value) and value >= 0, name, value, "a finite number >= 0")


def positive(value: Any, name: str) -> None:
    """A finite number ``> 0``."""
    require(_finite(value) and value > 0, name, value, "a finite number > 0")


def whole_steps(length_s: Any, dt: float, name: str = "episode_length_s") -> int:
    """A duration that is a whole number (>= 1) of control steps of ``dt`` seconds, to a
    relative 1e-6 (so that ``500 * 0.02`` passes); returns the number of steps. A length
    between steps is refused, not rounded."""
    positive(length_s, name)
    steps = length_s / dt
    ok = steps >= 1 - 1e-9 and abs(steps - round(steps)) < 1e-6 * max(1.0, steps)
    require(ok, name, length_s, f"a whole number (>= 1) of dt={dt} s steps")
    return max(1, round(steps))


def count(value: Any, name: str) -> None:
    """A batch size such as ``num_envs``: an int ``>= 1``."""
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= 1
    require(ok, name, value, "an int >= 1")


def angle_range(values: Any, limit_deg: float, name: str, shown: Any = None) -> None:
    """Half-widths of a uniform angle draw (start or target), in degrees: each finite and in
    ``[0, limit_deg]``. ``values``: a number or a flat sequence; ``shown``: what the message
    prints (default ``values``)."""
    vals = list(values) if isinstance(values, list | tuple) else [values]
    ok = all(_finite(v) and 0 <= v <= limit_deg for v in vals)
    expected = f"finite values in [0, {limit_deg:g}] deg (the angle limit)"
    require(ok, name, values if shown is None else shown, expected)


def angles(
    values: Any, limit_deg: float, name: str, shown: Any = None, size: int | None = None
) -> None:
    """Attitudes (start or target), in degrees: each finite and inside the envelope,
    ``|angle| <= limit_deg`` (the env terminates beyond it). ``values``: a flat sequence
    (of ``size`` angles when given); ``shown``: what the message prints (default
    ``values``)."""
    vals = list(values)
    ok = all(_finite(v) and abs(v) <= limit_deg for v in vals)
    ok = ok and (size is None or len(vals) == size)
    count = f"{size} " if size is not None and len(vals) != size else ""  # name the miscount
    expected = f"{count}finite angles inside the +-{limit_deg:g} deg envelope"
    require(ok, name, values if shown is None else shown, expected)


def clip_epsilon(value: Any, name: str = "clip_epsilon") -> None:
    """PPO's clip range eps (Eqs. 6, 13): ``0 < eps < 1``."""
    require(_finite(value) and 0 < value < 1, name, value, "0 < clip_epsilon < 1")


def aggregation(value: Any, name: str = "aggregation") -> None:
    require(value in AGGREGATIONS, name, value, f"one of {AGGREGATIONS}")


def is_target(value: Any, name: str = "is_target") -> None:
    """J_target of Eq. 12: ``> 0``."""
    require(_finite(value) and value > 0, name, value, "> 0")


def is_factor(value: Any, name: str = "is_factor") -> None:
    """k of Eq. 12: ``> 1``."""
    require(_finite(value) and value > 1, name, value, "> 1")


def alpha_is(
    init: Any,
    low: Any,
    high: Any,
    name: str = "alpha_is_init",
    bounds_name: str = "alpha_is_bounds",
) -> None:
    """alpha_IS's clamp and start (Eq. 12): ``0 < low <= high``, ``low <= init <= high``."""
    ok = _finite(low) and _finite(high) and 0 < low <= high
    require(ok, bounds_name, (low, high), "(low, high) with 0 < low <= high")
    require(_finite(init) and low <= init <= high, name, init, f"in [{low}, {high}]")


def discount(value: Any, name: str) -> None:
    """gamma or lambda of GAE: in ``[0, 1]``."""
    require(_finite(value) and 0 <= value <= 1, name, value, "in [0, 1]")


def reuse_capacity(value: Any, name: str = "capacity") -> None:
    """Batches DISC's reuse buffer keeps: an int ``>= 1``."""
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= 1
    require(ok, name, value, "an int >= 1")


def ratio_deviation(value: Any, name: str = "max_ratio_deviation") -> None:
    """Largest mean ``|rho_d - 1|`` of a reused batch: ``> 0``."""
    require(_finite(value) and value > 0, name, value, "> 0")


def residual_limit(value: Any, name: str = "residual_limit") -> None:
    """Half-width of the SAS residual action (throttle): ``> 0``."""
    require(_finite(value) and value > 0, name, value, "> 0")
