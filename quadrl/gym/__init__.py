"""Gymnasium interface: a batched :class:`AttitudeVectorEnv` and a single :class:`AttitudeEnv`.

Importing this module registers both under :data:`ENV_ID`::

    import gymnasium as gym
    import quadrl.gym  # noqa: F401  (registers quadrl/Attitude-v0)

    env = gym.make("quadrl/Attitude-v0", sas="param_iii")
    envs = gym.make_vec("quadrl/Attitude-v0", num_envs=1024, episode_length_s=5.0)

(``gym.make("quadrl.gym:quadrl/Attitude-v0")`` imports it for you.) Every
:class:`~quadrl.config.EnvConfig` key is a keyword argument. Conventions: ``docs/spec.md``.
"""

from __future__ import annotations

import gymnasium

from quadrl.gym.config import env_config, sas_config
from quadrl.gym.env import AttitudeEnv
from quadrl.gym.vector import INFO_KEYS, AttitudeVectorEnv

ENV_ID = "quadrl/Attitude-v0"

if ENV_ID not in gymnasium.registry:
    # no max_episode_steps: the env truncates itself after episode_length_s
    gymnasium.register(
        id=ENV_ID,
        entry_point="quadrl.gym.env:AttitudeEnv",
        vector_entry_point="quadrl.gym.vector:AttitudeVectorEnv",
    )

__all__ = ["ENV_ID", "INFO_KEYS", "AttitudeEnv", "AttitudeVectorEnv", "env_config", "sas_config"]
