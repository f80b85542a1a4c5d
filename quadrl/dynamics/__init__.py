"""Quadrotor parameters and batched rotational dynamics (pure torch, no TorchRL)."""

from quadrl.dynamics.model import (
    DynamicsCoefficients,
    angular_acceleration,
    integrate,
    step_params,
)
from quadrl.dynamics.nonideal import NonidealParams
from quadrl.dynamics.params import QuadrotorParams

__all__ = [
    "DynamicsCoefficients",
    "NonidealParams",
    "QuadrotorParams",
    "angular_acceleration",
    "integrate",
    "step_params",
]
