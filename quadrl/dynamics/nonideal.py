"""Parameters of the actuator, sensor and disturbance models that the paper leaves out.

Every field defaults to "off", so :class:`NonidealParams()` is the paper's ideal model: the
commanded throttle is applied at once, the policy sees the true state and no torque acts
but the rotors'. Like the physical fields of
:class:`~quadrl.dynamics.params.QuadrotorParams`, every field may be a ``(N,)`` tensor
(one value per env). The user-facing degree units follow the configs (``_deg`` in the
name); the env converts them to rad once.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import torch

from quadrl.dynamics.params import ParamValue

# field -> (lower bound, upper bound or None); all bounds inclusive
_BOUNDS: dict[str, tuple[float, float | None]] = {
    "motor_tau_rise": (0.0, None),
    "motor_tau_fall": (0.0, None),
    "command_delay": (0.0, None),
    "noise_attitude_deg": (0.0, None),
    "noise_rates_deg": (0.0, None),
    "bias_attitude_deg": (0.0, None),
    "bias_rates_deg": (0.0, None),
    "disturbance_torque": (0.0, None),
    "impulse_prob": (0.0, 1.0),
    "impulse_torque": (0.0, None),
}

INTEGER_FIELDS = ("command_delay",)


@dataclass(frozen=True)
class NonidealParams:
    """Actuator, sensor and disturbance models (all off by default).

    Attributes:
        motor_tau_rise: time constant (s) of the first-order lag of the normalised rotor
            speed ``w = Omega / Omega_m`` while it rises (0 = no lag); see
            :func:`quadrl.dynamics.actuators.rotor_lag`.
        motor_tau_fall: the same while the rotor speed falls (s).
        command_delay: whole control steps between a command and its application (>= 0).
        noise_attitude_deg: std of the white Gaussian noise on the observed attitude (deg).
        noise_rates_deg: std of the noise on the observed rates (deg/s).
        bias_attitude_deg: half-range of the per-episode attitude bias, drawn uniformly per
            axis at reset (deg).
        bias_rates_deg: half-range of the per-episode rate bias (deg/s).
        disturbance_torque: half-range of the constant per-episode external torque per
            axis, as a fraction of the airframe's control authority
            (:func:`quadrl.dynamics.disturbances.control_authority`).
        impulse_prob: probability per env and control step of a torque impulse.
        impulse_torque: half-range of an impulse's torque per axis (held for one control
            step), as a fraction of the control authority.
    """

    motor_tau_rise: ParamValue = 0.0
    motor_tau_fall: ParamValue = 0.0
    command_delay: ParamValue = 0
    noise_attitude_deg: ParamValue = 0.0
    noise_rates_deg: ParamValue = 0.0
    bias_attitude_deg: ParamValue = 0.0
    bias_rates_deg: ParamValue = 0.0
    disturbance_torque: ParamValue = 0.0
    impulse_prob: ParamValue = 0.0
    impulse_torque: ParamValue = 0.0

    def __post_init__(self) -> None:
        for name, (_low, _high) in _BOUNDS.items():
            check_value(name, getattr(self, name))

    @classmethod
    def fields(cls) -> tuple[str, ...]:
        """Names of the fields (each may be a per-env tensor)."""
        return tuple(_BOUNDS)

    def replace(self, **changes: Any) -> NonidealParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def _expected(name: str) -> str:
    low, high = _BOUNDS[name]
    return f">= {low:g}" if high is None else f"in [{low:g}, {high:g}]"


def check_value(name: str, value: Any) -> None:
    """Raise a ValueError/TypeError naming ``name`` unless ``value`` is a valid setting."""
    low, high = _BOUNDS[name]
    integer = name in INTEGER_FIELDS
    if isinstance(value, torch.Tensor):
        if value.ndim > 1:
            raise ValueError(f"NonidealParams.{name} must be a scalar or a (N,) tensor")
        v = value.double()
        if not bool(torch.isfinite(v).all()):
            raise ValueError(f"NonidealParams.{name} must be finite, got {value}")
        bad = v < low if high is None else (v < low) | (v > high)
        if bool(bad.any()):
            raise ValueError(f"NonidealParams.{name} must be {_expected(name)}, got {value}")
        if integer and bool((v != v.round()).any()):
            raise ValueError(f"NonidealParams.{name} must hold whole numbers, got {value}")
        return
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"NonidealParams.{name} must be a number or tensor, got {value!r}")
    if not math.isfinite(value) or value < low or (high is not None and value > high):
        raise ValueError(
            f"NonidealParams.{name} must be finite and {_expected(name)}, got {value!r}"
        )
    if integer and value != int(value):
        raise ValueError(f"NonidealParams.{name} must be a whole number, got {value!r}")
