"""Per-axis PID attitude controller with anti-windup, a stateful baseline policy.

The law extends Eq. (16) with an integral term, with the sign convention of
:class:`~quadrl.controllers.laws.PDGains` (negative gains are negative feedback):

    tau = k_p * e + k_i * integral(e dt) + k_d * rate,    e = attitude - desired,

and goes through the mixer of Eq. (17); the throttles are clipped to [0, 1]. The derivative
acts on the measured rate, not on d(e)/dt, so a step in the desired attitude causes no
derivative kick. Tuning and measured behaviour: ``docs/pid_tuning.md``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor

from quadrl import keys
from quadrl.controllers.laws import PDGains, check_total_lift, mix
from quadrl.dynamics.params import ParamValue, QuadrotorParams

logger = logging.getLogger(__name__)

Triple = tuple[float, float, float]


@dataclass(frozen=True)
class PIDGains:
    """Per-axis PID gains in throttle units per rad, per rad s and per rad/s.

    Same sign convention as :class:`~quadrl.controllers.laws.PDGains`:
    ``tau = k_p * e + k_i * integral(e) + k_d * rate``; every gain must be <= 0 (a positive
    gain is positive feedback, almost always Eq. (16)'s printed sign copied by mistake).

    Attributes:
        k_p: ``(k_p_phi, k_p_theta, k_p_psi)``, throttle per rad.
        k_i: ``(k_i_phi, k_i_theta, k_i_psi)``, throttle per (rad s).
        k_d: ``(k_d_phi, k_d_theta, k_d_psi)``, throttle per (rad/s).
    """

    k_p: Triple
    k_i: Triple
    k_d: Triple

    def __post_init__(self) -> None:
        for name in ("k_p", "k_i", "k_d"):
            value = tuple(getattr(self, name))
            if len(value) != 3:
                raise ValueError(
                    f"PIDGains.{name} needs 3 values (roll, pitch, yaw), got {value!r}"
                )
            if not all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in value
            ):
                raise ValueError(f"PIDGains.{name} must be finite numbers, got {value!r}")
            if any(v > 0 for v in value):
                raise ValueError(
                    f"PIDGains.{name} must be <= 0 (tau = k*e is negative feedback only for "
                    f"k <= 0, see docs/deviations.md), got {value!r}"
                )
            object.__setattr__(self, name, tuple(float(v) for v in value))

    @classmethod
    def from_pd(cls, pd: PDGains, k_i: Triple) -> PIDGains:
        """PD gains plus an integral gain."""
        return cls(k_p=pd.k_p, k_i=k_i, k_d=pd.k_d)

    def as_pd(self) -> PDGains:
        """The proportional and derivative part alone."""
        return PDGains(k_p=self.k_p, k_d=self.k_d)


DEFAULT_PID_GAINS = PIDGains(
    k_p=(-4.0, -4.0, -6.0), k_i=(-16.0, -16.0, -8.0), k_d=(-0.2, -0.2, -0.7)
)
"""Gains tuned on the nominal airframe by ``scripts/tune_pid.py`` (``docs/pid_tuning.md``)."""


def mixer_jacobian(
    dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu"
) -> Tensor:
    """``(3, 4)`` matrix ``d a_j / d tau_i`` of the mixer of Eq. (17) (it is affine in tau)."""
    eye = torch.eye(3, dtype=dtype, device=device)
    return mix(eye, 0.0)


def windup_mask(error: Tensor, k_i: Tensor, throttle: Tensor, jacobian: Tensor) -> Tensor:
    """Axes whose integration would drive a saturated rotor further into saturation.

    Conditional integration generalised to the mixer: axis ``i`` is frozen when the
    integral term's change ``k_i e dt`` moves some rotor ``j`` that is already above 1
    upwards, or one already below 0 downwards (``jacobian[i, j]`` is the sign of the coupling).

    Args:
        error: ``(*B, 3)`` attitude error (rad).
        k_i: ``(3,)`` or ``(*B, 3)`` integral gains.
        throttle: ``(*B, 4)`` unclipped mixer output.
        jacobian: ``(3, 4)`` from :func:`mixer_jacobian`.

    Returns:
        ``(*B, 3)`` bool, True where the integral must not grow this step.
    """
    push = torch.sign(k_i * error).unsqueeze(-1) * jacobian  # (*B, 3, 4)
    high = (throttle > 1.0).unsqueeze(-2)
    low = (throttle < 0.0).unsqueeze(-2)
    return ((push > 0) & high | (push < 0) & low).any(-1)


class PIDController(TensorDictModuleBase):
    """Stateful PID attitude controller with the interface of a trained actor on the bare env.

    Reads ``"attitude"``, ``"rates"``, ``"desired_attitude"`` and ``"step_count"`` and writes
    ``"action"``: ``clip(mix(tau, T), 0, 1)``, shape ``(*B, 4)``. The integral of the error,
    one per env and axis (shape ``(*B, 3)``, rad s), is held between calls and reset to 0
    for every env whose ``"step_count"`` is 0, so ``env.rollout(..., policy=pid)`` and a
    collector with auto-resets start each episode with an empty integrator. An env built
    with ``stagger_start=True`` starts the episodes of a full reset at step counts above 0,
    which this module cannot tell from the middle of an episode: call :meth:`reset` after
    such a reset (the evaluation builds its envs unstaggered). A change of
    batch shape, device or dtype between calls re-initialises it to 0. Call the module once
    per env step, in time order: each element of the batch is an independent controller, so
    a stored ``(T, N)`` trajectory passed at once is not replayed in time.

    One call, with ``I`` the stored integral (0 on a fresh episode)::

        u_pre = mix(k_p e + k_i I + k_d rate, T)
        I    <- clamp(I + e dt, +-I_max) on the axes not frozen by :func:`windup_mask`(u_pre)
        action = clip(mix(k_p e + k_i I + k_d rate, T), 0, 1)

    Anti-windup is conditional integration (an axis stops integrating while its growth
    would push a saturated rotor further; it still unwinds) plus a clamp
    ``|k_i I| <= integral_torque_limit`` per axis; see ``docs/pid_tuning.md`` for why.

    Args:
        gains: one :class:`PIDGains` for all envs, or a sequence of N (one per env; the
            batch must then be ``(N,)`` or broadcast against it).
        total_lift: T of Eq. (17), a float or a ``(N,)`` tensor (read at every call:
            ``env.total_lift`` follows a randomised lift redrawn at the env's resets).
        dt: control step of the integral (s).
        integral_torque_limit: bound on ``|k_i I|`` per axis in throttle units (> 0); an
            axis with ``k_i = 0`` keeps ``I = 0``.
    """

    in_keys = [keys.ATTITUDE, keys.RATES, keys.DESIRED_ATTITUDE, keys.STEP_COUNT]
    out_keys = ["action"]

    k_p: Tensor
    k_i: Tensor
    k_d: Tensor
    integral_limit: Tensor
    jacobian: Tensor
    _integral: Tensor | None

    def __init__(
        self,
        gains: PIDGains | Sequence[PIDGains] = DEFAULT_PID_GAINS,
        total_lift: ParamValue = 2.0,
        dt: float = QuadrotorParams().dt,
        integral_torque_limit: float = 0.25,
    ) -> None:
        super().__init__()
        if isinstance(gains, PIDGains):
            table: Sequence[PIDGains] = [gains]
        else:
            table = list(gains)
            if not table or not all(isinstance(g, PIDGains) for g in table):
                raise TypeError(
                    f"gains must be PIDGains or a non-empty sequence of them, got {gains!r}"
                )
        for name in ("dt", "integral_torque_limit"):
            value = dt if name == "dt" else integral_torque_limit
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not (math.isfinite(value) and value > 0)
            ):
                raise ValueError(f"PIDController.{name} must be a finite number > 0, got {value!r}")
        self.gains = gains if isinstance(gains, PIDGains) else tuple(table)
        check_total_lift(total_lift, "PIDController.total_lift")
        if isinstance(total_lift, Tensor) and total_lift.ndim == 2:
            total_lift = total_lift.squeeze(-1)  # (N, 1) would broadcast to (N, N) in mix
        self.total_lift = total_lift
        self.dt = float(dt)
        self.integral_torque_limit = float(integral_torque_limit)
        # (3,) for shared gains, (N, 3) for one set per env; non-persistent: a checkpoint of
        # the module holds no state, the gains come from the constructor.
        for name in ("k_p", "k_i", "k_d"):
            t = torch.tensor([getattr(g, name) for g in table], dtype=torch.float32)
            self.register_buffer(name, t[0] if len(table) == 1 else t, persistent=False)
        k_i_abs = self.k_i.abs()
        limit = torch.where(k_i_abs > 0, self.integral_torque_limit / k_i_abs.clamp_min(1e-12), 0.0)
        self.register_buffer("integral_limit", limit, persistent=False)
        self.register_buffer("jacobian", mixer_jacobian(), persistent=False)
        self._integral = None

    @property
    def integral(self) -> Tensor | None:
        """``(*B, 3)`` integral of the error (rad s) after the last call; None before any."""
        return self._integral

    def reset(self, mask: Tensor | None = None) -> None:
        """Empty the integrator of every env (``mask=None``) or of those where ``mask`` is True.

        Args:
            mask: ``(*B,)`` or ``(*B, 1)`` bool, the batch shape of the last call.
        """
        if mask is None or self._integral is None:
            self._integral = None
            return
        mask = mask.to(device=self._integral.device, dtype=torch.bool)
        if mask.shape == self._integral.shape[:-1] + (1,):
            mask = mask.squeeze(-1)
        if mask.shape != self._integral.shape[:-1]:
            raise ValueError(
                f"reset mask must have the batch shape {tuple(self._integral.shape[:-1])}, "
                f"got {tuple(mask.shape)}"
            )
        self._integral = self._integral.masked_fill(mask.unsqueeze(-1), 0.0)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        attitude, rates = keys.measured_state(tensordict)  # what the sensors report
        error = attitude - tensordict.get(keys.DESIRED_ATTITUDE)
        step_count = tensordict.get(keys.STEP_COUNT, None)
        if step_count is None:
            raise KeyError(
                f"PIDController needs {keys.STEP_COUNT!r} in the tensordict to reset its "
                "integrator at episode starts (QuadrotorAttitudeEnv provides it)"
            )
        integral = self._integral
        if (
            integral is None
            or integral.shape != error.shape
            or integral.device != error.device
            or integral.dtype != error.dtype
        ):
            if integral is not None:
                logger.debug(
                    "PIDController: batch %s -> %s, integrator reset", integral.shape, error.shape
                )
            integral = torch.zeros_like(error)
        fresh = step_count.reshape(error.shape[:-1] + (1,)) == 0
        integral = integral.masked_fill(fresh, 0.0)

        k_p, k_i, k_d = (t.to(error) for t in (self.k_p, self.k_i, self.k_d))
        lift = self.total_lift
        if isinstance(lift, Tensor):
            lift = lift.to(error)
        jac = self.jacobian.to(error)
        pd = k_p * error + k_d * rates  # Eq. 16 (sign: docs/deviations.md)
        u_pre = mix(pd + k_i * integral, lift)  # Eq. 17
        frozen = windup_mask(error, k_i, u_pre, jac)
        limit = self.integral_limit.to(error)
        integral = integral + torch.where(frozen, 0.0, error * self.dt)
        integral = torch.maximum(torch.minimum(integral, limit), -limit).detach()
        self._integral = integral
        throttle = mix(pd + k_i * integral, lift)
        tensordict.set("action", throttle.clamp(0.0, 1.0))  # actuator saturation
        return tensordict
