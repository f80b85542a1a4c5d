"""Batched quadrotor attitude environment (TorchRL ``EnvBase``)."""

from __future__ import annotations

import functools
import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase, unravel_key
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, RewardSum

from quadrl import bounds, keys
from quadrl.controllers.laws import PDGains, sas_throttle
from quadrl.dynamics import DynamicsCoefficients, NonidealParams, QuadrotorParams, integrate
from quadrl.dynamics.randomization import draw, parse_distribution
from quadrl.envs.nonideal import NonidealModels
from quadrl.envs.penalty import automatic_penalty, worst_step_reward
from quadrl.transforms import StabilityAugmentationTransform

_DONE_KEYS = ("done", "terminated", "truncated")

PRIVILEGED_REFERENCE = {"motor_tau_rise": 0.1, "motor_tau_fall": 0.1, "command_delay": 5.0}
"""Scales (s, s, steps) of the actuator fields in the privileged vector."""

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

    The actuator, sensor and disturbance models of :class:`~quadrl.dynamics.NonidealParams`
    (all off by default: the paper's model) act between the command and the dynamics
    (delay, then rotor lag), on the dynamics (external torque) and between the state and
    the observation (bias and noise). The reward and the termination always use the true
    state, which stays under ``"attitude"`` and ``"rates"``; with a sensor model on, the
    measured state is under ``"measured_attitude"`` / ``"measured_rates"`` and the
    observation is built from it.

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
        randomize: ``{field: (low, high)}`` or ``{field: (low, high, "log_uniform")}``:
            per-env draw at each reset of that env of any physical field of ``params`` or
            field of ``nonideal`` (:mod:`quadrl.dynamics.randomization`), e.g.
            ``{"arm_length": (0.2, 0.6)}``.
        nonideal: actuator, sensor and disturbance models; any field may be ``(N,)``.
        observe_action: append the commanded throttle, centred as ``2 a - 1``, to the
            observation (``(N, 10)``): with a history transform, an action history.
        privileged: write ``"privileged"`` (true parameters and state, see
            :meth:`privileged_layout`) for an asymmetric critic.
        action_rate_penalty: weight ``lambda`` of an extra reward term
            ``-lambda sum_i |a_i(t) - a_i(t-1)|`` on the commanded throttles (0 = the
            paper's reward); SimpleFlight penalises action differences the same way.
        hover_penalty: weight ``mu`` of an extra reward term ``-mu |mean_i a_i - u_h|`` on
            the commanded throttles, ``u_h`` the airframe's hover throttle (0 = the paper's
            reward). The attitude model leaves the collective throttle free (only throttle
            differences make torque), so without it a policy can let the collective drift
            into saturation, which a real vehicle, needing its hover thrust, cannot do.
        validate_actions: check shape and finiteness of every action (on CUDA the finiteness
            is recorded on the device and raised by :meth:`check_actions`: no host sync per
            step).
        stagger_start: at a full reset (no ``"_reset"`` mask: the first one of a collector),
            start each env's step count uniformly in ``[0, max_steps)``, so that the first
            episodes truncate at spread-out steps and later episode ends stay spread
            (partial resets start at 0 as usual). A policy that detects episode starts by
            a step count of 0 (``PIDController``) does not see those first starts.
        info_keys: write the entries the step never reads back into every step and reset
            (the default): ``"arm_length"`` (the episode's arm length, constant between
            resets), ``"applied_action"`` (the throttle applied over the step) and, with a
            fixed target (no ``desired_attitude_range_deg``), ``"desired_attitude"``.
            ``False`` leaves them out of the output and the observation spec (the step
            then takes the fixed target from the env, or from the tensordict where a
            caller puts one there): TorchRL neither copies, stacks nor merges them at
            partial resets, which a collector does at every step. Training turns them off
            (:func:`quadrl.training.factory.build_learner`: nothing in training reads
            them); evaluation, export, the Gymnasium envs and the PD controllers, which
            read them, keep the default. Every other entry is the same bit for bit.
        compile_step: run the step's arithmetic (integration, Eq. 18 reward, termination,
            truncation and, for the paper's model, the observation; :func:`transition`)
            through ``torch.compile``, compiled at the first step (tens of seconds on a
            CPU). The compiled kernel fuses the ops and rounds differently: the outputs
            equal the eager ones to float rounding (a few ulp), not bit for bit.
        seed: seed of the env's own generator.
        dtype: floating dtype of the state.
    """

    _supports_set_state = False
    total_lift: torch.Tensor  # (N,) in the state dtype, updated in place at redraws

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
        randomize: Mapping[str, Any] | None = None,
        nonideal: NonidealParams | None = None,
        observe_action: bool = False,
        privileged: bool = False,
        action_rate_penalty: float = 0.0,
        hover_penalty: float = 0.0,
        validate_actions: bool = True,
        stagger_start: bool = False,
        info_keys: bool = True,
        compile_step: bool = False,
        seed: int | None = None,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        bounds.count(num_envs, "num_envs")
        if not isinstance(dtype, torch.dtype) or not dtype.is_floating_point:
            # an integer state would fail deep in the first reset's uniform draw
            raise TypeError(f"dtype must be a floating torch.dtype, got {dtype!r}")
        for arg, given, cls in (
            ("params", params, QuadrotorParams),
            ("nonideal", nonideal, NonidealParams),
        ):
            if given is not None and not isinstance(given, cls):
                raise TypeError(f"{arg} must be a {cls.__name__} or None, got {given!r}")
        _check_seed(seed)
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.num_envs = num_envs
        self.params = params if params is not None else QuadrotorParams()
        self.state_dtype = dtype
        bounds.nonnegative(alpha, "alpha")
        bounds.nonnegative(beta, "beta")
        if termination_penalty is not None:
            bounds.nonnegative(termination_penalty, "termination_penalty")
        # refused, not rounded, between control steps (one definition: quadrl.bounds)
        self.max_steps = bounds.whole_steps(episode_length_s, self.params.dt, "episode_length_s")
        self.alpha, self.beta = float(alpha), float(beta)
        self.validate_actions = validate_actions
        self.stagger_start = bool(stagger_start)
        if not isinstance(info_keys, bool):
            raise TypeError(f"info_keys must be a bool, got {info_keys!r}")
        self.info_keys = info_keys
        if not isinstance(compile_step, bool):
            raise TypeError(f"compile_step must be a bool, got {compile_step!r}")
        self.compile_step = compile_step
        self._transition: Any = None  # transition, or its compiled form (at the first step)
        limit_deg = math.degrees(self.params.angle_limit)

        n = self.params.batch_size
        if n is not None and n != num_envs:
            raise ValueError(f"params hold per-env tensors of length {n}, but num_envs={num_envs}")
        self.nonideal = nonideal if nonideal is not None else NonidealParams()
        # every per-env value, airframe and models alike, in one dict (checkpoints save it)
        self._param_tensors = {
            name: self._per_env(getattr(self.params, name))
            for name in QuadrotorParams.physical_fields()
        }
        for name in NonidealParams.fields():
            value = self._per_env(getattr(self.nonideal, name))
            if value.shape != (num_envs,):
                raise ValueError(f"nonideal.{name} must be a scalar or ({num_envs},) tensor")
            self._param_tensors[name] = value
        self.randomize = parse_distribution(randomize)
        highest = {
            k: max(float(self._param_tensors[k].max()), self.randomize[k].high)
            if k in self.randomize
            else float(self._param_tensors[k].max())
            for k in NonidealParams.fields()
        }
        self.models = NonidealModels(
            highest,
            num_envs,
            self.device,
            dtype,
            self.params.dt,
            track_command=isinstance(action_rate_penalty, int | float) and action_rate_penalty > 0,
        )
        self.observe_action = bool(observe_action)
        self.privileged = bool(privileged)
        self._refresh_coefficients()

        self.init_attitude_range = self._range_rad(
            "init_attitude_range_deg", init_attitude_range_deg, limit_deg
        )
        bounds.nonnegative(init_rate_range_deg, "init_rate_range_deg")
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
        # a fixed target is a constant of the env: carried in the tensordict only as info
        self.carries_target = info_keys or self.desired_attitude_range is not None
        max_desired = (
            float(self.desired_attitude_range.max())
            if self.desired_attitude_range is not None
            else float(self.desired_attitude.abs().max())
        )
        self.termination_penalty = termination_penalty
        bounds.nonnegative(action_rate_penalty, "action_rate_penalty")
        self.action_rate_penalty = float(action_rate_penalty)
        bounds.nonnegative(hover_penalty, "hover_penalty")
        self.hover_penalty = float(hover_penalty)
        self.worst_step_reward = worst_step_reward(
            self.alpha,
            self.beta,
            self.params.angle_limit,
            self.params.rate_limit,
            max_desired,
            self.action_rate_penalty,
            self.hover_penalty,
        )

        # observation = [error, rates] * scale: normalised by the envelope and the rate limit
        self._obs_scale = torch.tensor(
            [1.0 / self.params.angle_limit] * 3 + [1.0 / self.params.rate_limit] * 3,
            dtype=dtype,
            device=self.device,
        )
        # the paper's model: the step skips every model hook
        self._plain = not (
            self.action_rate_penalty > 0
            or self.hover_penalty > 0
            or self.models.actuated
            or self.models.sensed
            or self.models.disturbed
            or self.observe_action
            or self.privileged
        )
        self._generator = torch.Generator(device=self.device)
        self._set_seed(seed)
        self._make_specs()
        self._sas_gains: PDGains | None = None
        self._sas_lift: float | None = None
        self._return_key: str | None = None  # fuse_reward_sum's "episode_reward"
        # maybe_reset reads the done flags on the host only on the CPU (no sync on CUDA)
        self._host_done_check = self.device.type == "cpu"
        self._nonfinite: torch.Tensor | None = None

    # ------------------------------------------------------------------ setup helpers
    def _per_env(self, value: float | torch.Tensor) -> torch.Tensor:
        # float64 storage: coefficients are folded in float64 and rounded once
        t = torch.as_tensor(value, dtype=torch.float64, device=self.device)
        return t.expand(self.num_envs).clone() if t.ndim == 0 else t.clone()

    def _refresh_coefficients(self) -> None:
        physical = {k: self._param_tensors[k] for k in QuadrotorParams.physical_fields()}
        p = self.params.replace(**physical) if self._varies() else self.params
        self.coefficients = DynamicsCoefficients.from_params(p, self.device, self.state_dtype)
        lift = self._param_tensors["total_lift"].to(self.state_dtype)
        if hasattr(self, "total_lift"):
            # in place: a controller built with ``total_lift=env.total_lift`` (the PD and
            # PID baselines) holds this tensor, and must see the lift redrawn at a reset
            self.total_lift.copy_(lift)
        else:  # a copy: in float64 ``.to`` returns the parameter tensor itself
            self.total_lift = lift.clone()
        self.arm_length = self._param_tensors["arm_length"].to(self.state_dtype)
        hover = torch.as_tensor(p.hover_throttle, dtype=self.state_dtype, device=self.device)
        self.hover_throttle = hover.expand(self.num_envs).unsqueeze(-1)  # (N, 1)
        self.models.refresh(self._param_tensors, self.params.replace(**physical))
        if self.privileged:
            self._privileged_params = self._privileged_parameters()

    def _varies(self) -> bool:
        return bool(self.randomize) or self.params.batch_size is not None

    def _range_rad(
        self, name: str, value: float | Sequence[float], limit_deg: float
    ) -> torch.Tensor:
        t = self._as_angles(name, value, "one or three half-widths in deg")
        t = t.expand(3) if t.ndim == 0 else t
        if t.shape != (3,):
            raise ValueError(f"{name} must be one or three values, got {value!r}")
        bounds.angle_range(t.tolist(), limit_deg, name, shown=value)
        return torch.deg2rad(t)

    def _as_angles(self, name: str, value: Any, expected: str) -> torch.Tensor:
        try:
            return torch.as_tensor(value, dtype=self.state_dtype, device=self.device)
        except (TypeError, ValueError, RuntimeError):  # a string, None, a ragged list
            raise ValueError(f"{name}={value!r} is invalid: expected {expected}") from None

    def _angles_rad(self, name: str, value: AngleSpec, limit_deg: float) -> torch.Tensor:
        t = self._as_angles(name, value, f"angles in deg, shape (3,) or ({self.num_envs}, 3)")
        if t.shape == (3,):
            t = t.expand(self.num_envs, 3)
        if t.shape != (self.num_envs, 3):
            raise ValueError(
                f"{name} must have shape (3,) or (num_envs={self.num_envs}, 3), "
                f"got {tuple(t.shape)}"
            )
        bounds.angles(t.flatten().tolist(), limit_deg, name, shown=value)
        return torch.deg2rad(t).clone()

    def _make_specs(self) -> None:
        n, dev, dt = self.num_envs, self.device, self.state_dtype
        rl = self.params.rate_limit
        specs: dict[str, Any] = {
            keys.OBSERVATION: Unbounded((n, 6), device=dev, dtype=dt),
            keys.ATTITUDE: Unbounded((n, 3), device=dev, dtype=dt),
            keys.RATES: Bounded(-rl, rl, (n, 3), device=dev, dtype=dt),
            keys.DESIRED_ATTITUDE: Unbounded((n, 3), device=dev, dtype=dt),
            keys.STEP_COUNT: Unbounded((n, 1), device=dev, dtype=torch.int64),
            keys.APPLIED_ACTION: Bounded(0.0, 1.0, (n, 4), device=dev, dtype=dt),
            keys.ARM_LENGTH: Unbounded((n, 1), device=dev, dtype=dt),
            **self.models.specs(),
        }
        if not self.carries_target:
            del specs[keys.DESIRED_ATTITUDE]
        if not self.info_keys:
            del specs[keys.APPLIED_ACTION], specs[keys.ARM_LENGTH]
        self.observation_spec = Composite(specs, shape=(n,), device=dev)
        if self.observe_action:
            self.observation_spec[keys.OBSERVATION] = Unbounded((n, 10), device=dev, dtype=dt)
        if self.privileged:
            size = len(self.privileged_layout())
            self.observation_spec[keys.PRIVILEGED] = Unbounded((n, size), device=dev, dtype=dt)
        self.action_spec = Bounded(0.0, 1.0, (n, 4), device=dev, dtype=dt)
        self.reward_spec = Unbounded((n, 1), device=dev, dtype=dt)
        self.done_spec = Composite(
            {k: Categorical(2, (n, 1), device=dev, dtype=torch.bool) for k in _DONE_KEYS},
            shape=(n,),
            device=dev,
        )

    # ------------------------------------------------------------------ EnvBase API
    def _set_seed(self, seed: int | None) -> None:
        _check_seed(seed)
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self._generator.manual_seed(int(seed))

    def _uniform(self, half_range: torch.Tensor | float, shape: tuple[int, ...]) -> torch.Tensor:
        u = torch.empty(shape, device=self.device, dtype=self.state_dtype)
        # (2 u - 1) range with u ~ U[0, 1): uniform_ draws the same u as torch.rand and
        # computes 2 u - 1 exactly, as the two ops would (tested bit for bit)
        return u.uniform_(-1.0, 1.0, generator=self._generator).mul_(half_range)

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():  # noqa: SIM118
            mask = tensordict.get("_reset").reshape(self.num_envs)
        # every entry was built with the env's batch size and device: no validation
        return TensorDict._new_unsafe(
            self._fresh(mask), batch_size=self.batch_size, device=self.device
        )

    def _fresh(self, mask: torch.Tensor | None) -> dict[Any, Any]:
        """:meth:`_reset`'s entries: fresh episodes for every env (the draws are made for
        the whole batch whatever the mask, so the generator's stream does not depend on
        which envs reset); ``mask`` ``(N,)`` (None: a full reset) selects whose randomised
        parameters are redrawn and turns off the staggered start."""
        n = self.num_envs
        if self.randomize:
            self._redraw(mask)
        if self.initial_attitude is not None:
            attitude = self.initial_attitude.clone()
        else:
            attitude = self._uniform(self.init_attitude_range, (n, 3))
        rates = self._uniform(self.init_rate_range, (n, 3))
        if self.desired_attitude_range is not None:
            desired = self._uniform(self.desired_attitude_range, (n, 3))
        else:
            # a copy where the tensordict carries it: the tensordict must not alias the
            # env's own target (a caller writing into the entry would change the env)
            desired = (
                self.desired_attitude.clone() if self.carries_target else self.desired_attitude
            )
        dev = self.device
        if self.stagger_start and mask is None:
            step_count = torch.randint(
                0, self.max_steps, (n, 1), generator=self._generator, device=dev
            )
        else:
            step_count = torch.zeros(n, 1, dtype=torch.int64, device=dev)
        out: dict[Any, Any] = self.models.reset_state(self.total_lift / 4.0, self._generator)
        self._observe(out, attitude, rates, desired)
        out[keys.STEP_COUNT] = step_count
        if self.info_keys:
            out[keys.APPLIED_ACTION] = torch.zeros(n, 4, dtype=self.state_dtype, device=dev)
        if self._return_key is not None:  # RewardSum's reset: a new episode's sum is 0
            out[self._return_key] = torch.zeros(n, 1, dtype=self.state_dtype, device=dev)
        for key in _DONE_KEYS:
            out[key] = torch.zeros(n, 1, dtype=torch.bool, device=dev)
        return out

    def _step_and_maybe_reset(
        self, tensordict: TensorDictBase
    ) -> tuple[TensorDictBase, TensorDictBase]:
        """``EnvBase.step_and_maybe_reset`` (what a collector calls at every step) with the
        same result bit for bit (tested): the step's output under ``"next"`` of the input,
        :func:`~torchrl.envs.utils.step_mdp`'s next root and :meth:`maybe_reset`.

        TorchRL's path wraps :meth:`_step` in generic work this env never needs: partial
        steps, preset ``"next"`` values, the reward's reshape and the done flags' completion
        (the step writes all three in their spec's shape), and ``step_mdp``'s walk of key
        trees. Here the next root is built as ``step_mdp`` builds it (the input's entries
        other than ``"next"``, the done flags and the reward, then the observation and done
        entries of the step's output), from the key lists TorchRL itself caches for this env
        (``_StepMDP``, rebuilt when the specs change). Anything out of the ordinary (a
        non-tensor or nested entry, a ``"_step"`` mask or preset ``"next"``, type checks,
        post-``step_mdp`` hooks, native auto-reset, another device) takes TorchRL's path.
        """
        plan = self._lean_step_plan(tensordict)
        if plan is None:
            return super()._step_and_maybe_reset(tensordict)
        excluded, from_next, reward_shape = plan
        entries = tensordict._tensordict  # noqa: SLF001 (a TensorDict's dict of entries)
        next_td = self._step(tensordict)
        reward = next_td.get("reward", None)
        flags = next_td.keys()
        if (
            reward is None
            or reward.shape != reward_shape
            or any(k not in flags for k in _DONE_KEYS)
        ):
            next_td = self._step_proc_data(next_td)  # what TorchRL's step does to it
        tensordict.set("next", next_td)
        root = {k: v for k, v in entries.items() if k not in excluded}
        for key in from_next:
            value = next_td.get(key, None)  # step_mdp lets a spec'd key be absent
            if value is not None:
                root[key] = value
        root_td = TensorDict._new_unsafe(root, batch_size=self.batch_size, device=self.device)
        return tensordict, self.maybe_reset(root_td)

    def _lean_step_plan(
        self, tensordict: TensorDictBase
    ) -> tuple[frozenset, tuple, torch.Size] | None:
        """What :meth:`_step_and_maybe_reset`'s own path needs (the root keys left out, the
        keys taken from ``"next"``, the reward's shape), or None where TorchRL's path must
        run."""
        if (
            type(tensordict) is not TensorDict
            or tensordict.batch_size != self.batch_size
            or tensordict.device != self.device
            or self.run_type_checks
            or self._post_step_mdp_hooks is not None
            or self.__dict__.get("_torchrl_native_autoreset", False)
            or "_step" in tensordict.keys()  # noqa: SIM118
            # a nested entry (a preset "next" too) or a non-tensor one; after the type check,
            # so a TensorDict's own dict of entries
            or any(not isinstance(v, torch.Tensor) for v in tensordict._tensordict.values())
        ):
            return None
        mdp = self._step_mdp  # TorchRL's cached _StepMDP: cleared when the specs change
        cached = self.__dict__.get("_lean_plan")
        if cached is not None and cached[0] is mdp:
            return cached[1]
        plan = None
        trees = (mdp.exclude_from_root, mdp.keys_from_next)
        if (
            mdp.keep_other
            and list(self.reward_keys) == ["reward"]
            and all(isinstance(k, str) and v is None for tree in trees for k, v in tree.items())
        ):
            reward_shape = self.full_reward_spec["reward"].shape
            plan = (frozenset(mdp.exclude_from_root), tuple(mdp.keys_from_next), reward_shape)
        self.__dict__["_lean_plan"] = (mdp, plan)
        return plan

    def maybe_reset(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Reset the envs that are done in ``tensordict`` (a :func:`step_mdp` output), as
        ``EnvBase.maybe_reset`` does, with the same result bit for bit (tested).

        TorchRL's partial reset reads ``"done"``, resets the env (:meth:`_reset` with the
        ``"_reset"`` mask), checks the fresh done flags and merges the reset's output into
        ``tensordict`` entry by entry with ``torch.where`` (an entry the reset does not
        write, such as the policy's ``"action"``, becomes 0 in the reset rows), through a
        chain of generic calls around those ops. Here the same fresh state
        (:meth:`_fresh`, the same draws) is merged with the same ``torch.where`` per entry
        into a new tensordict; the input's tensors are not written (a collector still holds
        them as the step's ``"next"``). A tensordict with nested entries takes TorchRL's
        path, as does this env inside a ``TransformedEnv`` (whose transforms reset too).

        Off the CPU the done flags are not read on the host (``EnvBase.any_done`` is a
        host sync per step): the fresh state is drawn and merged at every step, a no-op
        merge where no env is done. The numbers are those of the host-checked path at the
        steps with a done env, but the generator then advances at every step, so a CUDA
        run draws another (equally distributed) stream than TorchRL's reset would.
        Randomised airframes still read their redrawn values on the host.
        """
        done = tensordict.get("done", None)
        if done is None:
            return tensordict
        if self._host_done_check and not bool(done.any()):
            return tensordict
        entries = [(k, v) for k, v in tensordict.items() if isinstance(v, torch.Tensor)]
        if len(entries) != len(tensordict.keys()):
            return super().maybe_reset(tensordict)
        n = self.num_envs
        reset = done.reshape(n)
        fresh = self._fresh(reset)
        keep = ~reset
        shaped: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}  # by an entry's ndim

        def masks(ndim: int) -> tuple[torch.Tensor, torch.Tensor]:
            if ndim not in shaped:
                shape = (n,) + (1,) * (ndim - 1)
                shaped[ndim] = keep.reshape(shape), reset.reshape(shape)
            return shaped[ndim]

        out: dict[Any, Any] = {}
        for key, value in entries:
            new = fresh.get(key, None)
            if key in _DONE_KEYS and new is not None:
                # the merge is all False: a set flag means done, so its row resets to the
                # fresh False, and a row that goes on has none set (done = term | trunc)
                out[key] = new
                continue
            kept, reset_rows = masks(value.ndim)
            # TensorDict.where(~reset, other=fresh, pad=0): the op TorchRL merges with
            out[key] = (
                value.masked_fill(reset_rows, 0) if new is None else torch.where(kept, value, new)
            )
        for key, new in fresh.items():
            if key not in out:  # only in the reset's output: there in the reset rows only
                out[key] = new.masked_fill(masks(new.ndim)[0], 0)
        return TensorDict._new_unsafe(
            out, batch_size=tensordict.batch_size, device=tensordict.device
        )

    def _observe(
        self,
        out: dict[str, torch.Tensor],
        attitude: torch.Tensor,
        rates: torch.Tensor,
        desired: torch.Tensor,
    ) -> None:
        """Write the reset's observation entries into ``out``, which holds the models'
        fresh state."""
        hover = None
        if self.observe_action:  # the observed command of a fresh episode: hover
            hover = (self.total_lift / 4.0).unsqueeze(-1).expand(self.num_envs, 4)
        out.update(self._sense(attitude, rates, desired, out, hover))
        out[keys.ATTITUDE] = attitude
        out[keys.RATES] = rates
        if self.carries_target:
            out[keys.DESIRED_ATTITUDE] = desired
        if self.info_keys:
            out[keys.ARM_LENGTH] = self.arm_length.unsqueeze(-1)

    def target(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The desired attitude ``(N, 3)`` (rad) of the envs' episodes: the tensordict's
        ``"desired_attitude"``; an env that does not carry it (``info_keys=False`` with a
        fixed target) takes its fixed target where the tensordict holds none.

        Raises:
            KeyError: an env that carries the target, stepped with a tensordict without it.
        """
        desired = tensordict.get(keys.DESIRED_ATTITUDE, None)
        if desired is not None:
            return desired
        if self.carries_target:
            raise KeyError(
                f"the tensordict holds no {keys.DESIRED_ATTITUDE!r}: step the tensordict "
                "that reset() returned (this env draws a target per episode or keeps "
                "info_keys on)"
            )
        return self.desired_attitude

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
        if not isinstance(transform, StabilityAugmentationTransform):
            raise TypeError(
                f"fuse_sas needs a StabilityAugmentationTransform, got {type(transform).__name__}"
            )
        if self._sas_gains is not None:
            raise RuntimeError("this env already applies a fused SAS law")
        self.action_spec = transform.transform_action_spec(self.action_spec.clone())
        self._sas_gains = transform.gains
        self._sas_lift = transform.given_total_lift

    @property
    def fused_sas(self) -> PDGains | None:
        """The gains of the SAS law applied inside the step (:meth:`fuse_sas`), or None."""
        return self._sas_gains

    @property
    def fused_sas_lift(self) -> float | torch.Tensor | None:
        """Total lift (N) the fused SAS law's hover term uses: the transform's explicit
        ``total_lift``, else this env's per-env lift ``(N,)``; None without a fused law."""
        if self._sas_gains is None:
            return None
        return self.total_lift if self._sas_lift is None else self._sas_lift

    def fuse_reward_sum(self, transform: RewardSum) -> None:
        """Sum each episode's reward inside this env's step and reset, as
        ``TransformedEnv(env, transform)`` with TorchRL's :class:`RewardSum` would.

        The step writes ``episode_reward = episode_reward + reward`` (the input's running
        sum, 0.0 where it holds none) and a reset starts it at 0, in the reward's dtype:
        RewardSum's numbers bit for bit (tested), on the env's own reward, as a RewardSum
        placed before any transform that rescales the reward sees it. The entry joins the
        observation and state specs as RewardSum adds it. What goes is the transform's
        per-step dispatch, and with it, when no other transform is left, the
        ``TransformedEnv`` around the env (:func:`quadrl.envs.factory.collection_env`).

        Args:
            transform: the RewardSum to absorb: one reward key, ``"reward"``.
        """
        if not isinstance(transform, RewardSum):
            raise TypeError(f"fuse_reward_sum needs a RewardSum, got {type(transform).__name__}")
        if [unravel_key(k) for k in transform.in_keys] != ["reward"]:
            raise ValueError(
                f"fuse_reward_sum sums this env's 'reward' only, got in_keys {transform.in_keys}"
            )
        if self._return_key is not None:
            raise RuntimeError("this env already sums its episode rewards")
        (out_key,) = (unravel_key(k) for k in transform.out_keys)
        if not isinstance(out_key, str) or out_key in self.observation_spec.keys():  # noqa: SIM118
            raise ValueError(f"fuse_reward_sum cannot write {out_key!r} in this env")
        spec = self.full_reward_spec["reward"].clone()
        observation, state = self.observation_spec.clone(), self.full_state_spec.clone()
        observation[out_key], state[out_key] = spec, spec.clone()
        self.observation_spec, self.state_spec = observation, state
        self._return_key = out_key

    @property
    def fused_return_key(self) -> str | None:
        """The entry holding the episode's reward sum (:meth:`fuse_reward_sum`), or None."""
        return self._return_key

    @property
    def per_env_params(self) -> dict[str, torch.Tensor]:
        """Every per-env value, airframe (``QuadrotorParams.physical_fields``) and non-ideal
        models (``NonidealParams.fields``) alike: ``(N,)`` float64 each, the live tensors
        (redrawn at resets by the randomisation; read, do not write: use
        :meth:`load_state_dict`)."""
        return self._param_tensors

    @property
    def plain(self) -> bool:
        """True when the step is the paper's model: no non-ideal model, observed action,
        privileged input, action-rate or hover penalty, so every model hook is skipped."""
        return self._plain

    # ------------------------------------------------------------------ state
    def state_dict(self, *args: Any, **kwargs: Any) -> dict[str, Any]:  # type: ignore[override]
        """What this env object carries between steps, for an exact resume.

        The env is stateless in TorchRL's sense: the rollout state (attitude, rates, step
        counts and the non-ideal models' rotor speeds, delay line, sensor bias and
        disturbance torque) lives in the tensordict the caller steps (a collector's
        carrier). What the object itself changes is its generator (every random draw) and
        the per-env parameter values redrawn at resets (airframe and non-ideal settings);
        everything else derives from those and the constructor's arguments.

        Returns:
            ``{"params": {field: (N,) float64}, "generator": uint8 CPU tensor}`` (copies).
        """
        return {
            "params": {k: v.clone() for k, v in self._param_tensors.items()},
            "generator": self._generator.get_state(),
        }

    def load_state_dict(  # type: ignore[override]
        self, state_dict: Mapping[str, Any], *args: Any, **kwargs: Any
    ) -> None:
        """Restore :meth:`state_dict`'s output (from an env built with the same arguments);
        the derived coefficients and model tensors are recomputed from it. An empty mapping
        (what TorchRL's ``Collector.state_dict`` holds for an untransformed env) restores
        nothing, as ``nn.Module.load_state_dict`` would for a module without state.

        Raises:
            ValueError: a missing or unexpected parameter, or one of another shape (naming it).
        """
        if not state_dict:
            return
        params = state_dict["params"]
        missing = sorted(set(self._param_tensors) - set(params))
        extra = sorted(set(params) - set(self._param_tensors))
        if missing or extra:
            raise ValueError(f"env state: parameters missing {missing}, unexpected {extra}")
        for name, value in params.items():
            if tuple(value.shape) != (self.num_envs,):
                raise ValueError(
                    f"env state: params.{name} has shape {tuple(value.shape)}, "
                    f"expected ({self.num_envs},) (num_envs)"
                )
        generator = state_dict["generator"].cpu()  # a generator's state is a CPU tensor
        for name, value in params.items():
            self._param_tensors[name] = value.to(self.device, torch.float64).clone()
        self._refresh_coefficients()
        self._generator.set_state(generator)

    # ------------------------------------------------------------------ models
    def _redraw(self, mask: torch.Tensor | None) -> None:
        """New per-env values of the randomised fields for the envs in ``mask`` (all if
        None); the other envs keep theirs."""
        for name, r in self.randomize.items():
            value = draw(name, r, self.num_envs, self._generator, self.device)
            cur = self._param_tensors[name]
            self._param_tensors[name] = value if mask is None else torch.where(mask, value, cur)
        self._refresh_coefficients()

    def _sense(
        self,
        attitude: torch.Tensor,
        rates: torch.Tensor,
        desired: torch.Tensor,
        state: Mapping[str, torch.Tensor],
        command: torch.Tensor | None,
    ) -> dict[str, torch.Tensor]:
        """Observation (and measured state, privileged vector) of the true state, with the
        sensor models of ``state`` (a tensordict or dict holding their keys) and the
        commanded throttle ``command`` ``(N, 4)`` (read only with ``observe_action``)."""
        out: dict[str, torch.Tensor] = {}
        if self.models.sensed:
            m_att, m_rates = self.models.measure(attitude, rates, state, self._generator)
            out[keys.MEASURED_ATTITUDE], out[keys.MEASURED_RATES] = m_att, m_rates
        else:
            m_att, m_rates = attitude, rates
        obs = torch.cat((m_att - desired, m_rates), dim=-1).mul_(self._obs_scale)
        if self.observe_action:
            assert command is not None
            obs = torch.cat((obs, 2.0 * command - 1.0), dim=-1)
        out[keys.OBSERVATION] = obs
        if self.privileged:
            out[keys.PRIVILEGED] = self._privileged_vector(attitude - desired, rates, state)
        return out

    def privileged_layout(self) -> list[str]:
        """Names of the entries of ``"privileged"``, in order: every physical field as
        ``value / Table-2 value - 1``; rotor time constants and the delay over
        :data:`PRIVILEGED_REFERENCE`; the episode's disturbance torque over the control
        authority (3); the sensor bias (6) and the true error and rates (6) scaled like the
        observation; the rotor speeds (4, the hover speed without lag)."""
        axes = ("x", "y", "z")
        return [
            *QuadrotorParams.physical_fields(),
            *PRIVILEGED_REFERENCE,
            *(f"disturbance_{a}" for a in axes),
            *(f"bias_{k}" for k in ("roll", "pitch", "yaw", "p", "q", "r")),
            *(f"true_{k}" for k in ("e_roll", "e_pitch", "e_yaw", "p", "q", "r")),
            *(f"rotor_speed_{i}" for i in range(1, 5)),
        ]

    def _privileged_parameters(self) -> torch.Tensor:
        nominal = QuadrotorParams()
        cols = []
        for name in QuadrotorParams.physical_fields():
            cols.append(self._param_tensors[name] / float(getattr(nominal, name)) - 1.0)
        for name, ref in PRIVILEGED_REFERENCE.items():
            cols.append(self._param_tensors[name] / ref)
        return torch.stack(cols, dim=-1).to(self.state_dtype)

    def _privileged_vector(
        self, error: torch.Tensor, rates: torch.Tensor, state: Mapping[str, torch.Tensor]
    ) -> torch.Tensor:
        n = self.num_envs
        zeros3 = error.new_zeros(n, 3)
        torque = state.get(keys.DISTURBANCE_TORQUE, None)
        dist = zeros3 if torque is None else torque / self.models.authority
        bias = state.get(keys.SENSOR_BIAS, None)
        bias = error.new_zeros(n, 6) if bias is None else bias * self._obs_scale
        speed = state.get(keys.ROTOR_SPEED, None)
        if speed is None:
            speed = (self.total_lift / 4.0).sqrt().unsqueeze(-1).expand(n, 4)
        true = torch.cat((error, rates), -1) * self._obs_scale
        return torch.cat((self._privileged_params, dist, bias, true, speed), dim=-1)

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
            # the measured state where a sensor model is on, as the transform path reads it
            attitude, rates = keys.measured_state(tensordict)
            error = attitude - self.target(tensordict)
            lift = self.total_lift if self._sas_lift is None else self._sas_lift
            action = sas_throttle(error, rates, action, self._sas_gains, lift)
            return self.advance(tensordict, action, saturated=True)
        return self.advance(tensordict, action)

    def advance(
        self, tensordict: TensorDictBase, action: torch.Tensor, saturated: bool = False
    ) -> TensorDictBase:
        """One control step from the state in ``tensordict`` under the throttle ``action``
        ``(N, 4)``: the output of :meth:`_step` (checked, saturated, integrated, rewarded).
        ``saturated``: ``action`` is already clipped to [0, 1] (the fused SAS law clips it,
        Eq. 14), so the saturation is skipped (clipping twice gives the same numbers)."""
        if self.validate_actions:
            if action.shape != (self.num_envs, 4) or not action.is_floating_point():
                self._check_action(action)
            total = action.sum()  # one reduction: NaN and inf survive a sum
            if self.device.type == "cpu":
                # the float and math.isfinite: a third of torch.isfinite's ops on a scalar
                if not math.isfinite(float(total)):
                    self._check_action(action)  # the slow path names the bad envs
            else:  # no host sync per step on CUDA: flagged here, raised by check_actions()
                finite = torch.isfinite(total)
                self._nonfinite = ~finite if self._nonfinite is None else self._nonfinite | ~finite
        command = action if saturated else action.clamp(0.0, 1.0)  # actuator saturation
        if command.dtype != self.state_dtype:  # the env computes in its own (the specs') dtype
            command = command.to(self.state_dtype)
        throttle, model_state = command, dict[Any, Any]()
        if self.models.actuated:
            throttle, model_state = self.models.actuate(tensordict, command)
        external = None
        if self.models.disturbed:
            external = self.models.external_acceleration(tensordict, self._generator)
        p = self.params
        if self._transition is None:
            self._transition = compiled_transition() if self.compile_step else transition
        desired = self.target(tensordict)
        attitude, rates, error, reward, step_count, terminated, truncated, obs = self._transition(
            tensordict.get(keys.ATTITUDE),
            tensordict.get(keys.RATES),
            throttle,
            desired,
            tensordict.get(keys.STEP_COUNT),
            self.coefficients,
            external,
            self._obs_scale if self._plain else None,
            dt=p.dt,
            rate_limit=p.rate_limit,
            integrator=p.integrator,
            substeps=p.substeps,
            alpha=self.alpha,
            beta=self.beta,
            angle_limit=p.angle_limit,
            max_steps=self.max_steps,
        )
        if self.action_rate_penalty > 0:
            change = (command - tensordict.get(keys.COMMANDED_ACTION)).abs().sum(-1, keepdim=True)
            reward.sub_(change, alpha=self.action_rate_penalty)
            model_state[keys.COMMANDED_ACTION] = command
        if self.hover_penalty > 0:
            offset = command.mean(-1, keepdim=True) - self.hover_throttle
            reward.sub_(offset.abs(), alpha=self.hover_penalty)
        # on CPU one reduction is cheaper than the penalty's four ops; on CUDA avoid the sync
        if self.device.type != "cpu" or bool(terminated.any()):
            reward = reward - terminated * self._penalty(step_count)
        if obs is not None:  # the paper's model: the observation came with the transition
            out: dict[Any, Any] = {keys.OBSERVATION: obs}
        else:
            for key in (keys.DISTURBANCE_TORQUE, keys.SENSOR_BIAS):  # constant per episode
                value = tensordict.get(key, None)
                if value is not None:
                    model_state[key] = value
            out = self._sense(attitude, rates, desired, model_state, command)
        out.update(model_state)
        out[keys.ATTITUDE] = attitude
        out[keys.RATES] = rates
        if self.carries_target:
            out[keys.DESIRED_ATTITUDE] = desired
        if self.info_keys:
            out[keys.ARM_LENGTH] = tensordict.get(keys.ARM_LENGTH)  # changes only at reset
            out[keys.APPLIED_ACTION] = throttle
        out[keys.STEP_COUNT] = step_count
        out["reward"] = reward
        if self._return_key is not None:  # RewardSum's step: the sum so far plus the reward
            prev = tensordict.get(self._return_key, None)
            out[self._return_key] = reward + 0.0 if prev is None else prev + reward
        out["done"] = terminated | truncated
        out["terminated"] = terminated
        out["truncated"] = truncated
        return TensorDict._new_unsafe(out, batch_size=self.batch_size, device=self.device)

    def _penalty(self, step_count: torch.Tensor) -> torch.Tensor | float:
        if self.termination_penalty is not None:
            return self.termination_penalty
        return automatic_penalty(
            self.worst_step_reward, self.max_steps, step_count, self.state_dtype
        )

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


def _check_seed(seed: Any) -> None:
    """None or an int that ``torch.Generator.manual_seed`` takes (a float would be truncated,
    a larger int overflows inside torch)."""
    if seed is None:
        return
    ok = isinstance(seed, numbers.Integral) and not isinstance(seed, bool)
    bounds.require(
        ok and -(2**63) <= int(seed) < 2**64, "seed", seed, "None or an int in [-2**63, 2**64)"
    )


def transition(
    attitude: torch.Tensor,
    rates: torch.Tensor,
    throttle: torch.Tensor,
    desired: torch.Tensor,
    step_count: torch.Tensor,
    coefficients: DynamicsCoefficients,
    external: torch.Tensor | None,
    obs_scale: torch.Tensor | None,
    *,
    dt: float,
    rate_limit: float,
    integrator: str,
    substeps: int,
    alpha: float,
    beta: float,
    angle_limit: float,
    max_steps: int,
) -> tuple[Any, ...]:
    """The arithmetic of one env step, as a pure function of tensors (what
    ``compile_step`` compiles): Eq. (4) under the applied ``throttle``, the attitude error,
    the Eq. (18) reward ``-alpha |e| - beta |rates|^2`` (before the termination penalty and
    the action-rate term), the step count, termination (any angle outside
    ``+-angle_limit``) and truncation (``max_steps``).

    Args:
        attitude, rates, desired: ``(N, 3)`` rad, rad/s, rad. throttle: ``(N, 4)``
            applied throttle in [0, 1]. step_count: ``(N, 1)`` int64 steps taken.
        coefficients: the folded airframe (Eq. 3). external: ``(N, 3)`` rad/s^2 or None.
        obs_scale: ``(6,)`` observation scale, or None to leave the observation out
            (a sensor model builds it instead).

    Returns:
        ``(attitude, rates, error, reward, step_count, terminated, truncated, obs)``:
        ``(N, 3)``, ``(N, 3)``, ``(N, 3)``, ``(N, 1)``, ``(N, 1)`` int64, ``(N, 1)`` bool,
        ``(N, 1)`` bool and ``(N, 6)`` (None without ``obs_scale``).
    """
    attitude, rates = integrate(
        attitude, rates, throttle, coefficients, dt, rate_limit, integrator, substeps, external
    )
    error = attitude - desired
    reward = rates.square().sum(-1, keepdim=True).mul_(-beta)
    reward.sub_(error.norm(dim=-1, keepdim=True), alpha=alpha)  # Eq. 18
    step_count = step_count + 1
    terminated = attitude.abs().amax(-1, keepdim=True) > angle_limit
    truncated = step_count >= max_steps
    obs = None
    if obs_scale is not None:
        obs = torch.cat((error, rates), dim=-1).mul_(obs_scale)
    return attitude, rates, error, reward, step_count, terminated, truncated, obs


@functools.cache
def compiled_transition() -> Any:
    """:func:`transition` through ``torch.compile``, one wrapper per process (its compiled
    graphs, one per shape, dtype and device, are shared by every env)."""
    return torch.compile(transition)
