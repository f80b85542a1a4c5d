"""Batched rotational dynamics of the quadrotor (Eqs. 1-4) and their integrators.

Pure torch: device and dtype follow the inputs. Shapes: attitude and rates ``(*B, 3)``,
throttle ``(*B, 4)`` with ``a_i = Omega_i^2 / Omega_m^2`` in [0, 1]. Per-env parameters of
shape ``(N,)`` broadcast against the last batch dimension.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from quadrl.dynamics.params import ParamValue, QuadrotorParams


def _as(value: ParamValue, device: torch.device | str, dtype: torch.dtype) -> Tensor:
    # A scalar becomes a 0-dim tensor of ``dtype``: the kernels treat it as a CPU scalar
    # exactly as they treat a Python float (rounded to ``dtype`` first, so the products are
    # bit for bit the same), but without wrapping a new scalar tensor on every op, which
    # costs about as much as the op itself at 1024 envs.
    return torch.as_tensor(value, dtype=torch.float64).to(device=device, dtype=dtype)


@dataclass(frozen=True)
class DynamicsCoefficients:
    """The parameters of Eq. (3) folded into per-axis gains (0-dim or ``(N,)`` tensors).

    ``acc_phi = roll_gain (a4 - a2) - gyro_x q s_d - drag_x p + cross_x q r`` and so on,
    with ``s_d = sqrt(a1) - sqrt(a2) + sqrt(a3) - sqrt(a4)`` (so ``Omega_d = Omega_m s_d``).
    """

    roll_gain: ParamValue  # L b Omega_m^2 / I_x   (rad/s^2 per unit throttle)
    pitch_gain: ParamValue  # L b Omega_m^2 / I_y
    yaw_gain: ParamValue  # K_psi Omega_m^2 / I_z
    gyro_x: ParamValue  # I_p Omega_m / I_x
    gyro_y: ParamValue  # I_p Omega_m / I_y
    drag_x: ParamValue  # d_phi / I_x
    drag_y: ParamValue
    drag_z: ParamValue
    cross_x: ParamValue  # (I_y - I_z) / I_x
    cross_y: ParamValue  # (I_z - I_x) / I_y
    cross_z: ParamValue  # (I_x - I_y) / I_z

    @classmethod
    def from_params(
        cls,
        p: QuadrotorParams,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> DynamicsCoefficients:
        # Fold in float64 whatever the inputs, then round once to ``dtype``: a value given
        # as a float or as a per-env tensor must give the same coefficient bit for bit.
        p = p.replace(
            **{
                k: getattr(p, k).double()
                for k in QuadrotorParams.physical_fields()
                if isinstance(getattr(p, k), torch.Tensor)
            }
        )
        w2 = p.omega_max**2
        ix, iy, iz = p.inertia_x, p.inertia_y, p.inertia_z
        values = {
            "roll_gain": p.arm_length * p.thrust_coeff * w2 / ix,
            "pitch_gain": p.arm_length * p.thrust_coeff * w2 / iy,
            "yaw_gain": p.yaw_coeff * w2 / iz,
            "gyro_x": p.rotor_inertia * p.omega_max / ix,
            "gyro_y": p.rotor_inertia * p.omega_max / iy,
            "drag_x": p.drag_x / ix,
            "drag_y": p.drag_y / iy,
            "drag_z": p.drag_z / iz,
            "cross_x": (iy - iz) / ix,
            "cross_y": (iz - ix) / iy,
            "cross_z": (ix - iy) / iz,
        }
        return cls(**{k: _as(v, device, dtype) for k, v in values.items()})


def angular_acceleration(
    rates: Tensor, throttle: Tensor, c: DynamicsCoefficients, external: Tensor | None = None
) -> Tensor:
    """Eq. (3): angular accelerations ``(*B, 3)`` in rad/s^2.

    Args:
        rates: ``(*B, 3)`` ``[phi_dot, theta_dot, psi_dot]`` in rad/s (the paper's small-angle
            model treats Euler-angle rates as body rates).
        throttle: ``(*B, 4)`` rotor throttles in [0, 1].
        c: folded coefficients (see :class:`DynamicsCoefficients`).
        external: optional ``(*B, 3)`` angular acceleration of an external torque
            (rad/s^2, :func:`quadrl.dynamics.disturbances.torque_to_acceleration`), added
            to Eq. (3).
    """
    p, q, r = rates.unbind(-1)
    a1, a2, a3, a4 = throttle.unbind(-1)
    s1, s2, s3, s4 = throttle.sqrt().unbind(-1)
    s_d = s1 - s2 + s3 - s4  # Omega_d / Omega_m (not squared)
    acc_p = c.roll_gain * (a4 - a2) - c.gyro_x * q * s_d - c.drag_x * p + c.cross_x * q * r
    acc_q = c.pitch_gain * (a3 - a1) + c.gyro_y * p * s_d - c.drag_y * q + c.cross_y * p * r
    acc_r = c.yaw_gain * (a1 - a2 + a3 - a4) - c.drag_z * r + c.cross_z * p * q
    acc = torch.stack((acc_p, acc_q, acc_r), dim=-1)
    return acc if external is None else acc + external


def integrate(
    attitude: Tensor,
    rates: Tensor,
    throttle: Tensor,
    c: DynamicsCoefficients,
    dt: float,
    rate_limit: float,
    integrator: str = "euler",
    substeps: int = 1,
    external: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """Advance the state by one control step of ``dt`` with the throttle held (Eq. 4).

    The rates are clamped to ``+-rate_limit`` after every sub-step. ``external`` is an
    optional ``(*B, 3)`` angular acceleration (rad/s^2) held over the step (see
    :func:`angular_acceleration`).

    Returns:
        ``(attitude, rates)``, each ``(*B, 3)``.
    """
    h = dt / substeps
    for _ in range(substeps):
        if integrator == "euler":
            acc = angular_acceleration(rates, throttle, c, external)
            attitude = attitude + h * rates
            rates = rates + h * acc
        elif integrator == "rk4":
            # stage rates respect the clamp too, so a saturated axis turns at the limit
            k1a, k1r = rates, angular_acceleration(rates, throttle, c, external)
            r2 = (rates + 0.5 * h * k1r).clamp(-rate_limit, rate_limit)
            k2r = angular_acceleration(r2, throttle, c, external)
            r3 = (rates + 0.5 * h * k2r).clamp(-rate_limit, rate_limit)
            k3r = angular_acceleration(r3, throttle, c, external)
            r4 = (rates + h * k3r).clamp(-rate_limit, rate_limit)
            k4r = angular_acceleration(r4, throttle, c, external)
            attitude = attitude + (h / 6.0) * (k1a + 2.0 * r2 + 2.0 * r3 + r4)
            rates = rates + (h / 6.0) * (k1r + 2.0 * k2r + 2.0 * k3r + k4r)
        else:
            raise ValueError(f"integrator must be 'euler' or 'rk4', got {integrator!r}")
        rates = rates.clamp(-rate_limit, rate_limit)
    return attitude, rates


def step_params(
    attitude: Tensor, rates: Tensor, throttle: Tensor, params: QuadrotorParams
) -> tuple[Tensor, Tensor]:
    """Convenience: :func:`integrate` with coefficients built from ``params``."""
    c = DynamicsCoefficients.from_params(params, attitude.device, attitude.dtype)
    return integrate(
        attitude,
        rates,
        throttle,
        c,
        params.dt,
        params.rate_limit,
        params.integrator,
        params.substeps,
    )
