"""Small actors and batches with chosen importance ratios for the objective tests.

The "loc actor" has one free parameter per action dimension (the mean) and unit scale,
independent of the observation, so gradients can be read per dimension and the log-ratios
have closed forms: ``log N(a; m', 1) - log N(a; m, 1) = (a - m)^2 / 2 - (a - m')^2 / 2``.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import Tensor, nn
from torchrl.modules import IndependentNormal, ProbabilisticActor, ValueOperator

from quadrl import keys
from quadrl.distributions import per_dimension_log_prob

OBS_DIM = 3


class LocHead(nn.Module):
    """``loc = self.loc`` (one parameter per dimension), ``scale = 1``, for any batch."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.loc = nn.Parameter(torch.zeros(dim))

    def forward(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        loc = self.loc.expand(*obs.shape[:-1], self.loc.numel())
        return loc, torch.ones_like(loc)


def _loc_actor(dim: int, plain_normal: bool = False) -> ProbabilisticActor:
    head = TensorDictModule(
        LocHead(dim), in_keys=[keys.OBSERVATION], out_keys=[keys.LOC, keys.SCALE]
    )
    if plain_normal:
        return ProbabilisticActor(
            head,
            in_keys=[keys.LOC, keys.SCALE],
            distribution_class=torch.distributions.Normal,
            return_log_prob=True,
        )
    return ProbabilisticActor(
        head,
        in_keys=[keys.LOC, keys.SCALE],
        distribution_class=IndependentNormal,
        distribution_kwargs={"tanh_loc": False},
        return_log_prob=True,
    )


@pytest.fixture
def loc_actor() -> Callable[..., ProbabilisticActor]:
    """Factory ``loc_actor(dim, plain_normal=False)``."""
    return _loc_actor


@pytest.fixture
def linear_critic() -> ValueOperator:
    torch.manual_seed(0)
    return ValueOperator(nn.Linear(OBS_DIM, 1), in_keys=[keys.OBSERVATION])


def _batch_with_ratios(
    actor: ProbabilisticActor,
    log_rho: Tensor,
    advantage: Tensor | None = None,
    action: Tensor | None = None,
    seed: int = 0,
) -> TensorDict:
    """A batch ``(*B,)`` whose stored behaviour log-probs make ``log rho = log_rho`` under
    ``actor``'s current parameters: ``stored = current - log_rho``.

    Args:
        log_rho: ``(*B, D)``. advantage: ``(*B, 1)`` (omitted: no advantage key).
        action: ``(*B, D)`` (default: standard normal draws).
    """
    gen = torch.Generator().manual_seed(seed)
    batch = log_rho.shape[:-1]
    if action is None:
        action = torch.randn(log_rho.shape, generator=gen)
    td = TensorDict(
        {
            keys.OBSERVATION: torch.randn(*batch, OBS_DIM, generator=gen),
            "action": action,
            "value_target": torch.randn(*batch, 1, generator=gen),
            "next": {
                keys.OBSERVATION: torch.randn(*batch, OBS_DIM, generator=gen),
                "reward": torch.randn(*batch, 1, generator=gen),
                "done": torch.zeros(*batch, 1, dtype=torch.bool),
                "terminated": torch.zeros(*batch, 1, dtype=torch.bool),
            },
        },
        batch_size=batch,
    )
    with torch.no_grad():
        current = per_dimension_log_prob(actor.get_dist(td.clone(False)), action)
    td.set(keys.LOG_PROB_DIMS, current - log_rho)
    td.set("action_log_prob", (current - log_rho).sum(-1))
    if advantage is not None:
        td.set("advantage", advantage)
    return td


@pytest.fixture
def batch_with_ratios() -> Callable[..., TensorDict]:
    """Factory ``batch_with_ratios(actor, log_rho, advantage=None, action=None, seed=0)``."""
    return _batch_with_ratios
