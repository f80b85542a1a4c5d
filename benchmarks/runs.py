"""Training runs of the benchmark: config composition, and runs watched until they reach
the threshold of :mod:`benchmarks.threshold` (quadrl's loop, or a peer's trainer).

Wall-clock to the threshold excludes the evaluations (reported next to it); set-up (env,
collector) is included.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from hydra import compose, initialize_config_dir
from tensordict.nn import TensorDictModule

from benchmarks.peers import plain_ppo
from benchmarks.threshold import Evaluator, describe
from quadrl.config import TrainConfig
from quadrl.policies import deterministic_policy
from quadrl.training import loop
from quadrl.training.run import prepare

CONF_DIR = str(Path(__file__).resolve().parents[1] / "conf")
BASE = ["logger=csv", "progress=false", "eval.enabled=false", "checkpoint.every_iters=1000000"]
SCHEDULE = 6_000_000
"""Default ``collector.total_frames`` of the threshold runs: it sets the lr decay horizon,
whatever the cap."""


def compose_cfg(overrides: list[str]) -> tuple[TrainConfig, dict[str, Any]]:
    """The typed config and its container from ``conf/`` with the benchmark's base
    overrides (CSV logger, no progress bar, no end-of-training evaluation) and
    ``overrides``."""
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("config", overrides=BASE + overrides)
    # whole iterations, as the trainer rounded the budget itself before it refused to
    fpb = cfg.collector.frames_per_batch
    cfg.collector.total_frames = -(-cfg.collector.total_frames // fpb) * fpb
    typed, container, _ = prepare(cfg)
    return typed, container


class Watch:
    """Callback: evaluate every ``every`` iterations; stop when ``passes`` or past ``cap``.

    ``to_policy`` turns the trainer's actor into a TensorDict policy. Wall-clock to the
    threshold excludes the evaluations (``eval_s`` totals them). ``verbose`` prints every
    evaluation."""

    def __init__(
        self,
        evaluator: Evaluator,
        passes: Callable[[dict], bool],
        every: int,
        cap: int,
        to_policy: Callable[[Any], Any],
        verbose: bool = False,
    ) -> None:
        self.evaluator, self.passes, self.every, self.cap = evaluator, passes, every, cap
        self.to_policy, self.verbose = to_policy, verbose
        self.t0 = time.perf_counter()
        self.eval_s, self.frames, self.train_s = 0.0, 0, 0.0
        self.hit: dict[str, float] | None = None  # frames and wall-clock at the threshold
        self.last: dict[str, Any] = {}  # the last evaluation

    def __call__(self, stats: dict[str, float], actor) -> bool:
        now = time.perf_counter()
        self.frames = int(stats["frames"])
        self.train_s = now - self.t0 - self.eval_s
        if stats["iteration"] % self.every == 0 or self.frames >= self.cap:
            before = self.eval_s
            t = time.perf_counter()
            self.last = self.evaluator(self.to_policy(actor))
            self.eval_s += time.perf_counter() - t
            if self.verbose:
                print(
                    f"  it {stats['iteration']} {self.frames / 1e6:.2f} M frames "
                    f"{now - self.t0 - before:.1f} s: {describe(self.last)}",
                    flush=True,
                )
            if self.passes(self.last):
                self.hit = {"frames": self.frames, "wall_s": now - self.t0 - before}
                return True
        return self.frames >= self.cap

    def result(self) -> dict[str, Any]:
        return {
            "hit": self.hit,
            "frames": self.frames,
            "eval_s": self.eval_s,
            "fps": self.frames / max(self.train_s, 1e-9),
            "last": self.last,
        }


def quadrl_policy(actor):
    return deterministic_policy(actor)


def peer_policy(mean_fn: Callable[[torch.Tensor], torch.Tensor]):
    return TensorDictModule(mean_fn, in_keys=["observation"], out_keys=["action"])


def run_quadrl(
    overrides: list[str],
    seed: int,
    cap: int,
    every: int,
    passes: Callable[[dict], bool],
    schedule: int = SCHEDULE,
    verbose: bool = False,
) -> dict[str, Any]:
    """Train quadrl (``loop.train``) until ``passes`` or ``cap`` frames; lr decay over
    ``schedule`` frames."""
    cfg, container = compose_cfg(overrides + [f"seed={seed}", f"collector.total_frames={schedule}"])
    watch = Watch(Evaluator(cfg), passes, every, cap, quadrl_policy, verbose)
    with tempfile.TemporaryDirectory() as run_dir:
        watch.t0 = time.perf_counter()
        loop.train(cfg, run_dir, container, callback=watch)
    return watch.result()


def run_peer(
    name: str,
    overrides: list[str],
    seed: int,
    cap: int,
    every: int,
    passes: Callable[[dict], bool],
    schedule: int = SCHEDULE,
    verbose: bool = False,
) -> dict[str, Any]:
    """The same for a peer: ``name`` = ``"plain"`` (:mod:`benchmarks.peers.plain_ppo`) or
    ``"sb3"`` (:mod:`benchmarks.peers.sb3_ppo`)."""
    cfg, _ = compose_cfg(overrides + [f"seed={seed}", f"collector.total_frames={schedule}"])
    if name == "plain":

        def to_policy(agent):
            return peer_policy(agent.mean)

        watch = Watch(Evaluator(cfg), passes, every, cap, to_policy, verbose)
        watch.t0 = time.perf_counter()
        plain_ppo.train(cfg, watch)
    elif name == "sb3":
        from benchmarks.peers import sb3_ppo  # optional: needs stable-baselines3

        def to_sb3_policy(policy):
            return peer_policy(lambda obs: sb3_ppo.mean_throttle(policy, obs))

        watch = Watch(Evaluator(cfg), passes, every, cap, to_sb3_policy, verbose)
        watch.t0 = time.perf_counter()
        sb3_ppo.train(cfg, watch)
    else:
        raise ValueError(f"peer={name!r} is unknown: expected plain or sb3")
    return watch.result()
