"""The automatic termination penalty: leaving the envelope is never better than staying.

Pure functions, shared by :class:`~quadrl.envs.attitude.QuadrotorAttitudeEnv` and anything
that must reproduce its reward (the benchmarks' plain-torch peer env).
"""

from __future__ import annotations

import math

import torch


def worst_step_reward(
    alpha: float,
    beta: float,
    angle_limit: float,
    rate_limit: float,
    max_desired: float,
    action_rate_penalty: float = 0.0,
    hover_penalty: float = 0.0,
) -> float:
    """Magnitude of the worst reward of one step inside the envelope (Eq. 18 and the
    optional action-rate and hover terms): every error component at most ``angle_limit +
    max_desired``, every rate at most ``rate_limit``, every rotor's throttle change 1, the
    mean throttle 1 away from the hover throttle (a bound: both lie in [0, 1]).

    Args:
        alpha, beta: Eq. (18) weights.
        angle_limit: envelope half-width (rad).
        rate_limit: rate limit (rad/s).
        max_desired: largest ``|desired angle|`` (rad).
        action_rate_penalty: weight of ``sum |a(t) - a(t-1)|`` (0 in the paper).
        hover_penalty: weight of ``|mean a(t) - u_hover|`` (0 in the paper).

    Returns:
        The magnitude, >= 0.
    """
    return (
        alpha * math.sqrt(3.0) * (angle_limit + max_desired)
        + beta * 3.0 * rate_limit**2
        + 4.0 * action_rate_penalty
        + hover_penalty
    )


def automatic_penalty(
    worst: float, max_steps: int, step_count: torch.Tensor, dtype: torch.dtype
) -> torch.Tensor:
    """Penalty on the terminating step: the worst step reward for every step left in the
    episode, this one included, ``worst * (max_steps - step_count + 1)``.

    Args:
        worst: :func:`worst_step_reward`.
        max_steps: episode length (steps).
        step_count: ``(*B, 1)`` or ``(*B,)`` steps taken, this one included.
        dtype: floating dtype of the reward.

    Returns:
        Tensor shaped like ``step_count``, in ``dtype``.
    """
    return worst * (max_steps - step_count + 1).to(dtype)
