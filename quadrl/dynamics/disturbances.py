"""External torque disturbances sized by the airframe's control authority.

Pure torch. A disturbance is a body torque ``(N, 3)`` in N m; it enters Eq. (3) as the
extra angular acceleration ``tau / I`` (:func:`torque_to_acceleration`).
"""

from __future__ import annotations

import torch
from torch import Tensor

from quadrl.dynamics.params import QuadrotorParams


def _t(value, n: int, device, dtype) -> Tensor:
    t = torch.as_tensor(value, dtype=dtype, device=device)
    return t.expand(n) if t.ndim == 0 else t


def control_authority(
    p: QuadrotorParams, n: int, device: torch.device | str, dtype: torch.dtype
) -> Tensor:
    """``(N, 3)`` torque (N m) of a unit throttle difference per axis.

    Roll and pitch: ``L b Omega_m^2`` (one rotor at full throttle, its opposite idle, Eq. 1);
    yaw: ``K_psi Omega_m^2``. A disturbance of fraction ``f`` of this needs a sustained
    throttle difference ``f`` to hold.
    """
    w2 = _t(p.omega_max, n, device, dtype) ** 2
    rp = _t(p.arm_length, n, device, dtype) * _t(p.thrust_coeff, n, device, dtype) * w2
    yaw = _t(p.yaw_coeff, n, device, dtype) * w2
    return torch.stack((rp, rp, yaw), dim=-1)


def inertia(p: QuadrotorParams, n: int, device: torch.device | str, dtype: torch.dtype) -> Tensor:
    """``(N, 3)`` principal inertias ``[I_x, I_y, I_z]`` (kg m^2)."""
    return torch.stack(
        [_t(getattr(p, k), n, device, dtype) for k in ("inertia_x", "inertia_y", "inertia_z")],
        dim=-1,
    )


def draw_torque(
    authority: Tensor, fraction: Tensor, generator: torch.Generator | None = None
) -> Tensor:
    """``(N, 3)`` torques uniform in ``+-fraction * authority`` per axis (N m).

    Args:
        authority: ``(N, 3)`` N m (:func:`control_authority`).
        fraction: ``(N,)`` half-range as a fraction of the authority.
    """
    u = torch.rand(
        authority.shape, generator=generator, device=authority.device, dtype=authority.dtype
    )
    return (2.0 * u - 1.0) * fraction.unsqueeze(-1) * authority


def draw_impulses(
    authority: Tensor,
    prob: Tensor,
    fraction: Tensor,
    generator: torch.Generator | None = None,
) -> Tensor:
    """``(N, 3)`` impulse torques (N m) for one step: with probability ``prob`` per env a
    torque uniform in ``+-fraction * authority`` per axis, else zero."""
    hit = torch.rand(prob.shape, generator=generator, device=prob.device, dtype=authority.dtype)
    torque = draw_torque(authority, fraction, generator)
    return torque * (hit < prob).unsqueeze(-1)


def torque_to_acceleration(torque: Tensor, inertia_xyz: Tensor) -> Tensor:
    """``(N, 3)`` angular acceleration (rad/s^2) of a body torque (N m): ``tau / I``
    (the small-angle Eq. 3 treats body and Euler axes alike)."""
    return torque / inertia_xyz
