"""Reuse of recent batches (Algorithm 1, line 9; DISC's GAE-V and batch inclusion rule).

DISC keeps the last ``L = 64`` collected batches, recomputes their advantages at every
iteration with GAE whose traces are cut by truncated importance weights
``c_t = min(1, rho_t)`` (``rho_t`` the joint ratio of Eq. (10)), and uses an old batch only
while its policy has not drifted: ``mean_{t,d} |rho_{t,d} - 1| <= eps_b`` (``eps_b = 0.1``).
TorchRL's ``VTrace`` is a different estimator, hence this module.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torch import Tensor

from quadrl import bounds, keys
from quadrl.distributions import per_dimension_log_prob
from quadrl.objectives.loss import IS_TRACE, ON_POLICY
from quadrl.objectives.values import batch_values


def truncated_is_gae(
    reward: Tensor,
    value: Tensor,
    next_value: Tensor,
    done: Tensor,
    terminated: Tensor,
    log_rho_joint: Tensor,
    gamma: float,
    lmbda: float,
    *,
    time_dim: int = -2,
) -> tuple[Tensor, Tensor]:
    """GAE with truncated importance weights (DISC's GAE-V).

    ``delta_t = r_t + gamma * (1 - terminated_t) * V(s_{t+1}) - V(s_t)``,
    ``A_t = delta_t + gamma * lambda * (1 - done_t) * c_{t+1} * A_{t+1}``,
    ``c_t = min(1, rho_t)``, and the value target ``V(s_t) + c_t * A_t``. ``done_t`` and
    ``terminated_t`` are the flags of the transition out of ``s_t`` (TorchRL's
    ``("next", "done")``): the trace stops at any episode end, and the bootstrap from
    ``next_value`` is kept on truncation and dropped on termination, as in TorchRL's GAE.
    With ``rho = 1`` this is TorchRL's GAE exactly.

    Layout: all inputs have the same shape, time along ``time_dim``; the default ``-2`` is
    TorchRL's ``(*B, T, 1)`` (e.g. a collector batch ``(N, T)`` with a trailing 1); pass
    ``time_dim=0`` for time-major ``(T, N)`` or ``time_dim=-1`` for ``(N, T)``.

    Args:
        reward: rewards ``r_t``. value: ``V(s_t)``. next_value: ``V(s_{t+1})``.
        done: bool (or 0/1), episode ended after step ``t`` (terminated or truncated).
        terminated: bool (or 0/1), ended by termination (no bootstrap).
        log_rho_joint: ``log rho_t = sum_d log rho_{t,d}``, ratio of the current to the
            behaviour policy (0 for on-policy data).
        gamma: discount in ``[0, 1]``. lmbda: GAE lambda in ``[0, 1]``.
        time_dim: the time dimension.

    Returns:
        ``(advantage, value_target)``, each shaped like ``reward``.
    """
    bounds.discount(gamma, "gamma")
    bounds.discount(lmbda, "lmbda")
    inputs = {
        "value": value,
        "next_value": next_value,
        "done": done,
        "terminated": terminated,
        "log_rho_joint": log_rho_joint,
    }
    for name, x in inputs.items():
        if x.shape != reward.shape:
            raise ValueError(
                f"{name} has shape {tuple(x.shape)}, expected the reward's {tuple(reward.shape)}"
            )
    dtype = reward.dtype
    not_done = 1.0 - done.to(dtype)
    not_terminated = 1.0 - terminated.to(dtype)
    trace = torch.exp(log_rho_joint.to(dtype).clamp(max=0.0))  # c_t = min(1, rho_t)
    delta = reward + gamma * not_terminated * next_value - value

    delta_t, not_done_t, trace_t = (x.movedim(time_dim, 0) for x in (delta, not_done, trace))
    advantage_t = torch.empty_like(delta_t)
    carried = torch.zeros_like(delta_t[0])  # c_{t+1} * A_{t+1}
    for t in range(delta_t.shape[0] - 1, -1, -1):
        advantage_t[t] = delta_t[t] + gamma * lmbda * not_done_t[t] * carried
        carried = trace_t[t] * advantage_t[t]
    advantage = advantage_t.movedim(0, time_dim)
    return advantage, value + trace * advantage


class BatchReuseBuffer:
    """The last ``capacity`` collected batches, served back while they stay near-on-policy.

    Call :meth:`add` with each new batch as soon as it is collected, then :meth:`gather`
    with the current actor and critic, before any gradient step of the iteration: the newest
    batch is the on-policy one. ``gather`` computes, under the current parameters,
    ``rho_{t,d}`` against the stored behaviour log-probs, keeps the old batches with
    ``mean_{t,d} |rho_{t,d} - 1| <= max_ratio_deviation`` (the newest always), recomputes
    their advantages and value targets by :func:`truncated_is_gae` with the current critic,
    marks the newest batch's samples ``"on_policy"`` (so ``J_IS`` uses only those), and
    returns all kept samples flattened into one batch. Batches that fail the test stay stored
    (the rule is re-evaluated each call) until they fall out of the window.

    Args:
        capacity: batches kept (DISC: 64).
        max_ratio_deviation: ``eps_b`` of the inclusion rule (DISC: 0.1), ``> 0``.
        gamma: discount. lmbda: GAE lambda.
        action_key, log_prob_dims_key: stored action ``(*B, T, D)`` and behaviour
            per-dimension log-probs ``(*B, T, D)``.
        reward_key, done_key, terminated_key: ``(*B, T, 1)`` transition entries.
        value_key, advantage_key, value_target_key, on_policy_key: keys written.

    Stored batches have batch shape ``(*B, T)`` with time last (a TorchRL collector batch
    ``(N, T)``); they must carry the critic's inputs for ``s_t`` and under ``"next"``.
    """

    def __init__(
        self,
        capacity: int = 64,
        max_ratio_deviation: float = 0.1,
        *,
        gamma: float = 0.99,
        lmbda: float = 0.95,
        action_key: NestedKey = "action",
        log_prob_dims_key: NestedKey = keys.LOG_PROB_DIMS,
        reward_key: NestedKey = ("next", "reward"),
        done_key: NestedKey = ("next", "done"),
        terminated_key: NestedKey = ("next", "terminated"),
        value_key: NestedKey = "state_value",
        advantage_key: NestedKey = "advantage",
        value_target_key: NestedKey = "value_target",
        on_policy_key: NestedKey = ON_POLICY,
    ) -> None:
        bounds.reuse_capacity(capacity)
        bounds.ratio_deviation(max_ratio_deviation)
        bounds.discount(gamma, "gamma")
        bounds.discount(lmbda, "lmbda")
        self.capacity = capacity
        self.max_ratio_deviation = float(max_ratio_deviation)
        self.gamma = float(gamma)
        self.lmbda = float(lmbda)
        self.action_key = action_key
        self.log_prob_dims_key = log_prob_dims_key
        self.reward_key = reward_key
        self.done_key = done_key
        self.terminated_key = terminated_key
        self.value_key = value_key
        self.advantage_key = advantage_key
        self.value_target_key = value_target_key
        self.on_policy_key = on_policy_key
        self._batches: deque[TensorDictBase] = deque(maxlen=capacity)
        self.last_deviations: list[float] = []
        """``mean |rho - 1|`` of each stored batch (oldest first) at the last :meth:`gather`."""

    def __len__(self) -> int:
        return len(self._batches)

    def clear(self) -> None:
        self._batches.clear()

    def state_dict(self) -> dict[str, Any]:
        """The kept batches (oldest first), for an exact resume: they are the data of the
        next iterations' minibatches. A checkpoint holds up to ``capacity`` batches."""
        return {"batches": list(self._batches)}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s batches.

        Raises:
            ValueError: more batches than ``capacity``.
        """
        batches = list(state_dict["batches"])
        if len(batches) > self.capacity:
            raise ValueError(
                f"reuse state holds {len(batches)} batches, more than capacity={self.capacity}"
            )
        self._batches = deque(batches, maxlen=self.capacity)

    def add(self, batch: TensorDictBase) -> None:
        """Store a detached copy of a freshly collected batch ``(*B, T)`` (evicts the oldest)."""
        if batch.batch_dims < 1:
            raise ValueError("a batch needs at least a time dimension (batch shape (*B, T))")
        required = (
            self.action_key,
            self.log_prob_dims_key,
            self.reward_key,
            self.done_key,
            self.terminated_key,
        )
        missing = [k for k in required if k not in batch.keys(include_nested=True)]
        if missing:
            raise KeyError(f"batch lacks {missing}; store the behaviour log-probs at collection")
        # entries a previous use computed under older parameters are recomputed by gather
        derived = [self.advantage_key, self.value_target_key, self.value_key, self.on_policy_key]
        if isinstance(self.value_key, str):
            derived.append(("next", self.value_key))
        present = [k for k in derived if k in batch.keys(include_nested=True)]
        self._batches.append(batch.exclude(*present).detach().clone())

    @torch.no_grad()
    def gather(self, actor: Any, critic: Any) -> TensorDictBase:
        """Kept batches with fresh ``"advantage"``, ``"value_target"``, ``"state_value"`` and
        ``"on_policy"``, flattened to batch shape ``(M,)``.

        Args:
            actor: probabilistic actor with ``get_dist(td)`` (the current policy).
            critic: value module writing ``value_key`` ``(*B, T, 1)``.
        """
        if not self._batches:
            raise RuntimeError("the buffer is empty: add the current batch first")
        newest = len(self._batches) - 1
        kept = []
        self.last_deviations = []
        for i, batch in enumerate(self._batches):
            dist = actor.get_dist(batch.clone(False))
            log_rho_dims = per_dimension_log_prob(dist, batch.get(self.action_key)) - batch.get(
                self.log_prob_dims_key
            )
            deviation = float((log_rho_dims.exp() - 1.0).abs().mean())
            self.last_deviations.append(deviation)
            if i != newest and deviation > self.max_ratio_deviation:
                continue
            kept.append(self._with_targets(batch, log_rho_dims, critic, on_policy=i == newest))
        return TensorDict.cat(kept, 0)

    def _with_targets(
        self, batch: TensorDictBase, log_rho_dims: Tensor, critic: Any, on_policy: bool
    ) -> TensorDictBase:
        td = batch.clone(False)
        value, next_value = batch_values(batch, critic, self.value_key, self.done_key)
        reward = td.get(self.reward_key)
        advantage, value_target = truncated_is_gae(
            reward,
            value,
            next_value,
            td.get(self.done_key),
            td.get(self.terminated_key),
            log_rho_dims.sum(-1, keepdim=True).reshape(reward.shape),
            self.gamma,
            self.lmbda,
            time_dim=batch.batch_dims - 1,
        )
        td.set(self.value_key, value)
        td.set(self.advantage_key, advantage)
        td.set(self.value_target_key, value_target)
        td.set(
            self.on_policy_key,
            torch.full(td.batch_size, on_policy, dtype=torch.bool, device=reward.device),
        )
        # c = min(1, rho) at the start of the iteration: DISC's advantage normalisation weights
        td.set(IS_TRACE, log_rho_dims.sum(-1, keepdim=True).clamp(max=0.0).exp())
        return td.reshape(-1)


class ReuseSampler:
    """DISC's minibatches over a gathered reuse batch (DISC.py l. 462-485).

    Each minibatch holds ``on_policy_size`` samples drawn with replacement from the
    on-policy samples plus ``on_policy_size * K`` drawn with replacement from the pooled
    samples of the ``K`` kept old batches (so, in expectation, an equal share from each).
    The number of minibatches per epoch stays the trainer's: more reused data makes
    minibatches larger, never more numerous.

    Args:
        data: flattened batch ``(M,)`` with a bool ``on_policy_key`` entry (as
            :meth:`BatchReuseBuffer.gather` returns it); old batches are as large as the
            on-policy one.
        on_policy_size: on-policy samples per minibatch (>= 1).
        on_policy_key: the bool entry marking on-policy samples.
        generator: optional torch generator for the draws.
    """

    def __init__(
        self,
        data: TensorDictBase,
        on_policy_size: int,
        on_policy_key: NestedKey = ON_POLICY,
        generator: torch.Generator | None = None,
    ) -> None:
        if on_policy_size < 1:
            raise ValueError(f"on_policy_size must be >= 1, got {on_policy_size!r}")
        on = data.get(on_policy_key).reshape(-1).bool()
        self.data = data
        self.on_idx = on.nonzero().squeeze(-1)
        self.old_idx = (~on).nonzero().squeeze(-1)
        if self.on_idx.numel() == 0:
            raise ValueError("the gathered batch holds no on-policy sample")
        if self.old_idx.numel() % self.on_idx.numel():
            raise ValueError(
                f"{self.old_idx.numel()} old samples are not whole batches of "
                f"{self.on_idx.numel()} (the on-policy batch size)"
            )
        self.kept_old = self.old_idx.numel() // self.on_idx.numel()
        self.on_policy_size = int(on_policy_size)
        self.generator = generator

    @property
    def minibatch_size(self) -> int:
        return self.on_policy_size * (1 + self.kept_old)

    def indices(self) -> Tensor:
        """``(on_policy_size * (1 + K),)`` indices into ``data``: old samples first."""
        dev = self.on_idx.device
        on = self.on_idx[
            torch.randint(
                self.on_idx.numel(), (self.on_policy_size,), generator=self.generator, device=dev
            )
        ]
        if self.kept_old == 0:
            return on
        old = self.old_idx[
            torch.randint(
                self.old_idx.numel(),
                (self.on_policy_size * self.kept_old,),
                generator=self.generator,
                device=dev,
            )
        ]
        return torch.cat((old, on))

    def sample(self) -> TensorDictBase:
        return self.data[self.indices()]
