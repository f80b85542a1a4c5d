"""Actor and critic builders (Sec. II.C: two hidden layers of 64 tanh units, Gaussian policy).

The policy is a diagonal Gaussian in action units: ``loc = mid + half * net(obs)`` with
``mid``/``half`` the centre and half-width of the action spec, and a state-independent
``scale = half * exp(log_std)``. Samples outside the spec saturate in the env.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import torch
from tensordict import NestedKey
from tensordict.nn import InteractionType, TensorDictModule, TensorDictSequential, interaction_type
from torch import Tensor, nn
from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator

from quadrl import keys
from quadrl.distributions import gaussian_log_prob

if TYPE_CHECKING:
    from quadrl.config import ModelConfig

INITS = ("orthogonal", "normal")


def _mlp(
    in_dim: int, out_dim: int, hidden: int, depth: int, out_gain: float, init: str
) -> nn.Sequential:
    layers: list[nn.Module] = []
    dim = in_dim
    for _ in range(depth):
        layers += [nn.Linear(dim, hidden), nn.Tanh()]
        dim = hidden
    layers.append(nn.Linear(dim, out_dim))
    for i, layer in enumerate(m for m in layers if isinstance(m, nn.Linear)):
        last = i == depth
        if init == "normal":  # the paper's N(0, 1) initialisation
            nn.init.normal_(layer.weight, 0.0, 1.0)
            nn.init.normal_(layer.bias, 0.0, 1.0)
        else:  # CleanRL / SB3 default: orthogonal, small last layer
            nn.init.orthogonal_(layer.weight, out_gain if last else math.sqrt(2.0))
            nn.init.zeros_(layer.bias)
    return nn.Sequential(*layers)


class GaussianHead(nn.Module):
    """Mean network plus a state-independent log-std, both mapped into action units.

    Args:
        obs_dim: observation size.
        low: ``(act_dim,)`` lower action bound. high: upper bound.
        hidden: units per hidden layer. depth: hidden layers.
        per_rotor: one sub-network per action dimension (the paper's four policy
            sub-networks) instead of one shared network.
        init: ``"orthogonal"`` (default, trains) or ``"normal"`` (the paper's N(0, 1)).
        init_std: initial std as a fraction of the action half-width.
    """

    def __init__(
        self,
        obs_dim: int,
        low: Tensor,
        high: Tensor,
        hidden: int = 64,
        depth: int = 2,
        per_rotor: bool = False,
        init: str = "orthogonal",
        init_std: float = 0.5,
    ) -> None:
        super().__init__()
        if init not in INITS:
            raise ValueError(f"init must be one of {INITS}, got {init!r}")
        if not init_std > 0:
            raise ValueError(f"init_std must be > 0, got {init_std!r}")
        act_dim = low.numel()
        self.center: Tensor
        self.half_width: Tensor
        self.register_buffer("center", (high + low).flatten() / 2.0)
        self.register_buffer("half_width", (high - low).flatten() / 2.0)
        if per_rotor:
            self.nets = nn.ModuleList(
                _mlp(obs_dim, 1, hidden, depth, 0.01, init) for _ in range(act_dim)
            )
        else:
            self.nets = nn.ModuleList([_mlp(obs_dim, act_dim, hidden, depth, 0.01, init)])
        self.log_std = nn.Parameter(torch.full((act_dim,), math.log(init_std)))

    def forward(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        if len(self.nets) == 1:  # the shared head: no cat, which would copy its output
            out = self.nets[0](obs)
        else:
            out = torch.cat([net(obs) for net in self.nets], dim=-1)
        loc = self.center + self.half_width * out
        # contiguous: on the CPU, log and pow of a (B, D) view of a (D,) tensor loop row by
        # row (40x slower at B = 8192); the copy changes no number and no gradient (tested)
        scale = (self.half_width * self.log_std.exp()).expand_as(loc).contiguous()
        return loc, scale


class PerDimensionLogProb(nn.Module):
    """Per-dimension Gaussian log-density ``(*B, D)`` of the action under (loc, scale)."""

    def forward(self, loc: Tensor, scale: Tensor, action: Tensor) -> Tensor:
        return gaussian_log_prob(loc, scale, action)


class GaussianSampler(nn.Module):
    """The collection step of a :class:`GaussianHead` actor in one call, on tensors.

    ``obs -> (loc, scale, action, log_prob, log_prob_dims)``: the head once, one Gaussian
    sample (``torch.normal(loc, scale)``, the draw TorchRL's ``IndependentNormal.sample``
    makes, so the same global RNG stream gives the same actions), the per-dimension
    log-densities (Eq. 9) and their sum, the joint log-density. Under a deterministic
    exploration type (``DETERMINISTIC``, ``MODE``, ``MEAN``) the action is the mean.
    With ``distribution_keys=False`` the output is ``(action, log_prob, log_prob_dims)``,
    and with ``per_dimension=False`` as well ``(action, log_prob)`` (the same joint
    log-density, summed from the same per-dimension terms).
    """

    def __init__(
        self, head: GaussianHead, distribution_keys: bool = True, per_dimension: bool = True
    ) -> None:
        super().__init__()
        if not per_dimension and distribution_keys:
            raise ValueError("per_dimension=False needs distribution_keys=False")
        self.head = head
        self.distribution_keys = distribution_keys
        self.per_dimension = per_dimension

    def forward(self, obs: Tensor) -> tuple[Tensor, ...]:
        loc, scale = self.head(obs)
        mode = interaction_type()
        with torch.no_grad():
            if mode is InteractionType.RANDOM:
                action = torch.normal(loc, scale)
            else:
                action = loc.detach().clone()
        dims = gaussian_log_prob(loc, scale, action)
        if not self.per_dimension:
            return action, dims.sum(-1)
        if not self.distribution_keys:
            return action, dims.sum(-1), dims
        return loc, scale, action, dims.sum(-1), dims


def build_actor(action_spec, obs_dim: int = 6, **head_kwargs) -> ProbabilisticActor:
    """Gaussian actor reading ``"observation"``, writing ``"action"`` and the joint
    ``"action_log_prob"`` (an ``IndependentNormal``, so stock ``ClipPPOLoss`` is plain PPO).

    Args:
        action_spec: the (transformed) env's action spec; its bounds set the action units.
        head_kwargs: see :class:`GaussianHead`.
    """
    low = torch.as_tensor(action_spec.space.low).reshape(-1, action_spec.shape[-1])[0].cpu()
    high = torch.as_tensor(action_spec.space.high).reshape(-1, action_spec.shape[-1])[0].cpu()
    head = TensorDictModule(
        GaussianHead(obs_dim, low, high, **head_kwargs),
        in_keys=[keys.OBSERVATION],
        out_keys=[keys.LOC, keys.SCALE],
    )
    return ProbabilisticActor(
        head,
        in_keys=[keys.LOC, keys.SCALE],
        distribution_class=IndependentNormal,
        distribution_kwargs={"tanh_loc": False},
        return_log_prob=True,
    )


def gaussian_head(actor) -> GaussianHead | None:
    """The :class:`GaussianHead` of an actor made by :func:`build_actor` (reading
    ``"observation"``, writing ``"loc"``, ``"scale"``), or ``None`` for any other actor."""
    module = getattr(actor, "module", None)
    first = module[0] if isinstance(module, nn.ModuleList) and len(module) == 2 else None
    if not isinstance(first, TensorDictModule) or not isinstance(first.module, GaussianHead):
        return None
    if list(first.in_keys) != [keys.OBSERVATION] or list(first.out_keys) != [keys.LOC, keys.SCALE]:
        return None
    return first.module


def collection_policy(
    actor: ProbabilisticActor, distribution_keys: bool = True, per_dimension: bool = True
) -> TensorDictModule:
    """The policy the collector runs: ``"observation"`` -> ``"loc"``, ``"scale"``,
    ``"action"``, the joint ``"action_log_prob"`` and the behaviour policy's per-dimension
    log-probs ``"action_log_prob_dims"`` (DWC needs them).

    For an actor of :func:`build_actor` this is one :class:`GaussianSampler` module sharing
    the actor's parameters: one distribution evaluation per step instead of the actor's
    ``IndependentNormal`` plus a second per-dimension ``Normal``, with the same numbers and
    the same RNG draws. Any other probabilistic actor is followed by a
    :class:`PerDimensionLogProb` module.

    Args:
        actor: the actor (its parameters are shared, not copied).
        distribution_keys: write ``"loc"`` and ``"scale"``. The training loop passes False:
            no loss reads them (the losses evaluate the current policy), and every key a
            collector carries costs a copy per step (the step's output, the partial-reset
            merge, the batch). Only the :class:`GaussianSampler` path can leave them out;
            another actor writes them anyway.
        per_dimension: write ``"action_log_prob_dims"``. Only DWC reads them (plain
            PPO's ratio is joint, Eq. 7): the loop passes whether its loss keys
            (:func:`quadrl.training.loop.loss_keys`) hold them. Needs
            ``distribution_keys=False`` on the :class:`GaussianSampler` path.
    """
    head = gaussian_head(actor)
    if head is not None:
        out_keys: list[NestedKey] = ["action", "action_log_prob"]
        if per_dimension:
            out_keys.append(keys.LOG_PROB_DIMS)
        if distribution_keys:
            out_keys = [keys.LOC, keys.SCALE, *out_keys]
        return TensorDictModule(
            GaussianSampler(head, distribution_keys, per_dimension),
            in_keys=[keys.OBSERVATION],
            out_keys=out_keys,
        )
    if not per_dimension:
        return actor  # its own "action_log_prob" is the joint log-density
    return TensorDictSequential(actor, behaviour_log_prob_module())  # type: ignore[return-value]


def behaviour_log_prob_module() -> TensorDictModule:
    """``(loc, scale, action) -> "action_log_prob_dims"``: the behaviour policy's
    per-dimension log-probs; a collector ``postproc`` when the policy is the bare actor."""
    return TensorDictModule(
        PerDimensionLogProb(),
        in_keys=[keys.LOC, keys.SCALE, "action"],
        out_keys=[keys.LOG_PROB_DIMS],
    )


class ConcatInputs(nn.Module):
    """Concatenates its inputs on the last dimension and applies ``net``."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, *inputs: Tensor) -> Tensor:
        return self.net(torch.cat(inputs, dim=-1))


def build_critic(
    obs_dim: int = 6,
    hidden: int = 64,
    depth: int = 2,
    init: str = "orthogonal",
    privileged_dim: int = 0,
) -> ValueOperator:
    """State-value network ``"observation" -> "state_value"`` ``(*B, 1)``.

    With ``privileged_dim > 0`` the critic is asymmetric: it reads ``"observation"`` and
    ``"privileged"`` ``(*B, privileged_dim)`` (the env's true parameters and state), which
    the actor never sees; the value only shapes the advantages, so the deployed policy
    needs nothing but its own observation (learning-to-fly's and OmniDrones' design).
    """
    if init not in INITS:
        raise ValueError(f"init must be one of {INITS}, got {init!r}")
    if privileged_dim < 0:
        raise ValueError(f"privileged_dim must be >= 0, got {privileged_dim!r}")
    net = _mlp(obs_dim + privileged_dim, 1, hidden, depth, 1.0, init)
    if privileged_dim == 0:
        return ValueOperator(net, in_keys=[keys.OBSERVATION])
    return ValueOperator(ConcatInputs(net), in_keys=[keys.OBSERVATION, keys.PRIVILEGED])


def input_dims(env) -> tuple[int, int]:
    """``(observation size, privileged size)`` of an env (0 where it has no
    ``"privileged"``), read from its observation spec."""
    spec = env.observation_spec
    obs = int(spec[keys.OBSERVATION].shape[-1])
    priv = int(spec[keys.PRIVILEGED].shape[-1]) if keys.PRIVILEGED in spec else 0
    return obs, priv


def model_kwargs(cfg: ModelConfig) -> dict[str, Any]:
    """:func:`build_actor`'s network arguments from ``cfg`` (``model.*``)."""
    return {
        "hidden": cfg.hidden,
        "depth": cfg.depth,
        "per_rotor": cfg.per_rotor,
        "init": cfg.init,
        "init_std": cfg.init_std,
    }
