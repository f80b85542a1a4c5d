"""Stable-Baselines3 PPO on quadrl's Gymnasium vector env, trained to the benchmark threshold.

    python examples/sb3_ppo.py                       # about 1-2 min on 2 cores
    python examples/sb3_ppo.py --seed 1 --max-frames 3000000 --save ppo_quadrl.zip

The env is quadrl's Gymnasium vector env (``quadrl/Attitude-v0``): 1024 quadrotors in one
torch batch, ``SAME_STEP`` autoreset (what SB3 expects), actions rescaled to [-1, 1]
(SB3 clips its Gaussian samples to the action space), through
``quadrl.gym.sb3.sb3_vec_env``. Hyperparameters are the
benchmark's tuned SB3 set (``docs/benchmarks.md``). Training stops when the deterministic
policy passes the threshold of ``benchmarks/threshold.py`` (tracking test steady-state MAE
< 1 deg on every axis and all 20 seeded random starts settled), checked every
``--every`` updates; the threshold is imported from there, not restated.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from quadrl.config import register_configs
from quadrl.gym.sb3 import sb3_vec_env

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo root: benchmarks/
from benchmarks.runs import compose_cfg  # noqa: E402
from benchmarks.threshold import Evaluator, base_pass, describe  # noqa: E402

NUM_ENVS, N_STEPS = 1024, 16  # 16 384 frames per update
LR, SCHEDULE = 1e-3, 6_000_000  # linear decay over the benchmark's schedule


class ThresholdStop(BaseCallback):
    """Evaluates the deterministic policy every ``every`` updates; stops when it passes."""

    def __init__(self, every: int, max_frames: int) -> None:
        super().__init__()
        self.every, self.max_frames, self.updates = every, max_frames, 0
        register_configs()
        self.evaluate = Evaluator(compose_cfg(["algo=ppo"])[0])  # the default airframe
        self.result: dict[str, Any] | None = None
        self.passed, self.eval_s = False, 0.0

    def _on_rollout_start(self) -> None:
        if self.num_timesteps == 0:
            return
        self.updates += 1
        if self.updates % self.every and self.num_timesteps < self.max_frames:
            return
        t = time.perf_counter()
        self.result = self.evaluate(self._policy())
        self.eval_s += time.perf_counter() - t
        self.passed = base_pass(self.result)
        print(f"{self.num_timesteps / 1e6:5.2f} M frames: {describe(self.result)}", flush=True)

    def _on_step(self) -> bool:
        return not self.passed and self.num_timesteps < self.max_frames

    def _policy(self):
        from tensordict.nn import TensorDictModule

        policy = self.model.policy

        def throttle(obs: torch.Tensor) -> torch.Tensor:
            with torch.no_grad():  # the Gaussian's mean, mapped back from [-1, 1]
                return 0.5 + 0.5 * policy._predict(obs, deterministic=True).clamp(-1.0, 1.0)

        return TensorDictModule(throttle, in_keys=["observation"], out_keys=["action"])


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-frames", type=int, default=3_000_000)
    ap.add_argument("--every", type=int, default=2, help="evaluate every k updates")
    ap.add_argument("--save", type=Path, default=None, help="write the SB3 model here")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)

    model = PPO(
        "MlpPolicy",
        sb3_vec_env(NUM_ENVS),  # any EnvConfig key or sas= may be passed here
        learning_rate=lambda progress: LR * progress,
        n_steps=N_STEPS,
        batch_size=NUM_ENVS * N_STEPS // 4,
        n_epochs=2,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.01,
        vf_coef=0.5,
        max_grad_norm=0.5,
        policy_kwargs={
            "net_arch": {"pi": [64, 64], "vf": [64, 64]},
            "activation_fn": torch.nn.Tanh,
            "log_std_init": math.log(0.5),  # std 0.25 in throttle units, as quadrl's actor
            "optimizer_kwargs": {"eps": 1e-5},
        },
        seed=args.seed,
        device="cpu",
    )
    stop = ThresholdStop(args.every, args.max_frames)
    start = time.perf_counter()
    model.learn(total_timesteps=SCHEDULE, callback=stop)
    wall = time.perf_counter() - start - stop.eval_s
    frames = model.num_timesteps
    verdict = "reached" if stop.passed else "did NOT reach"
    print(f"{verdict} the threshold after {frames} frames, {wall:.0f} s (evaluation excluded)")
    if args.save is not None:
        model.save(args.save)
    return {"passed": stop.passed, "frames": frames, "wall_s": wall, "last": stop.result}


if __name__ == "__main__":
    sys.exit(0 if main()["passed"] else 1)
