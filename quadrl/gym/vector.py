"""``gymnasium.vector.VectorEnv`` over quadrl's batched torch env: one batched step per call.

Observations, actions and conventions: ``docs/spec.md``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from tensordict import TensorDictBase
from torchrl.envs import CatFrames, TransformedEnv
from torchrl.envs.utils import step_mdp

from quadrl import keys
from quadrl.config import EnvConfig, SasConfig
from quadrl.envs.factory import make_env
from quadrl.gym.config import env_config, sas_config
from quadrl.transforms.normalization import ReturnScaling

INFO_KEYS = (keys.ATTITUDE, keys.RATES, keys.DESIRED_ATTITUDE, keys.APPLIED_ACTION)
"""Raw physical state reported in ``info`` (rad, rad/s, rad, throttle), see docs/spec.md."""


class AttitudeVectorEnv(VectorEnv):
    """``num_envs`` quadrotors stepped as one torch batch, numpy in and out.

    The torch env is :func:`quadrl.envs.factory.make_env` (the training env: the bare
    :class:`~quadrl.envs.QuadrotorAttitudeEnv` plus the SAS transform when enabled), so the
    batch equals a TorchRL rollout of that env for the same seed and actions.

    Observation ``(N, 6)`` float32: ``[(attitude - desired) / angle_limit, rates /
    rate_limit]``. Action ``(N, 4)`` float32: rotor throttles in ``[0, 1]`` without SAS, the
    residual in ``[-residual_limit, residual_limit]`` with SAS (Eq. 14); values outside
    saturate, NaN or inf raise. Rewards (Eq. 18) are float64 like Gymnasium's own vector
    envs. ``info`` holds the raw state (:data:`INFO_KEYS`, each ``(N, k)`` with an all-True
    ``_key`` mask). With ``obs_norm`` or ``reward_scaling`` in ``env_cfg`` (``regime=disc``)
    the observation and reward are the training env's normalised ones instead, by running
    statistics that ``reset(seed=...)`` does not reset: the same seed then gives other
    numbers later in a process, so Gymnasium's ``check_env`` determinism check fails. A
    trained policy from such a run normalises its own input and wants the raw observation:
    leave both keys off (evaluation builds its envs without them).

    Autoreset (``metadata["autoreset_mode"]``):

    - ``NEXT_STEP`` (Gymnasium's default): the step that ends an episode returns its final
      observation; the next step ignores that env's action and returns the reset
      observation with reward 0 and ``terminated = truncated = False``. (The torch batch
      steps as one, so that env takes a step whose result is dropped; its frame history
      and tracked return are kept, but with ``obs_norm`` or ``reward_scaling`` the
      batch's running statistics see that step too.)
    - ``SAME_STEP``: the ending step returns the reset observation; the final one is in
      ``info["final_obs"]`` (a dense ``(N, 6)`` array, valid where ``info["_final_obs"]``)
      and its raw state in ``info["final_info"]``. This is TorchRL's own convention.
    - ``DISABLED``: ended envs stay ended until ``reset(options={"reset_mask": mask})``;
      stepping one raises.

    Reset draws come from the torch env's generator; ``reset(seed=s)`` reseeds it with
    ``s``, so the batch equals ``make_env(..., seed=s)``'s rollout. One seed seeds the whole
    batch (a list of per-env seeds is rejected: the batch has one generator).

    Args:
        num_envs: batch size N.
        sas: ``None``/``"none"``, a Table 3 preset (``"param_iii"``...), a
            :class:`~quadrl.config.SasConfig` or a dict of its keys.
        autoreset_mode: an :class:`~gymnasium.vector.AutoresetMode` or its value string.
        device: torch device of the simulation (outputs are numpy on the host).
        env_cfg: an :class:`~quadrl.config.EnvConfig` to start from (default: its defaults,
            the paper's airframe, as ``env=default``).
        **env_keys: any :class:`~quadrl.config.EnvConfig` key, e.g.
            ``episode_length_s=10.0``, ``params={"arm_length": 0.5}``.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        sas: str | SasConfig | dict[str, Any] | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        device: str | torch.device = "cpu",
        env_cfg: EnvConfig | None = None,
        **env_keys: Any,
    ) -> None:
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"autoreset_mode={autoreset_mode!r} is invalid: expected one of "
                f"{[m.value for m in AutoresetMode]}"
            ) from None
        self.env_cfg = env_config(env_cfg, **{**env_keys, "num_envs": num_envs})
        self.sas_cfg = sas_config(sas)
        self.num_envs = num_envs
        self.autoreset_mode = mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.torch_env: TransformedEnv = make_env(
            self.env_cfg, self.sas_cfg, device, seed=None, track_returns=False
        )
        self.device = self.torch_env.device
        obs_spec = self.torch_env.observation_spec[keys.OBSERVATION]
        self.single_observation_space = spaces.Box(
            -np.inf, np.inf, tuple(obs_spec.shape[1:]), np.float32
        )
        act = self.torch_env.action_spec
        low = act.space.low.reshape(num_envs, -1)[0].cpu().numpy().astype(np.float32)
        high = act.space.high.reshape(num_envs, -1)[0].cpu().numpy().astype(np.float32)
        self.single_action_space = spaces.Box(low, high, dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._td: TensorDictBase | None = None
        self._ended = np.zeros(num_envs, dtype=np.bool_)  # ended on the last step

    @property
    def tensordict(self) -> TensorDictBase | None:
        """The torch env's tensordict after the last :meth:`reset` / :meth:`step` (None
        before the first reset): what was applied (``"applied_action"``) and observed."""
        return self._td

    @property
    def ended(self) -> np.ndarray:
        """``(N,)`` bool: the envs whose episode ended on the last step (a copy)."""
        return self._ended.copy()

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env, or those of ``options["reset_mask"]`` (``(N,)`` bool array)."""
        if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool)):
            raise ValueError(
                f"seed must be one int for the whole batch (it has one generator), got {seed!r}"
            )
        super().reset(seed=seed)
        if seed is not None:
            self.torch_env.set_seed(seed)
        mask = (options or {}).get("reset_mask")
        if mask is None:
            self._td = self.torch_env.reset()
            self._ended[:] = False
        else:
            mask = self._check_mask(mask)
            if self._td is None:
                raise RuntimeError("reset with reset_mask before the first full reset()")
            td = self._td.exclude("next")
            td.set("_reset", torch.from_numpy(mask).to(self.device).unsqueeze(-1))
            self._td = self.torch_env.reset(td)
            self._ended &= ~mask
        return self._obs(self._td), self._info(self._td)

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._td is None:
            raise RuntimeError("call reset() before step()")
        action = np.asarray(actions, dtype=np.float32)
        if action.shape != self.action_space.shape:
            raise ValueError(
                f"actions must have shape {self.action_space.shape}, got {action.shape}"
            )
        td_in = self._td
        act = torch.from_numpy(action).to(self.device)
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._ended.any():
            raise RuntimeError(
                "autoreset_mode=Disabled: envs "
                f"{np.flatnonzero(self._ended)[:10].tolist()} ended; reset them with "
                "reset(options={'reset_mask': mask}) before stepping"
            )
        skip = None
        if mode == AutoresetMode.NEXT_STEP and self._ended.any():
            skip = torch.from_numpy(self._ended).to(self.device)
            act = torch.where(skip.unsqueeze(-1), 0.0, act)  # ignored, but must be valid
            # the batch steps as one, so the ignored envs step too: keep the transforms'
            # per-env state (frame history, tracked return) of their fresh episodes
            kept = [(get, get().clone()) for get in self._per_env_state()]
        td_in.set("action", act)
        info: dict[str, Any]
        if mode == AutoresetMode.DISABLED:
            out = self.torch_env.step(td_in)
            nxt = out.get("next")
            self._td = step_mdp(out, keep_other=True)
            shown = nxt
        elif skip is None:
            out, root = self.torch_env.step_and_maybe_reset(td_in)
            nxt = out.get("next")
            shown, self._td = (root, root) if mode == AutoresetMode.SAME_STEP else (nxt, root)
        else:  # NEXT_STEP with ignored envs: step_and_maybe_reset's three parts, so that
            # an ignored step that ends too (a one-step episode, a start at the envelope's
            # edge) does not reset its env again: that would redraw a randomised airframe
            # under the state of the first reset restored below
            out = self.torch_env.step(td_in)
            nxt = out.get("next")
            root = self.torch_env._step_mdp(out)  # TorchRL's cached step_mdp of this env
            going = ~skip.unsqueeze(-1)
            for key in self.torch_env.done_keys:
                root.set(key, root.get(key) & going)
            root = self.torch_env.maybe_reset(root)
            # envs that ended last step show their reset state
            for get, before in kept:
                get()[skip] = before[skip]
            state = td_in.select(*root.keys())
            self._td = state.where(skip, root)
            shown_keys = (keys.OBSERVATION, *INFO_KEYS)
            shown = state.select(*shown_keys).where(skip, nxt.select(*shown_keys))
        reward = nxt.get("reward").squeeze(-1).to(torch.float64).cpu().numpy()
        terminated = nxt.get("terminated").squeeze(-1).cpu().numpy()
        truncated = nxt.get("truncated").squeeze(-1).cpu().numpy()
        if skip is not None:
            s = self._ended
            reward[s], terminated[s], truncated[s] = 0.0, False, False
        ended = terminated | truncated
        info = self._info(shown)
        if mode == AutoresetMode.SAME_STEP and ended.any():
            info["final_obs"], info["_final_obs"] = self._obs(nxt), ended.copy()
            info["final_info"] = self._info(nxt, ended)
            info["_final_info"] = ended.copy()
        self._ended = ended
        return self._obs(shown), reward, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        self._td = None

    # ------------------------------------------------------------------ helpers
    def _per_env_state(self) -> list[Callable[[], torch.Tensor]]:
        """Getters of the transforms' per-env buffers (first dim N): the frame history of
        ``CatFrames`` and the tracked return of ``ReturnScaling``. The running statistics
        of the observation and return (``obs_norm``, ``reward_scaling``) are shared by the
        batch, not per env."""
        getters: list[Callable[[], torch.Tensor]] = []
        for t in self.torch_env.transform:
            if isinstance(t, CatFrames):
                for k in t.in_keys:
                    name = f"_cat_buffers_{k}"
                    if not isinstance(getattr(t, name), torch.nn.parameter.UninitializedBuffer):
                        getters.append(functools.partial(getattr, t, name))
            elif isinstance(t, ReturnScaling):
                getters.append(functools.partial(getattr, t, "ret"))
        return getters

    def _obs(self, td: TensorDictBase) -> np.ndarray:
        return td.get(keys.OBSERVATION).detach().cpu().numpy().copy()

    def _info(self, td: TensorDictBase, mask: np.ndarray | None = None) -> dict[str, Any]:
        info: dict[str, Any] = {}
        for k in INFO_KEYS:
            info[k] = td.get(k).detach().cpu().numpy().copy()
            info[f"_{k}"] = np.ones(self.num_envs, np.bool_) if mask is None else mask.copy()
        return info

    def _check_mask(self, mask: Any) -> np.ndarray:
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
            raise TypeError(f"options['reset_mask'] must be a numpy bool array, got {mask!r}")
        if mask.shape != (self.num_envs,):
            raise ValueError(
                f"options['reset_mask'] must have shape ({self.num_envs},), got {mask.shape}"
            )
        if not mask.any():
            raise ValueError("options['reset_mask'] must select at least one env")
        return mask
