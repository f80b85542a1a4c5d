"""The lean per-minibatch path of the PPO losses: networks on tensors, one Gaussian.

TorchRL's ``ClipPPOLoss`` evaluates the policy through ``ProbabilisticActor.get_dist``
(a ``TensorDictModule`` call, a ``TensorDictSequential`` pass, an ``IndependentNormal``
over a ``Normal``) and the critic through a ``ValueOperator``; the analytic entropy is then
checked with ``entropy.isfinite().all()``, a host sync on CUDA. For the actors of
:func:`quadrl.models.build_actor` and a plain ``ValueOperator`` critic the same numbers
come from calling the two ``nn.Module`` s on the observation tensor and evaluating the
Gaussian formulas once (:func:`~quadrl.distributions.gaussian_log_prob`,
:func:`~quadrl.distributions.gaussian_entropy`), op for op as
``torch.distributions.Normal`` does, so the losses, their gradients and what is learned are
unchanged. :class:`LeanPathMixin` overrides the three hooks of ``PPOLoss`` that do this
(``_get_cur_log_prob``, ``_get_entropy``, ``loss_critic``) and falls back to TorchRL's own
code for any configuration it does not cover (another actor or critic, composite actions,
a delayed actor, value normalisation, per-head entropy coefficients).
"""

from __future__ import annotations

import contextlib
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, dispatch
from torch import Tensor, nn
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.ppo import PPOLoss, _clip_value_loss
from torchrl.objectives.utils import distance_loss

from quadrl import keys
from quadrl.distributions import gaussian_entropy, gaussian_log_prob
from quadrl.models import gaussian_head


class LeanGaussian:
    """A diagonal Gaussian policy output ``(loc, scale)``, each ``(*B, D)``, without a
    ``torch.distributions`` object. ``log_prob`` and ``entropy`` are joint (summed over D),
    as for TorchRL's ``IndependentNormal``; :meth:`log_prob_dims` keeps the dimensions."""

    __slots__ = ("loc", "scale")

    def __init__(self, loc: Tensor, scale: Tensor) -> None:
        self.loc = loc
        self.scale = scale

    def log_prob_dims(self, value: Tensor) -> Tensor:
        return gaussian_log_prob(self.loc, self.scale, value)

    def log_prob(self, value: Tensor) -> Tensor:
        return self.log_prob_dims(value).sum(-1)

    def entropy(self) -> Tensor:
        return gaussian_entropy(self.scale).sum(-1)


def _plain_critic(critic: Any) -> nn.Module | None:
    """The ``nn.Module`` of a ``ValueOperator`` ``"observation" -> "state_value"``."""
    if not isinstance(critic, TensorDictModule) or isinstance(critic.module, TensorDictModule):
        return None
    if list(critic.in_keys) != [keys.OBSERVATION] or list(critic.out_keys) != ["state_value"]:
        return None
    module = critic.module
    return module if isinstance(module, nn.Module) else None


_LAYOUTS = {
    "actor_network_params.": "actor_network.",
    "critic_network_params.": "critic_network.",
}
_LAYOUTS |= {plain: functional for functional, plain in _LAYOUTS.items()}
"""Each prefix of the networks' keys in one layout (functional, plain) and in the other."""


def matching_layout(state_dict: Any, own: Any) -> Any:
    """``state_dict`` with each key that is not among ``own`` but names the same entry in
    the other layout of :data:`_LAYOUTS` (functional ``*_network_params.`` against plain
    ``*_network.``) renamed to it; other keys (and the order) as they are."""
    own = set(own)
    out = type(state_dict)()
    for key, value in state_dict.items():
        if key not in own:
            for old, new in _LAYOUTS.items():
                if key.startswith(old) and new + key[len(old) :] in own:
                    key = new + key[len(old) :]
                    break
        out[key] = value
    if hasattr(state_dict, "_metadata"):
        out._metadata = state_dict._metadata
    return out


class LeanPathMixin:
    """Mix in before a ``PPOLoss`` subclass (``class L(LeanPathMixin, ClipPPOLoss)``).

    Attribute ``lean`` (default ``True``) switches the lean path off, for comparisons.
    """

    lean: bool = True

    # set by the PPOLoss base class
    actor_network: Any
    critic_network: Any
    actor_network_params: Any
    critic_network_params: Any
    functional: bool
    tensor_keys: Any

    def _lean_head(self) -> nn.Module | None:
        cached = self.__dict__.get("_lean_head_cache")
        if cached is None:
            ok = (
                self.lean
                and not getattr(self, "delay_actor", False)
                and getattr(self, "max_importance_ratio", None) is None
                and self.tensor_keys.action == "action"
            )
            cached = (gaussian_head(self.actor_network) if ok else None,)
            self.__dict__["_lean_head_cache"] = cached
        return cached[0] if self.lean else None

    def _lean_value_net(self) -> nn.Module | None:
        cached = self.__dict__.get("_lean_critic_cache")
        if cached is None:
            ok = (
                self.lean
                and getattr(self, "advantage_norm", None) is None
                and self.tensor_keys.value == "state_value"
                and type(self)._critic_loss_inputs is PPOLoss._critic_loss_inputs  # type: ignore[attr-defined]
            )
            cached = (_plain_critic(self.critic_network) if ok else None,)
            self.__dict__["_lean_critic_cache"] = cached
        return cached[0] if self.lean else None

    def _params_ctx(self, params: Any, module: nn.Module):
        if not self.functional:
            return contextlib.nullcontext()
        return params.to_module(module, preserve_module_state=False)

    def lean_distribution(self, tensordict: TensorDictBase) -> LeanGaussian | None:
        """The current policy on the minibatch's observations, or ``None`` off the lean path."""
        head = self._lean_head()
        if head is None:
            return None
        with self._params_ctx(self.actor_network_params, self.actor_network):
            loc, scale = head(tensordict.get(keys.OBSERVATION))
        return LeanGaussian(loc, scale)

    # ---- PPOLoss hooks
    def _get_cur_log_prob(self, tensordict: TensorDictBase, params: Any = None):
        dist = self.lean_distribution(tensordict) if params is None else None
        if dist is None:
            return super()._get_cur_log_prob(tensordict, params=params)  # type: ignore[misc]
        action = tensordict.get(self.tensor_keys.action)
        if action.requires_grad:
            raise RuntimeError(f"tensordict stored {self.tensor_keys.action} requires grad.")
        return dist.log_prob(action), dist, False

    def _get_entropy(self, dist: Any, adv_shape: torch.Size):
        if isinstance(dist, LeanGaussian):
            # analytic and finite for a finite scale > 0: no MC fallback, no isfinite() sync
            return dist.entropy().unsqueeze(-1)
        return super()._get_entropy(dist, adv_shape)  # type: ignore[misc]

    def loss_critic(self, tensordict: TensorDictBase):
        net = self._lean_value_net()
        if net is None:
            return super().loss_critic(tensordict)  # type: ignore[misc]
        target_return = tensordict.get(self.tensor_keys.value_target, None)
        if target_return is None:
            raise KeyError(f"the key {self.tensor_keys.value_target} was not found in the input")
        clip_value = getattr(self, "clip_value", None)
        old_state_value = tensordict.get(self.tensor_keys.value) if clip_value else None
        if clip_value and old_state_value is None:
            raise KeyError(f"clip_value is set, but {self.tensor_keys.value} is missing")
        with self._params_ctx(self.critic_network_params, self.critic_network):
            state_value = net(tensordict.get(keys.OBSERVATION))
        loss_value = distance_loss(
            target_return,
            state_value,
            loss_function=self.loss_critic_type,  # type: ignore[attr-defined]
        )
        clip_fraction = None
        if clip_value:
            loss_value, clip_fraction = _clip_value_loss(
                old_state_value,
                state_value,
                clip_value,
                target_return,
                loss_value,
                self.loss_critic_type,  # type: ignore[attr-defined]
            )
        explained_variance = None
        if getattr(self, "log_explained_variance", False):
            with torch.no_grad():
                tgt, pred = target_return.detach(), state_value.detach()
                eps = torch.finfo(tgt.dtype).eps
                resid = torch.var(tgt - pred, correction=0, dim=0)
                total = torch.var(tgt, correction=0, dim=0)
                explained_variance = 1.0 - resid / (total + eps)
        if self._has_critic:  # type: ignore[attr-defined]
            loss_value = self.critic_coeff * loss_value  # type: ignore[attr-defined]
        return loss_value, clip_fraction, explained_variance

    # ---- checkpoints of either layout
    def load_state_dict(self, state_dict: Any, strict: bool = True, assign: bool = False):
        """``nn.Module.load_state_dict``, also from the other layout of the networks' keys:
        a functional loss (TorchRL's default) stores them as ``actor_network_params.*`` /
        ``critic_network_params.*``, one built with ``functional=False`` (quadrl's training
        losses since issue 8, :func:`quadrl.training.factory.make_loss`) as
        ``actor_network.*`` / ``critic_network.*``, the same tensors in the same order. A
        checkpoint written before that change resumes unchanged."""
        renamed = matching_layout(state_dict, self.state_dict().keys())  # type: ignore[attr-defined]
        return super().load_state_dict(renamed, strict, assign)  # type: ignore[misc]


class LeanClipPPOLoss(LeanPathMixin, ClipPPOLoss):
    """TorchRL's ``ClipPPOLoss`` (joint-ratio PPO, Eq. 7) on the lean path: same outputs,
    same gradients, a fraction of the per-call cost (see the module docstring).

    On the lean path (a :func:`quadrl.models.build_actor` actor, a plain critic, the
    advantage in the minibatch, one scalar entropy coefficient) :meth:`forward` is
    ``ClipPPOLoss.forward`` op for op on the tensors, through the same hooks
    (``_maybe_normalize_advantage``, ``_log_weight``, ``_get_entropy``, ``loss_critic``,
    ``_reduce_loss``), without its per-call TensorDict work: the shallow clone of the
    minibatch, an output TensorDict grown key by key and reduced by ``named_apply``, the
    broadcast guard's shape arithmetic (kept as a shape comparison), and a second ``exp``
    of the same log-ratio for the ratio statistics. Same keys in the same order, same
    values bit for bit (``tests/objectives/test_lean_path.py``).
    """

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if not self._lean_forward_ok(tensordict):
            return super().forward(tensordict)
        return self._lean_forward(tensordict)

    def _lean_forward_ok(self, tensordict: TensorDictBase) -> bool:
        return (
            self._lean_head() is not None
            and self._lean_value_net() is not None
            and self._has_critic
            and self._entropy_coeff_map is None
            and tensordict.get(self.tensor_keys.advantage, None) is not None
        )

    def _lean_forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        advantage = tensordict.get(self.tensor_keys.advantage)
        advantage = self._maybe_normalize_advantage(advantage, tensordict, update_norm=False)
        log_weight, dist, kl_approx, log_is_weight = self._log_weight(
            tensordict, adv_shape=advantage.shape[:-1]
        )
        if log_is_weight is not None or advantage.shape != log_weight.shape:
            raise RuntimeError(  # _lean_head excludes both (delayed actor, ratio cap)
                "lean PPO forward: unexpected importance weight or advantage shape "
                f"{tuple(advantage.shape)} against log-weight {tuple(log_weight.shape)}"
            )
        with torch.no_grad():  # ESS, for logging (TorchRL's formula)
            lw = log_weight.squeeze(-1)
            ess = (2 * lw.logsumexp(0) - (2 * lw).logsumexp(0)).exp()
            batch = log_weight.shape[0]
        ratio = log_weight.exp()
        gain1 = ratio * advantage
        log_weight_clip = log_weight.clamp(*self._clip_bounds)
        clip_fraction = (log_weight_clip != log_weight).to(log_weight.dtype).mean()
        gain2 = log_weight_clip.exp() * advantage
        gain = torch.stack([gain1, gain2], -1).min(dim=-1).values
        out: dict[Any, Any] = {
            "loss_objective": -gain,
            "clip_fraction": clip_fraction,
            "kl_approx": kl_approx.detach().mean(),
        }
        if self.entropy_bonus:
            entropy = self._get_entropy(dist, adv_shape=advantage.shape[:-1])
            out["entropy"] = entropy.detach().mean()
            out["loss_entropy"] = self._weighted_loss_entropy(entropy)
        loss_critic, value_clip_fraction, explained_variance = self.loss_critic(tensordict)
        out["loss_critic"] = loss_critic
        if value_clip_fraction is not None:
            out["value_clip_fraction"] = value_clip_fraction
        if explained_variance is not None:
            out["explained_variance"] = explained_variance
        out["ESS"] = ess / batch
        with torch.no_grad():
            ratio = ratio.detach()
            out["max_ratio"] = ratio.max()
            out["mean_ratio"] = ratio.mean()
        for name in ("loss_objective", "loss_entropy", "loss_critic"):
            if name in out:
                out[name] = self._reduce_loss(out[name], tensordict).squeeze(-1)
        td_out = TensorDict._new_unsafe(out, batch_size=torch.Size([]))
        self._clear_weakrefs(  # a no-op unless torch.compile traces this (compile: true)
            tensordict, td_out, "actor_network_params", "critic_network_params"
        )
        return td_out
