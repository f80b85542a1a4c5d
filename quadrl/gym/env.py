"""A single ``gymnasium.Env`` quadrotor (the vector env with one member, no autoreset).

Observations, actions and conventions: ``docs/spec.md``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import Env
from gymnasium.vector import AutoresetMode

from quadrl.config import EnvConfig, SasConfig
from quadrl.gym.vector import AttitudeVectorEnv


class AttitudeEnv(Env[np.ndarray, np.ndarray]):
    """One quadrotor: observation ``(6,)``, action ``(4,)``, float rewards (Eq. 18).

    Same semantics as :class:`~quadrl.gym.vector.AttitudeVectorEnv` with ``num_envs=1``
    (its arguments, less ``num_envs`` and ``autoreset_mode``). The episode ends by
    termination (an angle leaves the envelope) or truncation after ``episode_length_s``,
    both inside the env: do not add a ``TimeLimit``. ``info`` holds the raw physical state
    (``attitude``, ``rates``, ``desired_attitude`` in rad and rad/s, ``applied_action``).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        *,
        sas: str | SasConfig | dict[str, Any] | None = None,
        device: str | torch.device = "cpu",
        env_cfg: EnvConfig | None = None,
        **env_keys: Any,
    ) -> None:
        if "num_envs" in env_keys:
            raise ValueError(
                "AttitudeEnv is one env; use gymnasium.make_vec or AttitudeVectorEnv for "
                f"num_envs={env_keys['num_envs']!r}"
            )
        self.vector = AttitudeVectorEnv(
            1,
            sas=sas,
            autoreset_mode=AutoresetMode.DISABLED,
            device=device,
            env_cfg=env_cfg,
            **env_keys,
        )
        self.observation_space = self.vector.single_observation_space
        self.action_space = self.vector.single_action_space

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self.vector.reset(seed=seed, options=options)
        return obs[0], _unbatch(info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float32)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if self.vector.tensordict is not None and self.vector.ended[0]:
            # the vector env's own message would point to its reset_mask option
            raise RuntimeError("the episode has ended (terminated or truncated): call reset()")
        obs, reward, terminated, truncated, info = self.vector.step(a[None])
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), _unbatch(info)

    def close(self) -> None:
        self.vector.close()


def _unbatch(info: dict[str, Any]) -> dict[str, Any]:
    return {k: v[0] for k, v in info.items() if not k.startswith("_")}
