"""The controllers that evaluation compares, each able to build its env and its policy.

- :class:`PDBaseline`: the PD law of Eqs. (16)-(17) alone on the bare env (``controller=pd``
  with a ``sas=`` preset; label ``pd-<preset>``).
- :class:`PIDBaseline`: :class:`~quadrl.controllers.pid.PIDController` on the bare env
  (label ``pid``).
- :class:`PolicyController`: a trained policy (:func:`~quadrl.policies.load_policy`)
  on an env with the SAS it was trained with (label = the trained variant).

All three write throttles (or residuals, for a SAS policy) under ``"action"`` from the same
tensordict, so one rollout function serves them all.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase

from quadrl.config import EnvConfig, SasConfig
from quadrl.controllers.laws import PDGains
from quadrl.controllers.pd import PDController
from quadrl.controllers.pid import DEFAULT_PID_GAINS, PIDController
from quadrl.envs.factory import make_base_env, make_env

if TYPE_CHECKING:
    from quadrl.controllers.pid import PIDGains
    from quadrl.policies import LoadedPolicy


class EvalController(Protocol):
    """What :func:`~quadrl.evaluation.rollout.evaluate` needs from a controller."""

    @property
    def label(self) -> str:
        """Name in tables, files and legends."""
        ...

    def make_env(
        self, env_cfg: EnvConfig, num_envs: int, device: str | torch.device, **kwargs: Any
    ) -> EnvBase: ...

    def make_policy(self, env: EnvBase) -> TensorDictModuleBase: ...


def _base_lift(env: EnvBase) -> torch.Tensor:
    return env.base_env.total_lift if hasattr(env, "base_env") else env.total_lift  # type: ignore[union-attr]


@dataclass
class PDBaseline:
    """The PD law alone (Eqs. 16-17), e.g. Table 3's parameter III.

    Args:
        gains: PD gains.
        preset: name shown in the label (``pd-<preset>``).
    """

    gains: PDGains
    preset: str = "custom"

    @property
    def label(self) -> str:
        return f"pd-{self.preset}"

    @classmethod
    def from_sas(cls, sas: SasConfig) -> PDBaseline:
        if not sas.enabled or sas.k_p is None or sas.k_d is None:
            raise ValueError(
                "controller=pd needs PD gains: choose sas=param_i, param_ii or param_iii"
            )
        gains = PDGains(k_p=tuple(sas.k_p), k_d=tuple(sas.k_d))  # type: ignore[arg-type]
        return cls(gains, sas.name)

    def make_env(
        self, env_cfg: EnvConfig, num_envs: int, device: str | torch.device, **kwargs: Any
    ) -> EnvBase:
        return make_base_env(env_cfg, device, num_envs=num_envs, **kwargs)

    def make_policy(self, env: EnvBase) -> TensorDictModuleBase:
        return PDController(self.gains, total_lift=_base_lift(env))


@dataclass
class PIDBaseline:
    """The PID baseline (``quadrl.controllers.pid``; its default gains where ``gains`` is
    None).

    Args:
        gains: PID gains or None.
        integral_torque_limit: anti-windup bound (throttle units) or None for the default.
    """

    gains: PIDGains | None = None
    integral_torque_limit: float | None = None
    label: str = "pid"

    def make_env(
        self, env_cfg: EnvConfig, num_envs: int, device: str | torch.device, **kwargs: Any
    ) -> EnvBase:
        return make_base_env(env_cfg, device, num_envs=num_envs, **kwargs)

    def make_policy(self, env: EnvBase) -> TensorDictModuleBase:
        extra = {}
        if self.integral_torque_limit is not None:
            extra["integral_torque_limit"] = self.integral_torque_limit
        return PIDController(
            self.gains if self.gains is not None else DEFAULT_PID_GAINS,
            total_lift=_base_lift(env),
            dt=env.params.dt,  # type: ignore[union-attr]
            **extra,
        ).to(env.device)


@dataclass
class PolicyController:
    """A trained (deterministic) policy on an env with the SAS of its training run.

    Args:
        loaded: the loaded checkpoint.
    """

    loaded: LoadedPolicy

    @property
    def label(self) -> str:
        return self.loaded.name

    def make_env(
        self, env_cfg: EnvConfig, num_envs: int, device: str | torch.device, **kwargs: Any
    ) -> EnvBase:
        trained = self.loaded.config.env
        # the policy's inputs are fixed by its training: observation options come from there
        env_cfg = dataclasses.replace(
            env_cfg,
            observe_action=trained.observe_action,
            history=trained.history,
            privileged_critic=False,
        )
        return make_env(
            env_cfg,
            self.loaded.config.sas,
            device,
            num_envs=num_envs,
            track_returns=False,
            normalize=False,  # the loaded policy carries its observation normalisation
            **kwargs,
        )

    def make_policy(self, env: EnvBase) -> TensorDictModuleBase:
        """A copy of the policy on the env's device and in its dtype (the loaded one is left
        as it is)."""
        dtype = getattr(env.base_env if hasattr(env, "base_env") else env, "state_dtype", None)
        return copy.deepcopy(self.loaded.policy).to(device=env.device, dtype=dtype)
