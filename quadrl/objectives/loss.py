"""``DimensionWiseClipPPOLoss``: PPO with DISC's dimension-wise clipping (Eqs. (10)-(13)).

A thin TorchRL ``LossModule`` over :mod:`quadrl.objectives.dwc`. It subclasses
``ClipPPOLoss`` for the critic loss, the entropy term, advantage normalisation, the value
estimator and the tensordict-key plumbing, and replaces only the policy objective.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import dispatch
from tensordict.utils import NestedKey
from torch import Tensor
from torch.distributions import Distribution
from torchrl.objectives import ClipPPOLoss

from quadrl import bounds, keys
from quadrl.distributions import joint_distribution, per_dimension_log_prob
from quadrl.objectives import dwc
from quadrl.objectives.lean import LeanGaussian, LeanPathMixin

ON_POLICY = "on_policy"
"""(*B,) bool: the sample was collected by the policy of the current iteration (Alg. 1)."""

IS_TRACE = "is_trace"
"""(*B, 1) ``c = min(1, rho)``, the truncated joint ratio of the current policy to the
behaviour policy at the start of the iteration (batch reuse; 1 for on-policy samples).
When present, advantages are normalised with DISC's IS weights
(:func:`quadrl.objectives.dwc.is_weighted_normalize`)."""

LOSS_KEYS: tuple[NestedKey, ...] = (
    keys.OBSERVATION,
    keys.PRIVILEGED,  # asymmetric critic only (select with strict=False)
    "action",
    "action_log_prob",
    keys.LOG_PROB_DIMS,
    "advantage",
    "value_target",
    "state_value",
    ON_POLICY,
    IS_TRACE,  # last: only read with algo.dwc.is_weighted_advantage
)
"""Every key quadrl's PPO and DWC losses read from a minibatch: a training loop selects
these from a collected batch before sampling minibatches, since indexing every collected
key costs more than the loss itself."""

_UNSUPPORTED = ("delay_actor", "max_importance_ratio")


class DimensionWiseClipPPOLoss(LeanPathMixin, ClipPPOLoss):
    """PPO loss with DISC's dimension-wise clipping and adaptive IS loss (Eqs. (10)-(13)).

    Per sample ``t`` and action dimension ``d``, ``rho_{t,d} = pi_d(a_d|s) / mu_d(a_d|s)``,
    where ``mu`` is the behaviour policy whose per-dimension log-probs were stored at
    collection time (never recomputed here). Each ``rho_{t,d}`` is clipped on the side the
    sign of ``A_t`` makes binding, the clipped ratios are multiplied (``aggregation=
    "product"``) into ``r_t``, and the objective is ``mean_t r_t A_t``, optionally divided by
    ``stop_gradient(mean_t r_t)``. A clipped dimension loses its gradient, the others keep
    theirs; joint PPO clipping drops the whole sample. With ``D = 1`` and
    ``self_normalize=False`` this is ``ClipPPOLoss``'s objective. The IS loss
    ``alpha_IS * J_IS`` (Eq. (11)) pulls the joint ratio towards 1; ``alpha_IS`` adapts once
    per iteration through :meth:`update_alpha_is` (Eq. (12)).

    Args:
        actor_network: a probabilistic actor whose ``get_dist`` gives an
            ``IndependentNormal`` or a per-dimension ``Normal`` over ``"action"`` ``(*B, D)``.
        critic_network: state-value network writing ``"state_value"`` ``(*B, 1)``.
        clip_epsilon: ``eps`` in ``(0, 1)`` (DISC uses 0.4).
        aggregation: ``"product"`` (DISC) or ``"mean"`` (ablation: mean over dimensions of
            the per-dimension PPO terms).
        self_normalize: divide the surrogate by ``stop_gradient(mean r)`` (DISC).
        is_loss: add ``loss_is = alpha_IS * J_IS``.
        alpha_is_init: initial ``alpha_IS`` (Alg. 1: 1).
        is_target: ``J_target`` of Eq. (12).
        is_factor: ``k`` of Eq. (12), ``> 1`` (paper 2, DISC code 1.5).
        alpha_is_bounds: ``(low, high)`` clamp of ``alpha_IS``.
        entropy_bonus, samples_mc_entropy, entropy_coeff, critic_coeff, loss_critic_type,
        normalize_advantage, normalize_advantage_exclude_dims, clip_value, separate_losses:
            as in ``ClipPPOLoss``.
        reduction: only ``"mean"`` (or ``None``): the self-normalisation is a batch mean.
        device: device of the coefficient buffers.
        kwargs: passed on to ``ClipPPOLoss`` (``functional``, ``advantage_norm``...);
            ``delay_actor`` and ``max_importance_ratio`` are not supported.

    Reads ``"observation"`` (actor and critic inputs), ``"action"``, ``"action_log_prob_dims"``
    ``(*B, D)``, ``"advantage"`` and ``"value_target"`` ``(*B, 1)`` (computed with the value
    estimator when ``"advantage"`` is missing), optionally ``"on_policy"`` ``(*B,)`` (samples
    ``J_IS`` averages over; all when absent) and TorchRL's loss masks. Key names are set with
    :meth:`set_keys` (``sample_log_prob_dims``, ``on_policy`` and ``ClipPPOLoss``'s).

    Returns (from ``forward``) a ``TensorDict`` of scalars: ``loss_objective``,
    ``loss_critic``, ``loss_entropy``, ``loss_is`` (the terms a trainer sums), and the detached
    diagnostics ``alpha_is``, ``J_IS``, ``clip_fraction_dims`` ``(D,)``, ``clip_fraction``,
    ``zero_grad_fraction_dwc``, ``zero_grad_fraction_joint``, ``ess``, ``entropy``,
    ``kl_approx`` (and ``explained_variance``, ``value_clip_fraction`` from the critic loss).
    A dimension counts as clipped when its clip binds (its ``f_d`` is the constant bound).
    """

    @dataclass
    class _AcceptedKeys(ClipPPOLoss._AcceptedKeys):
        """``ClipPPOLoss``'s keys plus ``sample_log_prob_dims`` and ``on_policy``."""

        sample_log_prob_dims: NestedKey = keys.LOG_PROB_DIMS
        on_policy: NestedKey = ON_POLICY

    default_keys = _AcceptedKeys
    _in_keys: list[NestedKey] | None
    _out_keys: list[NestedKey] | None

    def __init__(
        self,
        actor_network: Any = None,
        critic_network: Any = None,
        *,
        clip_epsilon: float = 0.2,
        aggregation: str = "product",
        self_normalize: bool = True,
        is_loss: bool = True,
        alpha_is_init: float = 1.0,
        is_target: float = 0.001,
        is_factor: float = 2.0,
        alpha_is_bounds: tuple[float, float] = (2.0**-10, 64.0),
        entropy_bonus: bool = True,
        samples_mc_entropy: int = 1,
        entropy_coeff: float | None = None,
        critic_coeff: float | None = None,
        loss_critic_type: str = "smooth_l1",
        normalize_advantage: bool = False,
        normalize_advantage_exclude_dims: tuple[int, ...] = (),
        clip_value: bool | float | None = None,
        separate_losses: bool = False,
        reduction: str | None = None,
        device: torch.device | None = None,
        **kwargs: Any,
    ) -> None:
        _validate(clip_epsilon, aggregation, alpha_is_init, is_target, is_factor, alpha_is_bounds)
        for name in _UNSUPPORTED:
            if kwargs.get(name) not in (None, False):
                raise NotImplementedError(f"{type(self).__name__} does not support {name}")
        if reduction not in (None, "mean"):
            raise ValueError(f"reduction must be 'mean' (or None), got {reduction!r}")
        super().__init__(
            actor_network,
            critic_network,
            clip_epsilon=float(clip_epsilon),
            entropy_bonus=entropy_bonus,
            samples_mc_entropy=samples_mc_entropy,
            entropy_coeff=entropy_coeff,
            critic_coeff=critic_coeff,
            loss_critic_type=loss_critic_type,
            normalize_advantage=normalize_advantage,
            normalize_advantage_exclude_dims=normalize_advantage_exclude_dims,
            clip_value=clip_value,
            separate_losses=separate_losses,
            reduction="mean",
            device=device,
            **kwargs,
        )
        if not isinstance(self.tensor_keys.action, (str, tuple)):
            raise NotImplementedError(
                f"{type(self).__name__} needs a single action key, got {self.tensor_keys.action}"
            )
        self.aggregation = aggregation
        self.self_normalize = self_normalize
        self.is_loss = is_loss
        self.is_target = float(is_target)
        self.is_factor = float(is_factor)
        self.alpha_is_bounds = (float(alpha_is_bounds[0]), float(alpha_is_bounds[1]))
        self.register_buffer(
            "alpha_is", torch.tensor(float(alpha_is_init), device=self.clip_epsilon.device)
        )

    @property
    def out_keys(self) -> list[NestedKey]:
        if self._out_keys is None:
            out: list[NestedKey] = ["loss_objective"]
            if self._has_critic:
                out.append("loss_critic")
            if self.entropy_bonus:
                out.append("loss_entropy")
            if self.is_loss:
                out.append("loss_is")
            out += ["alpha_is", "J_IS", "clip_fraction_dims", "clip_fraction"]
            out += ["zero_grad_fraction_dwc", "zero_grad_fraction_joint", "ess", "kl_approx"]
            if self.entropy_bonus:
                out.append("entropy")
            self._out_keys = out
        return self._out_keys

    @out_keys.setter
    def out_keys(self, values: list[NestedKey]) -> None:
        self._out_keys = values

    def _set_in_keys(self) -> None:
        super()._set_in_keys()
        in_keys = [k for k in self._in_keys or [] if k != self.tensor_keys.sample_log_prob]
        self._in_keys = in_keys + [self.tensor_keys.sample_log_prob_dims]

    def update_alpha_is(self, mean_j_is: float) -> float:
        """Apply Eq. (12) once, from the iteration's mean ``J_IS``; returns the new ``alpha_IS``.

        Call it from the trainer after each iteration's epochs, never per minibatch. Without
        the ``J_IS`` loss (``is_loss=False``) the weight has no role and stays where it is,
        so the logged ``alpha_is`` does not suggest an adaptation that acts on nothing.
        """
        if not self.is_loss:
            return float(self.alpha_is)
        alpha = dwc.updated_alpha_is(
            float(self.alpha_is),
            float(mean_j_is),
            self.is_target,
            self.is_factor,
            self.alpha_is_bounds,
        )
        self.alpha_is.fill_(alpha)
        return alpha

    def _maybe_normalize_advantage(
        self, advantage: Tensor, tensordict: TensorDictBase, *, update_norm: bool
    ) -> Tensor:
        """With ``normalize_advantage`` and an ``"is_trace"`` entry, DISC's IS-weighted
        normalisation (DISC.py l. 107-109); otherwise ``ClipPPOLoss``'s."""
        trace = tensordict.get(IS_TRACE, None)
        if trace is None or not self.normalize_advantage or advantage.numel() < 2:
            return super()._maybe_normalize_advantage(
                advantage, tensordict, update_norm=update_norm
            )
        return dwc.is_weighted_normalize(advantage, trace.reshape(advantage.shape))

    def _log_ratio_dims(
        self, tensordict: TensorDictBase
    ) -> tuple[Tensor, Distribution | LeanGaussian]:
        """Current per-dimension log-ratios ``(*B, D)`` against the stored behaviour log-probs."""
        key = self.tensor_keys.sample_log_prob_dims
        behaviour = tensordict.get(key, None)
        if behaviour is None:
            raise KeyError(
                f"the behaviour policy's per-dimension log-probs {key!r} are missing: store "
                "them at collection time (quadrl.models.collection_policy does)"
            )
        action = tensordict.get(self.tensor_keys.action)
        if behaviour.requires_grad or action.requires_grad:
            raise RuntimeError(f"stored {key!r} and the action must not require grad")
        lean = self.lean_distribution(tensordict)
        if lean is not None:
            current = lean.log_prob_dims(action)
        else:
            with (
                self.actor_network_params.to_module(self.actor_network, preserve_module_state=False)
                if self.functional
                else contextlib.nullcontext()
            ):
                torch_dist = self.actor_network.get_dist(tensordict)
            current = per_dimension_log_prob(torch_dist, action)
        dist: Distribution | LeanGaussian = torch_dist if lean is None else lean
        if current.shape != behaviour.shape:
            raise ValueError(
                f"stored {key!r} has shape {tuple(behaviour.shape)}, the current per-dimension "
                f"log-prob {tuple(current.shape)}"
            )
        return current - behaviour, dist

    def _sample_mask(self, tensordict: TensorDictBase, batch_shape: torch.Size) -> Tensor | None:
        """``(*B,)`` bool of valid samples from TorchRL's loss-mask keys, or ``None``."""
        mask = None
        for mask_key in self._loss_mask_keys():
            m = tensordict.get(mask_key, None)
            if m is None:
                continue
            while m.ndim > len(batch_shape) and m.shape[-1] == 1:
                m = m.squeeze(-1)
            m = m.bool().expand(batch_shape)
            mask = m if mask is None else mask & m
        return mask

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict = tensordict.clone(False)
        advantage = tensordict.get(self.tensor_keys.advantage, None)
        update_norm = advantage is None
        if advantage is None:
            if self.critic_network is None:
                raise RuntimeError("no critic: cannot compute the advantage inside forward")
            self.value_estimator(
                tensordict,
                params=self._cached_critic_network_params_detached,
                target_params=self.target_critic_network_params,
            )
            advantage = tensordict.get(self.tensor_keys.advantage)
        advantage = self._maybe_normalize_advantage(advantage, tensordict, update_norm=update_norm)

        log_ratio_dims, dist = self._log_ratio_dims(tensordict)
        batch_shape = log_ratio_dims.shape[:-1]
        if advantage.shape != batch_shape + (1,):
            raise ValueError(
                f"advantage has shape {tuple(advantage.shape)}, expected "
                f"{tuple(batch_shape + (1,))} (batch shape + (1,))"
            )
        mask = self._sample_mask(tensordict, batch_shape)
        on_policy = tensordict.get(self.tensor_keys.on_policy, None)
        is_mask = mask
        if on_policy is not None:
            on_policy = on_policy.bool().reshape(batch_shape)
            is_mask = on_policy if mask is None else mask & on_policy

        weight, clipped = dwc.dwc_weight(
            log_ratio_dims, advantage, self.clip_epsilon, self.aggregation
        )
        objective = dwc.surrogate_objective(weight, advantage, mask, self.self_normalize)
        j_is = dwc.importance_sampling_loss(log_ratio_dims, is_mask)
        out = TensorDict({"loss_objective": -objective}, batch_size=[])
        if self.is_loss:
            out.set("loss_is", self.alpha_is * j_is)

        if self.entropy_bonus:
            joint = dist if isinstance(dist, LeanGaussian) else joint_distribution(dist)
            entropy = self._get_entropy(joint, adv_shape=batch_shape)
            loss_entropy = self._weighted_loss_entropy(entropy)
            out.set("loss_entropy", self._reduce_loss(loss_entropy, tensordict))
            out.set("entropy", dwc.masked_mean(entropy.detach().squeeze(-1), mask))
        if self._has_critic:
            loss_critic, value_clip_fraction, explained_variance = self.loss_critic(tensordict)
            out.set("loss_critic", self._reduce_loss(loss_critic, tensordict).squeeze(-1))
            if value_clip_fraction is not None:
                out.set("value_clip_fraction", value_clip_fraction)
            if explained_variance is not None:
                out.set("explained_variance", explained_variance.squeeze(-1))

        with torch.no_grad():
            log_ratio_joint = log_ratio_dims.detach().sum(-1)
            clip_fraction_dims = dwc.masked_mean(clipped.to(weight.dtype), mask, event_dims=1)
            zero_dwc = clipped.all(-1).to(weight.dtype)
            zero_joint = dwc.joint_clip_zero_gradient(
                log_ratio_joint, advantage, self.clip_epsilon
            ).to(weight.dtype)
            out.set("alpha_is", self.alpha_is.detach().clone())
            out.set("J_IS", j_is.detach())
            out.set("clip_fraction_dims", clip_fraction_dims)
            out.set("clip_fraction", clip_fraction_dims.mean())
            out.set("zero_grad_fraction_dwc", dwc.masked_mean(zero_dwc, mask))
            out.set("zero_grad_fraction_joint", dwc.masked_mean(zero_joint, mask))
            out.set("ess", dwc.effective_sample_size(log_ratio_joint, mask))
            out.set("kl_approx", dwc.masked_mean(-log_ratio_joint, mask))
        self._clear_weakrefs(
            tensordict,
            out,
            "actor_network_params",
            "critic_network_params",
            "target_actor_network_params",
            "target_critic_network_params",
        )
        return out


def _validate(
    clip_epsilon: float,
    aggregation: str,
    alpha_is_init: float,
    is_target: float,
    is_factor: float,
    alpha_is_bounds: tuple[float, float],
) -> None:
    # the bounds are quadrl.bounds' (one definition; the config schema checks the same)
    if isinstance(clip_epsilon, bool) or not isinstance(clip_epsilon, int | float):
        raise TypeError(f"clip_epsilon must be a float in (0, 1), got {clip_epsilon!r}")
    bounds.clip_epsilon(clip_epsilon)
    bounds.aggregation(aggregation)
    bounds.is_target(is_target)
    bounds.is_factor(is_factor)
    bounds.require(len(alpha_is_bounds) == 2, "alpha_is_bounds", alpha_is_bounds, "(low, high)")
    bounds.alpha_is(alpha_is_init, *alpha_is_bounds)
