"""Minibatches gathered from one packed ``(M, K)`` tensor per dtype instead of key by key.

An update draws ``num_epochs x num_minibatches`` minibatches from the same ``(M,)`` samples.
Gathering a TensorDict minibatch costs one advanced-indexing call per key (``t[index]``,
what ``TensorStorage.get`` does); packing the loss's keys once per iteration into one
``(M, K)`` tensor per dtype makes a minibatch a single ``index_select`` per dtype, and
each key a view of its columns. The values are the same copies of the same rows, bit for
bit; only the number and kind of gather calls change (measured in docs/benchmarks.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor


@dataclass(frozen=True)
class Field:
    """One key's place in a packed group: columns ``[start, stop)`` of the group's
    ``(M, K)`` tensor, and the key's trailing shape (``()`` for an ``(M,)`` entry)."""

    key: str
    group: str
    start: int
    stop: int
    shape: tuple[int, ...]


@dataclass(frozen=True)
class PackedLayout:
    """Where each key of a flat ``(M,)`` TensorDict sits in its dtype's packed tensor.

    Build it with :meth:`of`, pack a batch with :meth:`pack` (a TensorDict of one
    ``(M, K)`` tensor per dtype, e.g. ``{"float32": (M, 17)}``), and turn gathered rows
    back into the keys with :meth:`unpack`.
    """

    fields: tuple[Field, ...]
    dtypes: dict[str, torch.dtype]

    @classmethod
    def of(cls, data: TensorDictBase) -> PackedLayout:
        """The layout of ``data``: flat keys (no nesting), one batch dimension.

        Raises:
            ValueError: ``data`` is nested or has more than one batch dimension.
        """
        if data.batch_dims != 1:
            raise ValueError(f"packing needs a flat (M,) batch, got batch size {data.batch_size}")
        fields, widths, dtypes = [], dict[str, int](), dict[str, torch.dtype]()
        for key, value in data.items():
            if not isinstance(key, str) or not isinstance(value, Tensor):
                raise ValueError(f"packing needs flat tensor entries, got {key!r}")
            group = str(value.dtype).removeprefix("torch.")
            shape = tuple(value.shape[1:])
            start = widths.get(group, 0)
            widths[group] = start + math.prod(shape)
            dtypes[group] = value.dtype
            fields.append(Field(key, group, start, widths[group], shape))
        return cls(tuple(fields), dtypes)

    def pack(self, data: TensorDictBase) -> TensorDict:
        """``data``'s entries as one ``(M, K)`` tensor per dtype (one copy of the batch)."""
        m = data.batch_size[0]
        parts: dict[str, list[Tensor]] = {group: [] for group in self.dtypes}
        for f in self.fields:
            parts[f.group].append(data.get(f.key).reshape(m, -1))
        packed = {group: torch.cat(ts, dim=-1) for group, ts in parts.items()}
        return TensorDict(packed, batch_size=[m], device=data.device)

    def gather(self, packed: TensorDictBase, index: Tensor) -> TensorDict:
        """The rows ``index`` of ``packed`` (:meth:`pack`'s output, or a view of a
        storage holding it), unpacked: each key a view of its columns of the gathered
        group, with its original shape."""
        rows = {group: packed.get(group).index_select(0, index) for group in self.dtypes}
        n = index.shape[0]
        out: dict[Any, Any] = {
            f.key: rows[f.group][:, f.start : f.stop].reshape(n, *f.shape).contiguous()
            for f in self.fields
        }
        return TensorDict._new_unsafe(out, batch_size=torch.Size([n]), device=packed.device)
