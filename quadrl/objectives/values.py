"""The critic's values of a collected batch in one pass: ``V(s_t)`` and ``V(s_{t+1})``.

GAE needs the value of every step's observation and of every step's next observation.
TorchRL's ``GAE`` (and DISC's GAE-V in :mod:`quadrl.objectives.reuse`) run the critic on
both, ``2 N T`` rows for an ``(N, T)`` batch. But the collector copies each step's next
observation into the following step's root (``step_mdp``), so ``next_obs[t]`` *is*
``obs[t + 1]`` wherever the env did not reset in between. :func:`batch_values` runs the
critic once on the ``N T`` root rows plus the next rows that have no such twin: the steps
that ended an episode (terminated or truncated; their next row is the state before the
reset, which the truncation bootstrap needs) and the last step of every env's row. A
default ``ppo`` batch is about ``1.05 N T`` rows instead of ``2 N T``.

Rows come out bit for bit as in two separate calls on CPU (tested, AVX-512 and AVX2
kernels): a row's value does not depend on the other rows of a batch of that size, except
in the tail block of the matrix product, which a few rows of zeros at the end keep off
real rows. The shared rows are checked first (one comparison over the batch): a batch
whose next rows do not follow on (not a collector's) gets the critic on both, as before.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import set_skip_existing
from tensordict.utils import NestedKey
from torch import Tensor
from torchrl.objectives.value import GAE

__all__ = ["batch_values", "gae_in_one_pass"]

# rows of zeros after the real ones: at least _PAD_MIN, up to a multiple of _PAD_BLOCK (the
# matrix product's tail block then holds only padding)
_PAD_MIN = 64
_PAD_BLOCK = 256


def batch_values(
    batch: TensorDictBase,
    critic: Any,
    value_key: NestedKey = "state_value",
    done_key: NestedKey = ("next", "done"),
) -> tuple[Tensor, Tensor]:
    """``V(s_t)`` and ``V(s_{t+1})`` of a collected batch, each ``(*B, T, 1)``.

    Args:
        batch: ``(*B, T)`` steps in time order along the last batch dimension, as a TorchRL
            collector writes them: every input key of ``critic`` at the root and under
            ``"next"``, and ``done_key``.
        critic: a ``TensorDictModule`` reading ``critic.in_keys`` and writing
            ``value_key`` (one value per row).
        value_key: the critic's output key. done_key: the step's done flag ``(*B, T, 1)``.

    Returns:
        ``(value, next_value)``: the critic on every root row, and on every next row (a
        reused root row where the env went on, a fresh one where it reset or the batch
        ends). Nothing is written into ``batch``.

    Raises:
        ValueError: ``batch`` has no batch dimension.
    """
    shape = batch.batch_size
    if len(shape) < 1:
        raise ValueError("batch_values needs a batch with a time dimension, got batch_size []")
    steps = shape[-1]
    rows = shape.numel()
    envs = rows // steps
    done = batch.get(done_key).reshape(envs, steps)
    own_row = done.clone()  # next rows the root rows do not hold
    own_row[:, -1] = True
    roots, nexts = {}, {}
    for key in critic.in_keys:
        root = batch.get(key)
        feature = root.shape[len(shape) :]
        roots[key] = root.reshape(envs, steps, *feature)
        nexts[key] = batch.get(_next(key)).reshape(envs, steps, *feature)
    if not _next_is_following_root(roots, nexts, done):
        # not a collector's batch (a next row differs from the following root without a
        # done between them): the critic on both, as TorchRL's GAE does
        value = critic(batch.select(*critic.in_keys).clone(False)).get(value_key)
        next_value = critic(batch.get("next").select(*critic.in_keys).clone(False)).get(value_key)
        return value, next_value
    inputs = {}
    for key, root in roots.items():
        feature = root.shape[2:]
        extra = nexts[key][own_row]
        n_real = rows + extra.shape[0]
        pad = (-(n_real + _PAD_MIN)) % _PAD_BLOCK + _PAD_MIN
        inputs[key] = torch.cat(
            [root.reshape(rows, *feature), extra, root.new_zeros(pad, *feature)]
        )
    flat = critic(TensorDict(inputs, batch_size=[n_real + pad], device=batch.device))
    out = flat.get(value_key)
    value = out[:rows].reshape(envs, steps, *out.shape[1:])
    next_value = torch.empty_like(value)
    next_value[:, :-1] = value[:, 1:]
    next_value[own_row] = out[rows:n_real]
    return value.reshape(*shape, *out.shape[1:]), next_value.reshape(*shape, *out.shape[1:])


def gae_in_one_pass(gae: GAE, batch: TensorDictBase) -> TensorDictBase:
    """TorchRL's ``gae`` over a collected ``(*B, T)`` batch, on the values of
    :func:`batch_values` (written into ``batch`` as ``gae``'s value keys, which its critic
    then skips): the same advantages, value targets and values as ``gae(batch)``, with
    about half the critic rows. A ``gae`` without a value network reads the values
    already in ``batch``, as TorchRL's does."""
    critic = gae.value_network
    if critic is None:
        return gae(batch)
    keys = gae.tensor_keys
    value, next_value = batch_values(batch, critic, keys.value, ("next", keys.done))
    batch.set(keys.value, value)
    batch.set(("next", keys.value), next_value)
    with set_skip_existing(True):
        return gae(batch)


def _next(key: NestedKey) -> NestedKey:
    return ("next", *key) if isinstance(key, tuple) else ("next", key)


def _next_is_following_root(
    roots: dict[NestedKey, Tensor], nexts: dict[NestedKey, Tensor], done: Tensor
) -> bool:
    """Whether ``next[:, t]`` equals ``root[:, t + 1]`` wherever step ``t`` is not done, for
    every input (each ``(E, T, *F)``; ``done`` ``(E, T)``). One host sync per input."""
    if done.shape[1] == 1:  # one step per env: no row to share
        return True
    ended = done[:, :-1]
    for key, root in roots.items():
        same = root[:, 1:] == nexts[key][:, :-1]
        same = same.flatten(2).all(-1) if same.ndim > 2 else same
        if not bool((same | ended).all()):
            return False
    return True
