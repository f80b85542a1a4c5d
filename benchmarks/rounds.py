"""The order of interleaved benchmark rounds, shared by the env and training benchmarks."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeVar

T = TypeVar("T")


def rotated(items: Sequence[T], r: int) -> list[T]:
    """``items`` started at position ``r mod len``: round ``r`` of a rotation in which each
    item runs first once in every ``len(items)`` rounds (and after a different one), so
    that neither load drift nor the process's warming up favours a fixed position."""
    if not items:
        return []
    k = r % len(items)
    return [*items[k:], *items[:k]]
