"""Stable-Baselines3 ``VecEnv`` over a Gymnasium vector env (needs ``stable-baselines3``).

SB3 has its own vector-env API (list-of-dict infos, ``terminal_observation``,
``TimeLimit.truncated``); this adapter maps a Gymnasium ``VectorEnv`` in ``SAME_STEP``
autoreset mode onto it, touching only the envs that ended in a step.
:func:`sb3_vec_env` builds the usual stack in one call.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from gymnasium.wrappers.vector import TransformAction
from stable_baselines3.common.vec_env import VecEnv

from quadrl.gym.vector import AttitudeVectorEnv


class SB3VecEnv(VecEnv):
    """SB3 view of ``env`` (a Gymnasium ``VectorEnv`` with ``SAME_STEP`` autoreset).

    ``seed(s)`` (what ``PPO(seed=s)`` calls) seeds the next reset with ``s``: the batch has
    one generator, so the per-env seeds SB3 derives from it are not used.
    """

    def __init__(self, env: VectorEnv) -> None:
        mode = env.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                f"SB3VecEnv needs a vector env with autoreset_mode=SameStep, got {mode!r}"
            )
        self.env = env
        self.num_envs, self.render_mode = env.num_envs, None  # read by VecEnv.__init__
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        obs, _ = self.env.reset(seed=self._seeds[0])
        self._reset_seeds()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):  # only the envs that ended: SB3's list-of-dicts API
            infos[i] = {
                "terminal_observation": info["final_obs"][i],
                "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
            }
        return obs, reward, done, infos

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any):
        return [getattr(self.env, method_name)(*args, **kwargs)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)


def sb3_vec_env(num_envs: int = 1024, symmetric: bool = True, **kwargs: Any) -> SB3VecEnv:
    """:class:`~quadrl.gym.vector.AttitudeVectorEnv` (``SAME_STEP``) as an SB3 ``VecEnv``.

    Args:
        num_envs: batch size.
        symmetric: rescale the action space to ``[-1, 1]^4`` (:func:`symmetric_actions`),
            which SB3's Gaussian policies expect (it clips samples to the space): without SAS
            ``throttle = 0.5 + 0.5 a``.
        **kwargs: :class:`~quadrl.gym.vector.AttitudeVectorEnv` arguments (``sas``, any
            ``EnvConfig`` key, ``env_cfg``...).
    """
    env: VectorEnv = AttitudeVectorEnv(num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    if symmetric:
        env = symmetric_actions(env)
    return SB3VecEnv(env)


def symmetric_actions(env: VectorEnv) -> VectorEnv:
    """``env`` with its Box action space mapped affinely onto ``[-1, 1]``, on the whole batch
    at once (Gymnasium's vector ``RescaleAction`` loops over the envs in Python)."""
    single = env.single_action_space
    assert isinstance(single, spaces.Box)
    low, high = single.low, single.high
    shape = single.shape

    def to_env(action: np.ndarray) -> np.ndarray:
        return low + (np.asarray(action, np.float32) + 1.0) * (0.5 * (high - low))

    new_single = spaces.Box(-1.0, 1.0, shape, np.float32)
    return TransformAction(
        env, to_env, batch_space(new_single, env.num_envs), single_action_space=new_single
    )
