"""Stable-Baselines3's PPO on quadrl's Gymnasium vector env, used only as a reference point
by ``benchmarks/train.py`` (``stable-baselines3`` is in the ``dev`` extra).

The env is :class:`quadrl.gym.AttitudeVectorEnv` (the training env itself, one batched
torch step per call) with ``SAME_STEP`` autoreset, through :func:`quadrl.gym.sb3.sb3_vec_env`.
SB3 samples an unbounded Gaussian and clips it to the action space, so the space is
rescaled to ``[-1, 1]^4`` (``throttle = 0.5 + 0.5 a``, on the whole batch at once), the
same parameterisation as quadrl's actor (mean ``0.5 + 0.5 net(obs)``, std
``0.5 exp(log_std)`` in throttle units). Truncations carry ``TimeLimit.truncated`` and
``terminal_observation`` so that SB3 bootstraps through them, as quadrl's GAE does.
Hyperparameters come from the quadrl run's ``TrainConfig`` (2 x 64 tanh nets, orthogonal
init, n_steps = frames_per_batch / num_envs, batch_size = frames_per_batch /
num_minibatches, linear learning-rate decay).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from quadrl.config import TrainConfig
from quadrl.gym.sb3 import sb3_vec_env
from quadrl.training.threads import apply_threads


class _IterationCallback(BaseCallback):
    """Calls ``fn(stats, policy)`` at the start of every rollout after the first, i.e.
    after each update; a True return stops ``learn`` at the next env step."""

    def __init__(self, fn: Callable[[dict[str, float], Any], bool], frames_per_batch: int):
        super().__init__()
        self.fn, self.fpb = fn, frames_per_batch
        self.iteration, self.stop, self.start = 0, False, time.perf_counter()

    def _on_rollout_start(self) -> None:
        if self.num_timesteps == 0:
            return
        self.iteration += 1
        stats = {
            "iteration": self.iteration,
            "frames": self.num_timesteps,
            "fps": self.num_timesteps / (time.perf_counter() - self.start),
        }
        self.stop = bool(self.fn(stats, self.model.policy))

    def _on_step(self) -> bool:
        return not self.stop


def mean_throttle(policy, obs: torch.Tensor) -> torch.Tensor:
    """Deterministic throttle of an SB3 policy, ``(*B, 4)``."""
    with torch.no_grad():
        action = policy._predict(obs, deterministic=True).clamp(-1.0, 1.0)
    return 0.5 + 0.5 * action


def train(
    cfg: TrainConfig, callback: Callable[[dict[str, float], Any], bool] | None = None
) -> dict[str, float]:
    """Train SB3's PPO on ``cfg``'s task and hyperparameters; ``callback(stats, policy)``
    after every update, True stops. Returns frames and wall time."""
    if cfg.sas.enabled or cfg.algo.loss != "clip":
        raise ValueError("the SB3 peer implements only plain PPO without SAS")
    apply_threads(cfg.torch_threads)  # 0 = auto, as in quadrl
    a, fpb = cfg.algo, cfg.collector.frames_per_batch
    lr = cfg.optim.lr
    model = PPO(
        "MlpPolicy",
        sb3_vec_env(cfg.env.num_envs, env_cfg=cfg.env),  # the run's env, no SAS
        learning_rate=(lambda progress: lr * progress) if cfg.optim.anneal_lr else lr,
        n_steps=fpb // cfg.env.num_envs,
        batch_size=fpb // a.num_minibatches,
        n_epochs=a.num_epochs,
        gamma=a.gamma,
        gae_lambda=a.lmbda,
        clip_range=a.clip_epsilon,
        ent_coef=a.entropy_coeff,
        vf_coef=a.critic_coeff,
        # null = no clipping (regime=disc), as in quadrl's loop
        max_grad_norm=math.inf if cfg.optim.max_grad_norm is None else cfg.optim.max_grad_norm,
        normalize_advantage=a.normalize_advantage,
        policy_kwargs={
            "net_arch": {"pi": [cfg.model.hidden] * 2, "vf": [cfg.model.hidden] * 2},
            "activation_fn": torch.nn.Tanh,
            "log_std_init": math.log(cfg.model.init_std),
            "optimizer_kwargs": {"eps": cfg.optim.eps},
        },
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    cb = _IterationCallback(callback or (lambda s, p: False), fpb)
    start = time.perf_counter()
    model.learn(total_timesteps=cfg.collector.total_frames, callback=cb)
    return {"frames": model.num_timesteps, "wall_s": time.perf_counter() - start}
