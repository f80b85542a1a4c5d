"""Minibatches from the packed storage are the rows of the per-key gather, bit for bit."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from quadrl.training.packed import PackedLayout


def _data(m: int = 50) -> TensorDict:
    gen = torch.Generator().manual_seed(0)
    return TensorDict(
        {
            "observation": torch.randn(m, 6, generator=gen),
            "action_log_prob": torch.randn(m, generator=gen),  # (M,): no trailing dim
            "advantage": torch.randn(m, 1, generator=gen),
            "grid": torch.randn(m, 2, 3, generator=gen),
            "on_policy": torch.rand(m, generator=gen) > 0.5,  # another dtype, another group
            "counts": torch.randint(0, 9, (m, 2), generator=gen),
            "value_target": torch.randn(m, 1, generator=gen, dtype=torch.float64),
        },
        batch_size=[m],
    )


def test_gather_equals_indexing_each_key():
    data = _data()
    layout = PackedLayout.of(data)
    packed = layout.pack(data)
    assert sorted(packed.keys()) == ["bool", "float32", "float64", "int64"]
    assert packed.get("float32").shape == (50, 6 + 1 + 1 + 6)
    index = torch.tensor([7, 0, 49, 7, 13])
    got = layout.gather(packed, index)
    want = data[index]
    assert list(got.keys()) == list(data.keys()) and got.batch_size == (5,)
    for key, value in want.items():
        assert got.get(key).dtype == value.dtype and got.get(key).shape == value.shape, key
        assert torch.equal(got.get(key), value), key
        assert got.get(key).is_contiguous(), key  # strided views would round differently


def test_gather_reads_a_view_of_the_packed_storage():
    data = _data()
    layout = PackedLayout.of(data)
    packed = layout.pack(data)
    packed.get("float32")[3, 0] = 123.0  # the gather reads the storage it is given
    assert float(layout.gather(packed, torch.tensor([3])).get("observation")[0, 0]) == 123.0


@pytest.mark.parametrize(
    "bad, match",
    [
        (TensorDict({"a": torch.zeros(4, 2, 1)}, batch_size=[4, 2]), "flat"),
        (TensorDict({"n": TensorDict({"a": torch.zeros(4)}, [4])}, batch_size=[4]), "flat"),
    ],
)
def test_layout_refuses_nested_or_multi_dim_batches(bad, match):
    with pytest.raises(ValueError, match=match):
        PackedLayout.of(bad)
