"""Physical and numerical parameters of the quadrotor attitude model (Table 2)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import torch

ParamValue = float | torch.Tensor
"""A scalar, or a per-env tensor of shape ``(N,)`` (one value per airframe in a batch)."""

INTEGRATORS = ("euler", "rk4")
RATE_LIMIT_DEG = 258.0
"""Default |body rate| clamp (deg/s; Sec. IV): ``QuadrotorParams.rate_limit`` in rad/s."""
ANGLE_LIMIT_DEG = 45.0
"""Default flight envelope (deg; Sec. IV): ``QuadrotorParams.angle_limit`` in rad."""
MAX_TOTAL_LIFT = 4.0
"""Largest T of Eq. (17): the four rotors at full throttle."""

# Fields that may be per-env tensors, with the lower bound each must respect and whether
# the bound itself is allowed.
_PHYSICAL_BOUNDS: dict[str, tuple[float, bool]] = {
    "arm_length": (0.0, False),
    "thrust_coeff": (0.0, False),
    "yaw_coeff": (0.0, False),
    "rotor_inertia": (0.0, True),
    "inertia_x": (0.0, False),
    "inertia_y": (0.0, False),
    "inertia_z": (0.0, False),
    "drag_x": (0.0, True),
    "drag_y": (0.0, True),
    "drag_z": (0.0, True),
    "omega_max": (0.0, False),
    "total_lift": (0.0, False),
}


@dataclass(frozen=True)
class QuadrotorParams:
    """Quadrotor attitude-model parameters in SI units (angles in rad).

    Defaults are Table 2 of the paper plus the decisions of ``docs/deviations.md``
    (``omega_max`` = 100 rad/s and ``total_lift`` = 2.0 are not given by the paper).
    Every physical field may be a tensor of shape ``(N,)`` so that N different airframes
    run in one batch; the numerical fields are scalars.

    Attributes:
        arm_length: L, rotor-to-centre distance (m).
        thrust_coeff: b, thrust per unit Omega^2 (N s^2).
        yaw_coeff: K_psi = c * b, reaction torque per unit Omega^2 (N m s^2).
        rotor_inertia: I_p, rotor moment of inertia (kg m^2) in the gyroscopic term.
        inertia_x: I_x (kg m^2). inertia_y: I_y. inertia_z: I_z.
        drag_x: rotational drag d_phi (N m s). drag_y: d_theta. drag_z: d_psi.
        omega_max: Omega_m, rotor speed at full throttle (rad/s).
        total_lift: T of Eq. (17), the summed throttle of the four rotors when level,
            in (0, 4].
        dt: control step (s).
        rate_limit: |rate| clamp (rad/s); 258 deg/s.
        angle_limit: episode ends when any |angle| exceeds this (rad); 45 deg.
        integrator: ``"euler"`` (explicit, default) or ``"rk4"``.
        substeps: integration sub-steps per control step (>= 1).
    """

    arm_length: ParamValue = 0.31
    thrust_coeff: ParamValue = 0.000572
    yaw_coeff: ParamValue = 0.000172
    rotor_inertia: ParamValue = 0.0073
    inertia_x: ParamValue = 0.008
    inertia_y: ParamValue = 0.008
    inertia_z: ParamValue = 0.03
    drag_x: ParamValue = 0.001
    drag_y: ParamValue = 0.001
    drag_z: ParamValue = 0.001
    omega_max: ParamValue = 100.0
    total_lift: ParamValue = 2.0
    dt: float = 0.02
    rate_limit: float = math.radians(RATE_LIMIT_DEG)
    angle_limit: float = math.radians(ANGLE_LIMIT_DEG)
    integrator: str = "euler"
    substeps: int = 1

    def __post_init__(self) -> None:
        for name, (low, inclusive) in _PHYSICAL_BOUNDS.items():
            _check_value(name, getattr(self, name), low, inclusive)
        tl = self.total_lift
        tl_max = float(tl.max()) if isinstance(tl, torch.Tensor) else float(tl)
        if tl_max > MAX_TOTAL_LIFT:
            raise ValueError(
                f"QuadrotorParams.total_lift must be in (0, {MAX_TOTAL_LIFT:g}], got {tl!r}"
            )
        for name in ("dt", "rate_limit", "angle_limit"):
            value = getattr(self, name)
            if isinstance(value, torch.Tensor | bool) or not isinstance(value, int | float):
                raise TypeError(f"QuadrotorParams.{name} must be a float, got {value!r}")
            _check_value(name, float(value), 0.0, False)
        if self.angle_limit >= math.pi / 2:
            raise ValueError(
                f"QuadrotorParams.angle_limit must be below pi/2 rad, got {self.angle_limit!r}"
            )
        if self.integrator not in INTEGRATORS:
            raise ValueError(
                f"QuadrotorParams.integrator must be one of {INTEGRATORS}, got {self.integrator!r}"
            )
        if not isinstance(self.substeps, int) or isinstance(self.substeps, bool):
            raise TypeError(f"QuadrotorParams.substeps must be an int, got {self.substeps!r}")
        if self.substeps < 1:
            raise ValueError(f"QuadrotorParams.substeps must be >= 1, got {self.substeps!r}")

    @classmethod
    def physical_fields(cls) -> tuple[str, ...]:
        """Names of the fields that may be per-env tensors."""
        return tuple(_PHYSICAL_BOUNDS)

    def replace(self, **changes: Any) -> QuadrotorParams:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def batch_size(self) -> int | None:
        """N if any field is a per-env tensor of shape ``(N,)``, else None."""
        sizes = {
            getattr(self, n).shape[0]
            for n in _PHYSICAL_BOUNDS
            if isinstance(getattr(self, n), torch.Tensor) and getattr(self, n).ndim == 1
        }
        if len(sizes) > 1:
            raise ValueError(f"QuadrotorParams per-env tensors disagree in length: {sorted(sizes)}")
        return sizes.pop() if sizes else None

    @property
    def hover_throttle(self) -> ParamValue:
        """Throttle of each rotor when the four share ``total_lift`` equally."""
        return self.total_lift / 4.0


def _check_value(name: str, value: Any, low: float, inclusive: bool) -> None:
    if isinstance(value, torch.Tensor):
        if value.ndim > 1:
            raise ValueError(
                f"QuadrotorParams.{name} must be a scalar or a (N,) tensor, "
                f"got shape {tuple(value.shape)}"
            )
        if not torch.is_floating_point(value):
            raise TypeError(f"QuadrotorParams.{name} must be a floating tensor, got {value.dtype}")
        if not bool(torch.isfinite(value).all()):
            raise ValueError(f"QuadrotorParams.{name} must be finite, got {value}")
        bad = value < low if inclusive else value <= low
        if bool(bad.any()):
            op = ">=" if inclusive else ">"
            raise ValueError(f"QuadrotorParams.{name} must be {op} {low}, got {value}")
        return
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"QuadrotorParams.{name} must be a number or tensor, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"QuadrotorParams.{name} must be finite, got {value!r}")
    if (value < low) if inclusive else (value <= low):
        op = ">=" if inclusive else ">"
        raise ValueError(f"QuadrotorParams.{name} must be {op} {low}, got {value!r}")
