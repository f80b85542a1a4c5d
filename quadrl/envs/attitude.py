"""Batched quadrotor attitude environment (TorchRL ``EnvBase``)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from quadrl import keys
from quadrl.controllers.laws import PDGains, sas_throttle
from quadrl.dynamics import DynamicsCoefficients, QuadrotorParams, integrate

AngleSpec = float | Sequence[float] | Sequence[Sequence[float]] | torch.Tensor


class QuadrotorAttitudeEnv(EnvBase):
    """N quadrotors' attitude dynamics in one batch, stepped with explicit Euler by default.

    The tensordict carries the raw state (``"attitude"`` rad, ``"rates"`` rad/s,
    ``"desired_attitude"`` rad, ``"step_count"``) and the policy input ``"observation"``
    ``(N, 6)`` = ``[(attitude - desired) / angle_limit, rates / rate_limit]``. The action
    ``(N, 4)`` is the rotor throttles ``a_i = Omega_i^2 / Omega_m^2``; values outside [0, 1]
    saturate (are clipped), NaN or infinite values raise, and so do integer or bool actions
    (TypeError: convert explicitly). Stepping before ``reset()`` raises a RuntimeError that
    says so. ``("next", "applied_action")`` is the throttle actually applied. Conventions
    (units, order, signs, rotor numbering and spin, Euler angles, normalisation):
    ``docs/spec.md``.

    Reward (Eq. 18) on the attitude error ``e``: ``-alpha |e| - beta |rates|^2``. An episode
    terminates when any angle leaves ``+-angle_limit`` and is truncated after
    ``episode_length_s``. On termination the reward also carries a penalty (see
    :attr:`termination_penalty_per_step`) so that leaving the envelope is never better than
    staying in it, whatever the later rewards would have been.

    Args:
        num_envs: batch size N.
        device: torch device.
        params: airframe; any physical field may be a ``(N,)`` tensor.
        alpha: weight of the attitude-error norm in the reward.
        beta: weight of the squared rate norm in the reward.
        termination_penalty: ``None`` (default) for the automatic penalty, which equals the
            worst possible in-envelope step reward times the steps left in the episode plus
            one; a float for a fixed penalty instead (``0`` disables it).
        episode_length_s: truncation time (s).
        init_attitude_range_deg: initial angles uniform in ``+-range`` (scalar or one per
            axis), used where ``initial_attitude_deg`` is None.
        init_rate_range_deg: initial rates uniform in ``+-range`` deg/s.
        initial_attitude_deg: fixed initial angles, ``(3,)`` for all envs or ``(N, 3)``.
        desired_attitude_deg: target angles, ``(3,)`` or ``(N, 3)``.
        desired_attitude_range_deg: if set, a new target uniform in ``+-range`` at each reset
            (overrides ``desired_attitude_deg``).
        randomize: ``{field: (low, high)}``: per-env uniform draw of physical parameters at
            each reset of that env, e.g. ``{"arm_length": (0.2, 0.6)}``.
        validate_actions: check shape and finiteness of every action (on CUDA the finiteness
            is recorded on the device and raised by :meth:`check_actions`: no host sync per
            step).
        seed: seed of the env's own generator.
        dtype: floating dtype of the state.
    """

    _supports_set_state = False

    def __init__(
        self,
        num_envs: int = 1,
        device: torch.device | str = "cpu",
        params: QuadrotorParams | None = None,
        *,
        alpha: float = 1.0,
        beta: float = 0.01,
        termination_penalty: float | None = None,
        episode_length_s: float = 5.0,
        init_attitude_range_deg: float | Sequence[float] = 30.0,
        init_rate_range_deg: float = 0.0,
        initial_attitude_deg: AngleSpec | None = None,
        desired_attitude_deg: AngleSpec = (0.0, 0.0, 0.0),
        desired_attitude_range_deg: float | None = None,
        randomize: Mapping[str, tuple[float, float]] | None = None,
        validate_actions: bool = True,
        seed: int | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.num_envs = num_envs
        self.params = params if params is not None else QuadrotorParams()
        self.state_dtype = dtype
        _check_nonneg("alpha", alpha)
        _check_nonneg("beta", beta)
        if termination_penalty is not None:
            _check_nonneg("termination_penalty", termination_penalty)
        _check_positive("episode_length_s", episode_length_s)
        self.alpha, self.beta = float(alpha), float(beta)
        self.max_steps = max(1, round(episode_length_s / self.params.dt))
        self.validate_actions = validate_actions
        limit_deg = math.degrees(self.params.angle_limit)

        n = self.params.batch_size
        if n is not None and n != num_envs:
            raise ValueError(f"params hold per-env tensors of length {n}, but num_envs={num_envs}")
        self._param_tensors = {
            name: self._per_env(getattr(self.params, name))
            for name in QuadrotorParams.physical_fields()
        }
        self.randomize = dict(randomize or {})
        for name, bounds in self.randomize.items():
            if name not in self._param_tensors:
                raise ValueError(
                    f"randomize: unknown parameter {name!r}; expected one of "
                    f"{QuadrotorParams.physical_fields()}"
                )
            low, high = (float(b) for b in bounds)
            if not (math.isfinite(low) and math.isfinite(high) and low <= high):
                raise ValueError(f"randomize[{name!r}] needs finite low <= high, got {bounds!r}")
            self.params.replace(**{name: low})  # validates the range ends
            self.params.replace(**{name: high})
        self._refresh_coefficients()

        self.init_attitude_range = self._range_rad(
            "init_attitude_range_deg", init_attitude_range_deg, limit_deg
        )
        _check_nonneg("init_rate_range_deg", init_rate_range_deg)
        self.init_rate_range = min(math.radians(init_rate_range_deg), self.params.rate_limit)
        self.initial_attitude = (
            None
            if initial_attitude_deg is None
            else self._angles_rad("initial_attitude_deg", initial_attitude_deg, limit_deg)
        )
        self.desired_attitude = self._angles_rad(
            "desired_attitude_deg", desired_attitude_deg, limit_deg
        )
        self.desired_attitude_range = (
            None
            if desired_attitude_range_deg is None
            else self._range_rad(
                "desired_attitude_range_deg", desired_attitude_range_deg, limit_deg
            )
        )
        max_desired = (
            float(self.desired_attitude_range.max())
            if self.desired_attitude_range is not None
            else float(self.desired_attitude.abs().max())
        )
        # Worst reward of one step inside the envelope: every error component at most
        # angle_limit + |desired|, every rate at most rate_limit.
        self.worst_step_reward = (
            self.alpha * math.sqrt(3.0) * (self.params.angle_limit + max_desired)
            + self.beta * 3.0 * self.params.rate_limit**2
        )
        self.termination_penalty = termination_penalty

        # observation = [error, rates] * scale: normalised by the envelope and the rate limit
        self._obs_scale = torch.tensor(
            [1.0 / self.params.angle_limit] * 3 + [1.0 / self.params.rate_limit] * 3,
            dtype=dtype,
            device=self.device,
        )
        self._generator = torch.Generator(device=self.device)
        self._set_seed(seed)
        self._make_specs()
        self._sas_gains: PDGains | None = None
        self._sas_lift: float | None = None
        self._nonfinite: torch.Tensor | None = None

    # ------------------------------------------------------------------ setup helpers
    def _per_env(self, value: float | torch.Tensor) -> torch.Tensor:
        # float64 storage: coefficients are folded in float64 and rounded once
        t = torch.as_tensor(value, dtype=torch.float64, device=self.device)
        return t.expand(self.num_envs).clone() if t.ndim == 0 else t.clone()

    def _refresh_coefficients(self) -> None:
        p = self.params.replace(**self._param_tensors) if self._varies() else self.params
        self.coefficients = DynamicsCoefficients.from_params(p, self.device, self.state_dtype)
        self.total_lift = self._param_tensors["total_lift"].to(self.state_dtype)
        self.arm_length = self._param_tensors["arm_length"].to(self.state_dtype)

    def _varies(self) -> bool:
        return bool(self.randomize) or self.params.batch_size is not None

    def _range_rad(
        self, name: str, value: float | Sequence[float], limit_deg: float
    ) -> torch.Tensor:
        t = torch.as_tensor(value, dtype=self.state_dtype, device=self.device)
        t = t.expand(3) if t.ndim == 0 else t
        if t.shape != (3,) or not bool(torch.isfinite(t).all()) or bool((t < 0).any()):
            raise ValueError(f"{name} must be one or three finite values >= 0, got {value!r}")
        if bool((t > limit_deg).any()):
            raise ValueError(
                f"{name} must not exceed the angle limit {limit_deg:g} deg, got {value!r}"
            )
        return torch.deg2rad(t)

    def _angles_rad(self, name: str, value: AngleSpec, limit_deg: float) -> torch.Tensor:
        t = torch.as_tensor(value, dtype=self.state_dtype, device=self.device)
        if t.shape == (3,):
            t = t.expand(self.num_envs, 3)
        if t.shape != (self.num_envs, 3):
            raise ValueError(
                f"{name} must have shape (3,) or (num_envs={self.num_envs}, 3), "
                f"got {tuple(t.shape)}"
            )
        if not bool(torch.isfinite(t).all()):
            raise ValueError(f"{name} must be finite, got {value!r}")
        if bool((t.abs() > limit_deg).any()):
            raise ValueError(
                f"{name} must lie inside the +-{limit_deg:g} deg envelope, got {value!r}"
            )
        return torch.deg2rad(t).clone()

    def _make_specs(self) -> None:
        n, dev, dt = self.num_envs, self.device, self.state_dtype
        rl = self.params.rate_limit
        self.observation_spec = Composite(
            {
                keys.OBSERVATION: Unbounded((n, 6), device=dev, dtype=dt),
                keys.ATTITUDE: Unbounded((n, 3), device=dev, dtype=dt),
                keys.RATES: Bounded(-rl, rl, (n, 3), device=dev, dtype=dt),
                keys.DESIRED_ATTITUDE: Unbounded((n, 3), device=dev, dtype=dt),
                keys.STEP_COUNT: Unbounded((n, 1), device=dev, dtype=torch.int64),
                keys.APPLIED_ACTION: Bounded(0.0, 1.0, (n, 4), device=dev, dtype=dt),
                keys.ARM_LENGTH: Unbounded((n, 1), device=dev, dtype=dt),
            },
            shape=(n,),
            device=dev,
        )
        self.action_spec = Bounded(0.0, 1.0, (n, 4), device=dev, dtype=dt)
        self.reward_spec = Unbounded((n, 1), device=dev, dtype=dt)
        self.done_spec = Composite(
            {
                k: Categorical(2, (n, 1), device=dev, dtype=torch.bool)
                for k in ("done", "terminated", "truncated")
            },
            shape=(n,),
            device=dev,
        )

    # ------------------------------------------------------------------ EnvBase API
    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self._generator.manual_seed(int(seed))

    def _uniform(self, half_range: torch.Tensor | float, shape: tuple[int, ...]) -> torch.Tensor:
        u = torch.rand(shape, generator=self._generator, device=self.device, dtype=self.state_dtype)
        return (2.0 * u - 1.0) * half_range

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        n = self.num_envs
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():  # noqa: SIM118
            mask = tensordict.get("_reset").reshape(n)
        if self.randomize:
            for name, (low, high) in self.randomize.items():
                u = torch.rand(
                    n, generator=self._generator, device=self.device, dtype=self.state_dtype
                )
                draw = low + (high - low) * u.double()
                cur = self._param_tensors[name]
                self._param_tensors[name] = draw if mask is None else torch.where(mask, draw, cur)
            self._refresh_coefficients()
        if self.initial_attitude is not None:
            attitude = self.initial_attitude.clone()
        else:
            attitude = self._uniform(self.init_attitude_range, (n, 3))
        rates = self._uniform(self.init_rate_range, (n, 3))
        if self.desired_attitude_range is not None:
            desired = self._uniform(self.desired_attitude_range, (n, 3))
        else:
            desired = self.desired_attitude.clone()
        zeros = torch.zeros(n, 1, dtype=torch.int64, device=self.device)
        return TensorDict(
            {
                **self._observe(attitude, rates, desired),
                keys.STEP_COUNT: zeros,
                keys.APPLIED_ACTION: torch.zeros(n, 4, dtype=self.state_dtype, device=self.device),
                "done": zeros.bool(),
                "terminated": zeros.bool(),
                "truncated": zeros.bool(),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def _observe(
        self, attitude: torch.Tensor, rates: torch.Tensor, desired: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        obs = torch.cat((attitude - desired, rates), dim=-1) * self._obs_scale
        return {
            keys.OBSERVATION: obs,
            keys.ATTITUDE: attitude,
            keys.RATES: rates,
            keys.DESIRED_ATTITUDE: desired,
            keys.ARM_LENGTH: self.arm_length.unsqueeze(-1),
        }

    def fuse_sas(self, transform) -> None:
        """Apply a :class:`~quadrl.transforms.StabilityAugmentationTransform`'s law inside
        this env's step instead of wrapping the env in ``TransformedEnv(env, transform)``.

        The env then takes the agent's residual as its action (the transform's action
        spec) and applies ``clip(k(s) + a', 0, 1)`` (Eq. 14) through the same
        :func:`~quadrl.controllers.laws.sas_throttle` the transform calls, so every number
        is the transform path's (tested); what goes is ``TransformedEnv``'s per-step work
        around it (a shallow copy, the ``Compose`` dispatch, a pass over ``"next"``).

        Args:
            transform: the SAS transform to absorb (its gains, residual limit and explicit
                ``total_lift`` if any; otherwise this env's per-env lift, as the transform
                would take from its parent).
        """
        from quadrl.transforms import StabilityAugmentationTransform

        if not isinstance(transform, StabilityAugmentationTransform):
            raise TypeError(
                f"fuse_sas needs a StabilityAugmentationTransform, got {type(transform).__name__}"
            )
        if self._sas_gains is not None:
            raise RuntimeError("this env already applies a fused SAS law")
        self.action_spec = transform.transform_action_spec(self.action_spec.clone())
        self._sas_gains = transform.gains
        self._sas_lift = transform._total_lift

    @property
    def fused_sas(self) -> PDGains | None:
        """The gains of the SAS law applied inside the step (:meth:`fuse_sas`), or None."""
        return self._sas_gains

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        if tensordict.get(keys.ATTITUDE, None) is None:
            raise RuntimeError(
                "step() before reset(): the tensordict holds no state; call env.reset() first "
                "and step the tensordict it returns (with an 'action' added)"
            )
        action = tensordict.get("action")
        if self._sas_gains is not None:
            if not action.is_floating_point():
                self._check_action(action)  # TypeError, before the SAS law would promote it
            if action.shape != (self.num_envs, 4):  # a (N, 1) residual must not broadcast
                raise ValueError(
                    f"residual action must have shape {(self.num_envs, 4)}, "
                    f"got {tuple(action.shape)}"
                )
            error = tensordict.get(keys.ATTITUDE) - tensordict.get(keys.DESIRED_ATTITUDE)
            lift = self.total_lift if self._sas_lift is None else self._sas_lift
            action = sas_throttle(error, tensordict.get(keys.RATES), action, self._sas_gains, lift)
        return self.advance(tensordict, action)

    def advance(self, tensordict: TensorDictBase, action: torch.Tensor) -> TensorDictBase:
        """One control step from the state in ``tensordict`` under the throttle ``action``
        ``(N, 4)``: the output of :meth:`_step` (checked, saturated, integrated, rewarded)."""
        if self.validate_actions:
            if action.shape != (self.num_envs, 4) or not action.is_floating_point():
                self._check_action(action)
            finite = torch.isfinite(action.sum())  # one reduction: NaN and inf survive a sum
            if self.device.type == "cpu":
                if not bool(finite):
                    self._check_action(action)  # the slow path names the bad envs
            else:  # no host sync per step on CUDA: flagged here, raised by check_actions()
                self._nonfinite = ~finite if self._nonfinite is None else self._nonfinite | ~finite
        throttle = action.clamp(0.0, 1.0)  # actuator saturation
        p = self.params
        attitude, rates = integrate(
            tensordict.get(keys.ATTITUDE),
            tensordict.get(keys.RATES),
            throttle,
            self.coefficients,
            p.dt,
            p.rate_limit,
            p.integrator,
            p.substeps,
        )
        desired = tensordict.get(keys.DESIRED_ATTITUDE)
        error = attitude - desired
        reward = rates.square().sum(-1, keepdim=True).mul_(-self.beta)
        reward.sub_(error.norm(dim=-1, keepdim=True), alpha=self.alpha)  # Eq. 18
        step_count = tensordict.get(keys.STEP_COUNT) + 1
        terminated = attitude.abs().amax(-1, keepdim=True) > p.angle_limit
        truncated = step_count >= self.max_steps
        # on CPU one reduction is cheaper than the penalty's four ops; on CUDA avoid the sync
        if self.device.type != "cpu" or bool(terminated.any()):
            reward = reward - terminated * self._penalty(step_count)
        obs = torch.cat((error, rates), dim=-1).mul_(self._obs_scale)
        return TensorDict._new_unsafe(
            {
                keys.OBSERVATION: obs,
                keys.ATTITUDE: attitude,
                keys.RATES: rates,
                keys.DESIRED_ATTITUDE: desired,
                keys.ARM_LENGTH: tensordict.get(keys.ARM_LENGTH),  # changes only at reset
                keys.STEP_COUNT: step_count,
                keys.APPLIED_ACTION: throttle,
                "reward": reward,
                "done": terminated | truncated,
                "terminated": terminated,
                "truncated": truncated,
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def _penalty(self, step_count: torch.Tensor) -> torch.Tensor | float:
        if self.termination_penalty is not None:
            return self.termination_penalty
        return self.worst_step_reward * (self.max_steps - step_count + 1).to(self.state_dtype)

    def _check_action(self, action: torch.Tensor) -> None:
        if not action.is_floating_point():
            # an int or bool "throttle" is almost always a bug (a discrete policy, a mask)
            raise TypeError(
                f"action must be a floating tensor of throttles in [0, 1], got {action.dtype}; "
                "convert it explicitly (action.float()) if that is what you mean"
            )
        if action.shape != (self.num_envs, 4):
            raise ValueError(
                f"action must have shape (num_envs={self.num_envs}, 4), got {tuple(action.shape)}"
            )
        if not bool(torch.isfinite(action).all()):
            bad = (~torch.isfinite(action)).any(-1).nonzero().flatten().tolist()
            raise ValueError(f"action contains NaN or inf (env indices {bad[:10]})")

    def check_actions(self) -> None:
        """Raise if a NaN or infinite action reached the env since the last call.

        On CPU every step checks its action (one reduction); on CUDA that check would be a
        host sync per step, so the steps only record it on the device and this call (the
        training loop makes it once per iteration) raises.
        """
        flag, self._nonfinite = self._nonfinite, None
        if flag is not None and bool(flag):
            raise ValueError("an action contained NaN or inf since the last check_actions()")

    def termination_penalty_per_step(self) -> float:
        """Worst in-envelope step reward magnitude used by the automatic penalty."""
        return self.worst_step_reward


def _check_nonneg(name: str, value: float) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value < 0
    ):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def _check_positive(name: str, value: float) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
