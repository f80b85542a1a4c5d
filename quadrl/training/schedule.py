"""The learning-rate schedule: linear decay to 0 at the end of the budget, resumable.

Without a resume, ``lr(k) = lr_0 (1 - k / n)`` for iteration ``k`` of ``n`` (CleanRL's
annealing). A resume with a larger budget ``n'`` continues from the rate reached so far
instead of jumping back up: the anchor moves to ``(k_0, lr(k_0))`` and
``lr(k) = lr(k_0) (n' - k) / (n' - k_0)``. For an unchanged budget this equals the
uninterrupted schedule exactly, so a plain resume stays bit-identical.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class LinearDecay:
    """``lr(k) = anchor_lr (end - k) / (end - anchor_iter)`` (iterations, not frames)."""

    anchor_iter: int
    anchor_lr: float
    end: int

    def lr(self, iteration: int) -> float:
        """Rate of the update at ``iteration`` (0-based); 0 from ``end`` on."""
        if iteration >= self.end:
            return 0.0
        # written as 1 - k/n so that a fresh run's rates are bit-identical to CleanRL's form
        span = self.end - self.anchor_iter
        return self.anchor_lr * (1.0 - (iteration - self.anchor_iter) / span)

    def extended(self, iteration: int, end: int) -> LinearDecay:
        """The same schedule continued from ``iteration`` to a new ``end``."""
        if end == self.end:
            return self
        return LinearDecay(iteration, self.lr(iteration), end)

    def state(self) -> list[float]:
        return [self.anchor_iter, self.anchor_lr, self.end]

    @classmethod
    def from_checkpoint(cls, payload: dict[str, Any] | None, lr: float, end: int) -> LinearDecay:
        """The schedule stored in a checkpoint, or the plain one (``lr`` over ``end``
        iterations) for a fresh run or a checkpoint written before schedules were stored."""
        return cls.from_state((payload or {}).get("lr_schedule"), lr, end)

    @classmethod
    def from_state(cls, state: list[float] | None, lr: float, end: int) -> LinearDecay:
        """The schedule of :meth:`state`'s output, or the plain one (``lr`` over ``end``
        iterations) where ``state`` is None."""
        if state is None:
            return cls(0, lr, end)
        return cls(int(state[0]), float(state[1]), int(state[2]))
