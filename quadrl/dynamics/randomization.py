"""Per-env domain randomisation: named ranges, drawn uniformly or log-uniformly at reset.

A range is written ``(low, high)`` (uniform) or ``(low, high, "log_uniform")``; a
*distribution* maps field names (physical fields of
:class:`~quadrl.dynamics.QuadrotorParams` and fields of
:class:`~quadrl.dynamics.NonidealParams`) to ranges. Integer fields (the command delay)
are drawn uniformly over the whole numbers of ``[low, high]``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import torch

from quadrl.dynamics.nonideal import INTEGER_FIELDS, NonidealParams, check_value
from quadrl.dynamics.params import QuadrotorParams

DISTS = ("uniform", "log_uniform")


def randomisable_fields() -> tuple[str, ...]:
    """Every field a distribution may name."""
    return QuadrotorParams.physical_fields() + NonidealParams.fields()


@dataclass(frozen=True)
class Range:
    """A closed interval and how values are drawn from it.

    Attributes:
        low: lower end (field units). high: upper end (>= low).
        dist: ``"uniform"`` or ``"log_uniform"`` (needs ``low > 0``).
    """

    low: float
    high: float
    dist: str = "uniform"

    def overlaps(self, other: Range) -> bool:
        """Whether the two closed intervals share a point."""
        return self.low <= other.high and other.low <= self.high


def parse_range(name: str, spec: Any, where: str = "randomize") -> Range:
    """A :class:`Range` from ``[low, high]``, ``[low, high, dist]`` or a mapping with
    ``low``, ``high`` and optionally ``dist``; raises ValueError naming ``where[name]``."""
    if name not in randomisable_fields():
        raise ValueError(
            f"{where}: unknown parameter {name!r}; expected one of {randomisable_fields()}"
        )
    if isinstance(spec, Range):
        parts: Sequence[Any] = (spec.low, spec.high, spec.dist)
    elif isinstance(spec, Mapping):
        parts = (spec.get("low"), spec.get("high"), spec.get("dist", "uniform"))
    else:
        parts = tuple(spec) if isinstance(spec, Sequence) and not isinstance(spec, str) else ()
    ok = len(parts) in (2, 3) and all(
        isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
        for x in parts[:2]
    )
    if not ok or float(parts[0]) > float(parts[1]):
        raise ValueError(
            f"{where}[{name!r}] needs finite low <= high, got {spec!r} "
            f"(expected [low, high] or [low, high, dist])"
        )
    dist = str(parts[2]) if len(parts) == 3 else "uniform"
    if dist not in DISTS:
        raise ValueError(f"{where}[{name!r}]: dist must be one of {DISTS}, got {dist!r}")
    low, high = float(parts[0]), float(parts[1])
    if dist == "log_uniform" and name in INTEGER_FIELDS:  # draw() would ignore it
        raise ValueError(
            f"{where}[{name!r}]: an integer field is drawn uniformly over the whole numbers "
            f"of [low, high]; dist must be 'uniform', got {dist!r}"
        )
    if dist == "log_uniform" and low <= 0:
        raise ValueError(f"{where}[{name!r}]: log_uniform needs low > 0, got {low!r}")
    for end in (low, high):  # the ends must be valid values of the field
        try:
            check_field_value(name, end)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{where}[{name!r}]={spec!r} is invalid: {err}") from None
    return Range(low, high, dist)


def check_field_value(name: str, value: float) -> None:
    """Raise ValueError/TypeError unless ``value`` is a valid value of field ``name``."""
    if name in QuadrotorParams.physical_fields():
        QuadrotorParams().replace(**{name: float(value)})
    else:
        check_value(name, int(value) if name in INTEGER_FIELDS and value == int(value) else value)


def parse_distribution(
    spec: Mapping[str, Any] | None, where: str = "randomize"
) -> dict[str, Range]:
    """``{field: Range}`` from a mapping of field names to range specs (None = empty)."""
    return {str(k): parse_range(str(k), v, where) for k, v in (spec or {}).items()}


def draw(
    name: str,
    r: Range,
    n: int,
    generator: torch.Generator | None,
    device: torch.device | str,
) -> torch.Tensor:
    """``(n,)`` float64 values of field ``name`` drawn from ``r``."""
    u = torch.rand(n, generator=generator, device=device, dtype=torch.float64)
    if name in INTEGER_FIELDS:
        lo, hi = math.ceil(r.low), math.floor(r.high)
        return (lo + torch.floor(u * (hi - lo + 1))).clamp(max=hi)
    if r.dist == "log_uniform":
        return torch.exp(math.log(r.low) + (math.log(r.high) - math.log(r.low)) * u)
    return r.low + (r.high - r.low) * u


def overlapping(a: Mapping[str, Range], b: Mapping[str, Range]) -> list[str]:
    """Fields that both distributions randomise over intersecting intervals."""
    return [k for k in a if k in b and a[k].overlaps(b[k])]
