"""The PD law (Eq. 16), the mixer (Eq. 17) and Table 3's gain presets. Pure torch."""

from __future__ import annotations

import functools
import math
import numbers
from dataclasses import dataclass

import torch
from torch import Tensor

from quadrl.dynamics.params import MAX_TOTAL_LIFT, ParamValue


@dataclass(frozen=True)
class PDGains:
    """Per-axis PD gains in throttle units per rad and per rad/s.

    Sign convention (``docs/deviations.md``): ``tau = k_p * e + k_d * rate`` with Table 3's
    negative values, which is a stabilising negative feedback. Eq. (16) as printed
    (``tau = -k_p e - k_d rate``) with those values is positive feedback and diverges.

    Attributes:
        k_p: ``(k_p_phi, k_p_theta, k_p_psi)``.
        k_d: ``(k_d_phi, k_d_theta, k_d_psi)``.
    """

    k_p: tuple[float, float, float]
    k_d: tuple[float, float, float]

    def __post_init__(self) -> None:
        for name in ("k_p", "k_d"):
            value = tuple(getattr(self, name))
            if len(value) != 3:
                raise ValueError(f"PDGains.{name} needs 3 values (roll, pitch, yaw), got {value!r}")
            if not all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in value
            ):
                raise ValueError(f"PDGains.{name} must be finite numbers, got {value!r}")
            object.__setattr__(self, name, tuple(float(v) for v in value))


def check_total_lift(value: object, name: str, tensors: bool = True) -> None:
    """Raise unless ``value`` is a valid T of Eq. (17): a number in (0, 4] (four rotors at
    full throttle at most) or, with ``tensors``, a floating 0-dim, ``(N,)`` or ``(N, 1)``
    tensor of such numbers (one per env).

    Raises:
        TypeError: not a number (a bool counts as none) or, with ``tensors``, a tensor.
        ValueError: out of (0, 4], not finite, or a tensor of another shape.
    """
    if isinstance(value, Tensor) and tensors:
        shape_ok = value.ndim <= 1 or (value.ndim == 2 and value.shape[-1] == 1)
        if not shape_ok or not value.is_floating_point():
            raise ValueError(
                f"{name} must be a float or a floating (N,) or (N, 1) tensor, got "
                f"{value.dtype} of shape {tuple(value.shape)}"
            )
        top = MAX_TOTAL_LIFT
        ok = bool(torch.isfinite(value).all() and (value > 0).all() and (value <= top).all())
        if not ok:
            raise ValueError(f"{name} must be in (0, {top:g}], got {value}")
        return
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        kinds = "a float or a (N,) tensor" if tensors else "a float"
        raise TypeError(f"{name} must be {kinds}, got {value!r}")
    lift = float(value)
    if not (math.isfinite(lift) and 0 < lift <= MAX_TOTAL_LIFT):
        raise ValueError(f"{name} must be in (0, {MAX_TOTAL_LIFT:g}], got {value!r}")


PRESETS: dict[str, PDGains] = {
    # Table 3 of the paper, (K_P1..3, K_D1..3).
    "param_i": PDGains(k_p=(-2.0, -2.0, -3.0), k_d=(0.0, 0.0, 0.0)),
    "param_ii": PDGains(k_p=(-2.0, -2.0, -3.0), k_d=(-0.2, -0.2, -0.3)),
    "param_iii": PDGains(k_p=(-2.0, -2.0, -3.0), k_d=(-0.25, -0.25, -0.35)),
}


def get_preset(name: str) -> PDGains:
    """Table 3 gains by name (``param_i``, ``param_ii``, ``param_iii``)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown PD preset {name!r}; expected one of {sorted(PRESETS)}") from None


def mix(tau: Tensor, total_lift: ParamValue) -> Tensor:
    """Eq. (17): per-axis torque commands ``(*B, 3)`` to rotor throttles ``(*B, 4)``.

    ``total_lift`` is a float or a per-env tensor ``(N,)`` or ``(N, 1)``, N being the first
    batch dimension of ``tau`` (a step ``(N, 3)`` or a rollout ``(N, T, 3)``).

    With ``a = mix(tau, T)``: ``a4 - a2 = tau_phi``, ``a3 - a1 = tau_theta``,
    ``a1 - a2 + a3 - a4 = tau_psi`` and ``sum(a) = T``. Not clipped.
    """
    t_phi, t_theta, t_psi = tau.unbind(-1)
    lift = total_lift
    if isinstance(lift, Tensor):
        lift = lift.to(tau)
        if lift.ndim >= 1:
            # per-env lift: the env dim leads tau's batch dims (TorchRL's (N, T) layout)
            lift = lift.reshape(lift.shape[0], *([1] * (tau.ndim - 2)))
    a1 = lift + t_psi - 2.0 * t_theta
    a2 = lift - t_psi - 2.0 * t_phi
    a3 = lift + t_psi + 2.0 * t_theta
    a4 = lift - t_psi + 2.0 * t_phi
    return 0.25 * torch.stack((a1, a2, a3, a4), dim=-1)


def pd_torque(error: Tensor, rates: Tensor, gains: PDGains) -> Tensor:
    """Eq. (16) with the sign convention of :class:`PDGains`: ``(*B, 3)`` torque commands.

    Args:
        error: ``(*B, 3)`` attitude minus desired attitude (rad).
        rates: ``(*B, 3)`` angular rates (rad/s).
    """
    k_p, k_d = _gain_tensors(gains, error.device, error.dtype)
    return k_p * error + k_d * rates  # Eq. 16 (sign: docs/deviations.md)


@functools.lru_cache(maxsize=64)
def _gain_tensors(
    gains: PDGains, device: torch.device, dtype: torch.dtype
) -> tuple[Tensor, Tensor]:
    # built once per (gains, device, dtype): torch.tensor() on every step costs more than the law
    return (
        torch.tensor(gains.k_p, device=device, dtype=dtype),
        torch.tensor(gains.k_d, device=device, dtype=dtype),
    )


@functools.lru_cache(maxsize=64)
def pd_gain_matrix(gains: PDGains, device: torch.device, dtype: torch.dtype) -> Tensor:
    """Eqs. (16)-(17) without the lift folded into one ``(6, 4)`` matrix ``K``.

    ``k(s) = [e, rates] @ K + T / 4``: row ``j`` is :func:`mix` (with ``T = 0``) of
    :func:`pd_torque` of the ``j``-th unit vector of ``[e, rates]``, built in float64 and
    rounded once to ``dtype``. One ``cat``, one matmul and one add per step instead of the
    gain products, the mixer's twelve ops and its ``stack``. Cached per (gains, device, dtype).
    """
    eye = torch.eye(6, dtype=torch.float64)
    k = mix(pd_torque(eye[:, :3], eye[:, 3:], gains), 0.0)
    return k.to(device=device, dtype=dtype)


def pd_throttle(error: Tensor, rates: Tensor, gains: PDGains, total_lift: ParamValue) -> Tensor:
    """``k(s)`` of Eqs. (16)-(17): unclipped rotor throttles ``(*B, 4)``.

    Args:
        error: ``(*B, 3)`` attitude minus desired attitude (rad).
        rates: ``(*B, 3)`` angular rates (rad/s).
        gains: the PD gains.
        total_lift: T of Eq. (17): a float, or a per-env ``(N,)`` / ``(N, 1)`` tensor with N
            the first batch dimension (a step ``(N, 3)`` or a rollout ``(N, T, 3)``).
    """
    out = torch.cat((error, rates), dim=-1) @ pd_gain_matrix(gains, error.device, error.dtype)
    lift = total_lift
    if isinstance(lift, Tensor):
        lift = lift.to(out)
        if lift.ndim >= 1:
            lift = lift.reshape(lift.shape[0], *([1] * (out.ndim - 1)))
    return out.add_(lift, alpha=0.25)  # + T / 4 on every rotor (Eq. 17)


def sas_throttle(
    error: Tensor, rates: Tensor, residual: Tensor, gains: PDGains, total_lift: ParamValue
) -> Tensor:
    """Eq. (14): the applied throttle ``clip(k(s) + a', 0, 1)`` for the residual ``a'``
    ``(*B, 4)``. The SAS transform and the env's fused SAS step both call this."""
    return pd_throttle(error, rates, gains, total_lift).add_(residual).clamp_(0.0, 1.0)
