"""Actor and critic builders (Sec. II.C: two hidden layers of 64 tanh units, Gaussian policy).

The policy is a diagonal Gaussian in action units: ``loc = mid + half * net(obs)`` with
``mid``/``half`` the centre and half-width of the action spec, and a state-independent
``scale = half * exp(log_std)``. Samples outside the spec saturate in the env.
"""

from __future__ import annotations

import math

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import Tensor, nn
from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator

from quadrl import keys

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
        out = torch.cat([net(obs) for net in self.nets], dim=-1)
        loc = self.center + self.half_width * out
        scale = (self.half_width * self.log_std.exp()).expand_as(loc)
        return loc, scale


class PerDimensionLogProb(nn.Module):
    """Per-dimension Gaussian log-density ``(*B, D)`` of the action under (loc, scale)."""

    def forward(self, loc: Tensor, scale: Tensor, action: Tensor) -> Tensor:
        return torch.distributions.Normal(loc, scale).log_prob(action)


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


def collection_policy(actor: ProbabilisticActor) -> TensorDictSequential:
    """The actor followed by a module that stores the behaviour policy's per-dimension
    log-probs under ``"action_log_prob_dims"`` at collection time (DWC needs them)."""
    store = TensorDictModule(
        PerDimensionLogProb(),
        in_keys=[keys.LOC, keys.SCALE, "action"],
        out_keys=[keys.LOG_PROB_DIMS],
    )
    return TensorDictSequential(actor, store)


def build_critic(
    obs_dim: int = 6, hidden: int = 64, depth: int = 2, init: str = "orthogonal"
) -> ValueOperator:
    """State-value network ``"observation" -> "state_value"`` ``(*B, 1)``."""
    if init not in INITS:
        raise ValueError(f"init must be one of {INITS}, got {init!r}")
    net = _mlp(obs_dim, 1, hidden, depth, 1.0, init)
    return ValueOperator(net, in_keys=[keys.OBSERVATION])
