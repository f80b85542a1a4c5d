"""PD stability augmentation as a TorchRL action transform (Eqs. 14-17)."""

from __future__ import annotations

from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, TensorSpec
from torchrl.envs.transforms import Transform

from quadrl import bounds, keys
from quadrl.controllers.laws import (
    PDGains,
    check_total_lift,
    get_preset,
    pd_throttle,
    sas_throttle,
)


class StabilityAugmentationTransform(Transform):
    """Turns the agent's action into a residual on top of a PD law: Eqs. (14)-(15).

    The env seen by the agent is ``f'(s, a') = f(s, clip(k(s) + a', 0, 1))`` with ``k(s)`` the
    PD law (Eq. 16, sign convention of :class:`~quadrl.controllers.laws.PDGains`) through the
    mixer (Eq. 17). The agent's action spec becomes ``[-residual_limit, residual_limit]^4``
    (throttle units). The collected ``"action"`` stays the agent's own residual (TorchRL
    applies the inverse transform to a shallow copy), and the env records the applied
    throttle under ``("next", "applied_action")``.

    Args:
        gains: a :class:`PDGains` or a Table 3 preset name (``"param_i"``, ``"param_ii"``,
            ``"param_iii"``).
        residual_limit: half-width of the residual action range (> 0). 0.5 lets the agent
            move any rotor from hover to idle or full throttle.
        total_lift: T of Eq. (17); ``None`` takes the parent env's (per-env) value.
    """

    def __init__(
        self,
        gains: PDGains | str = "param_iii",
        residual_limit: float = 0.5,
        total_lift: float | None = None,
    ) -> None:
        super().__init__(in_keys_inv=["action"], out_keys_inv=["action"])
        self.gains = get_preset(gains) if isinstance(gains, str) else gains
        if not isinstance(self.gains, PDGains):
            raise TypeError(f"gains must be PDGains or a preset name, got {gains!r}")
        bounds.residual_limit(residual_limit)
        if total_lift is not None:
            check_total_lift(total_lift, "total_lift", tensors=False)
        self.residual_limit = float(residual_limit)
        self._total_lift = total_lift

    @property
    def given_total_lift(self) -> float | None:
        """The ``total_lift`` (N) passed to the constructor; None: the attached env's."""
        return self._total_lift

    @property
    def total_lift(self):
        if self._total_lift is not None:
            return self._total_lift
        parent = self.parent
        base = parent.base_env if parent is not None else None
        if base is None or not hasattr(base, "total_lift"):
            raise RuntimeError(
                "StabilityAugmentationTransform needs total_lift: pass it, or attach the "
                "transform to a QuadrotorAttitudeEnv"
            )
        return base.total_lift

    def _target(self, tensordict: TensorDictBase):
        # a QuadrotorAttitudeEnv parent knows where its target is (the tensordict, or the env
        # itself where info_keys=False leaves a fixed target out of the tensordict)
        base = self.parent.base_env if self.parent is not None else None
        if base is not None and hasattr(base, "target"):
            return base.target(tensordict)
        desired = tensordict.get(keys.DESIRED_ATTITUDE, None)
        if desired is None:
            raise KeyError(
                f"StabilityAugmentationTransform needs {keys.DESIRED_ATTITUDE!r} in the "
                "tensordict or a QuadrotorAttitudeEnv parent"
            )
        return desired

    def augment(self, tensordict: TensorDictBase):
        """``k(s)`` for the state in ``tensordict``: ``(*B, 4)`` unclipped throttles."""
        # the measured state where the env has a sensor model on (a real SAS sees its IMU)
        attitude, rates = keys.measured_state(tensordict)
        error = attitude - self._target(tensordict)
        return pd_throttle(error, rates, self.gains, self.total_lift)

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        residual = tensordict.get("action")
        expected = (*tensordict.batch_size, 4)
        if residual.shape != expected:  # a (N, 1) residual must not broadcast to all rotors
            raise ValueError(
                f"residual action must have shape {expected}, got {tuple(residual.shape)}"
            )
        attitude, rates = keys.measured_state(tensordict)  # what the IMU reports
        error = attitude - self._target(tensordict)
        applied = sas_throttle(error, rates, residual, self.gains, self.total_lift)  # Eq. 14
        tensordict.set("action", applied)
        return tensordict

    def transform_action_spec(self, action_spec: TensorSpec) -> TensorSpec:
        if isinstance(action_spec, Composite):
            inner = action_spec["action"]
            action_spec["action"] = self.transform_action_spec(inner)
            return action_spec
        lim = self.residual_limit
        return Bounded(
            -lim, lim, action_spec.shape, device=action_spec.device, dtype=action_spec.dtype
        )
