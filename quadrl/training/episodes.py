"""The logged episode statistics: a window over the most recent finished episodes."""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase


class EpisodeWindow:
    """Statistics of the most recent ``size`` finished episodes.

    Episodes of a batched env end in waves (all truncate together) with crashes trickling
    in between, so a per-iteration mean swings between "all episodes" and "a few crashes";
    a window over the last ``size`` episodes (default: one per env) gives a steady curve.

    Attributes:
        returns, lengths, crashed: ``(<= size,)`` float CPU tensors, oldest first: the
            episodes' undiscounted returns, their lengths (steps) and 1.0 where they ended
            by termination.
    """

    def __init__(self, size: int) -> None:
        self.size = size
        self.returns = torch.empty(0)
        self.lengths = torch.empty(0)
        self.crashed = torch.empty(0)

    def add(self, batch: TensorDictBase) -> int:
        """Add the episodes that end in a collected ``(N, T)`` batch; returns their number."""
        done = batch.get(("next", "done")).squeeze(-1)
        if not bool(done.any()):
            return 0
        # time-major order so that the window keeps the most recent episodes
        done_t = done.transpose(0, 1)

        def pick(key):
            return batch.get(("next", key)).squeeze(-1).transpose(0, 1)[done_t].float().cpu()

        self.returns = torch.cat((self.returns, pick("episode_reward")))[-self.size :]
        self.lengths = torch.cat((self.lengths, pick("step_count")))[-self.size :]
        self.crashed = torch.cat((self.crashed, pick("terminated")))[-self.size :]
        return int(done.sum())

    def stats(self) -> dict[str, float]:
        """``return_mean``, ``episode_length_mean`` and ``crash_fraction`` over the window
        (empty before the first episode ends)."""
        if self.returns.numel() == 0:
            return {}
        return {
            "return_mean": float(self.returns.mean()),
            "episode_length_mean": float(self.lengths.mean()),
            "crash_fraction": float(self.crashed.mean()),
        }

    def state_dict(self) -> dict[str, Any]:
        """The window's episodes: :attr:`returns`, :attr:`lengths` and :attr:`crashed`
        themselves (:meth:`add` replaces them, never writes into them)."""
        return {"returns": self.returns, "lengths": self.lengths, "crashed": self.crashed}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s episodes (moved to the CPU).

        Raises:
            ValueError: the three entries differ in length.
        """
        returns, lengths, crashed = (
            torch.as_tensor(state_dict[k]).cpu() for k in ("returns", "lengths", "crashed")
        )
        if not returns.shape == lengths.shape == crashed.shape:
            raise ValueError(
                "episode window state: returns, lengths and crashed differ in shape "
                f"({tuple(returns.shape)}, {tuple(lengths.shape)}, {tuple(crashed.shape)})"
            )
        self.returns, self.lengths, self.crashed = returns, lengths, crashed
