"""Paired, interleaved timing of one training iteration's phases (issue 8).

On a shared machine only ratios measured side by side mean anything: each round runs
A then B (the order alternates between rounds), and the script reports per-phase medians
and the median and interquartile range of the per-round ratios A / B.

``--against peer`` (default): quadrl's loop phases (the training collector's batch;
TorchRL's GAE; the replay buffer and the ``ppo_epochs`` minibatch updates) against the
plain-torch peer's (:class:`benchmarks.peers.plain_ppo.PlainPPO`), same config.
``--against stock``: the training collector with the loop's options
(:func:`quadrl.training.loop.collector_options`, a policy without ``"loc"`` / ``"scale"``)
against TorchRL's defaults, collection only.

    python -m benchmarks.paired --rounds 12 --clock cpu algo=ppo
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable, Sequence

import torch
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement

from benchmarks.env import CLOCKS
from benchmarks.peers.plain_ppo import PlainPPO
from benchmarks.runs import compose_cfg
from quadrl.config import TrainConfig, register_configs
from quadrl.envs.factory import collection_env
from quadrl.models import collection_policy
from quadrl.training import loop
from quadrl.training.factory import build_learner

Phases = dict[str, Callable[[], object]]


class QuadrlIteration:
    """quadrl's loop, phase by phase (what :func:`quadrl.training.loop.train` runs per
    iteration, without logging and checkpoints). ``stock``: TorchRL's collector defaults."""

    def __init__(self, cfg: TrainConfig, stock: bool = False) -> None:
        torch.manual_seed(cfg.seed)
        self.cfg = cfg
        self.learner = build_learner(cfg, torch.device(cfg.device))
        fpb = cfg.collector.frames_per_batch
        collector = Collector(
            self.learner.env if stock else collection_env(self.learner.env),
            collection_policy(self.learner.actor)
            if stock
            else loop.training_policy(self.learner.actor, cfg.algo),
            frames_per_batch=fpb,
            total_frames=-1,
            split_trajs=False,
            device=cfg.device,
            auto_register_policy_transforms=False,
            **({} if stock else loop.collector_options()),
        )
        self._batches = iter(collector)
        self.replay = ReplayBuffer(
            storage=LazyTensorStorage(fpb),
            sampler=SamplerWithoutReplacement(),
            batch_size=fpb // cfg.algo.num_minibatches,
        )

    def phases(self) -> Phases:
        return {"collect": self.collect, "gae": self.advantages, "update": self.update}

    def collect(self) -> None:
        self.batch = next(self._batches)

    def advantages(self) -> None:
        self.data, _ = loop.compute_advantages(self.batch, self.learner)

    def update(self) -> None:
        n = self.batch.numel()
        sample, _ = loop.minibatches(self.cfg.algo, self.data, n, self.replay)
        loop.ppo_epochs(self.cfg, sample, self.learner)


def peer_phases(ppo: PlainPPO) -> Phases:
    return {"collect": ppo.collect, "gae": ppo.advantages, "update": ppo.update}


def run_round(phases: Phases, clock: Callable[[], float] = time.perf_counter) -> dict[str, float]:
    out = {}
    for name, fn in phases.items():
        t0 = clock()
        fn()
        out[name] = clock() - t0
    out["total"] = sum(out.values())
    return out


def paired(a: Phases, b: Phases, rounds: int, warmup: int = 2, clock: str = "wall") -> list[str]:
    """Interleaved rounds of ``a`` and ``b`` timed by ``clock`` (:data:`CLOCKS`); one line
    per phase."""
    tick = CLOCKS[clock]
    for _ in range(warmup):
        run_round(a, tick)
        run_round(b, tick)
    ra, rb = [], []
    for r in range(rounds):
        if r % 2:
            ra.append(run_round(a, tick))
            rb.append(run_round(b, tick))
        else:
            rb.append(run_round(b, tick))
            ra.append(run_round(a, tick))
    lines = []
    for name in ra[0]:
        ta, tb = [x[name] for x in ra], [x[name] for x in rb]
        ratio = sorted(x / y for x, y in zip(ta, tb, strict=True))
        q1, q3 = ratio[len(ratio) // 4], ratio[(3 * len(ratio)) // 4]
        ma, mb, mr = (statistics.median(v) for v in (ta, tb, ratio))
        lines.append(
            f"{name:8s} A {1e3 * ma:8.1f} ms  B {1e3 * mb:8.1f} ms  "
            f"A/B median {mr:.3f} (IQR {q1:.3f}-{q3:.3f}, {rounds} rounds)"
        )
    return lines


def main(argv: Sequence[str] | None = None) -> list[str]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--against", choices=("peer", "stock"), default="peer")
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--clock", choices=tuple(CLOCKS), default="wall")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides (default algo=ppo)")
    args = ap.parse_args(argv)
    register_configs()
    overrides = ["algo=ppo", "torch_threads=1", *args.overrides]
    cfg, _ = compose_cfg([*overrides, "collector.total_frames=100000000"])
    # both sides on the same, fixed thread count (auto would follow the load mid-pairing)
    torch.set_num_threads(cfg.torch_threads or 1)
    if args.against == "peer":
        a, b = QuadrlIteration(cfg).phases(), peer_phases(PlainPPO(cfg))
        head = "A = quadrl, B = plain-torch peer"
    else:
        stock = QuadrlIteration(cfg, stock=True)
        lean = QuadrlIteration(cfg)
        a, b = {"collect": stock.collect}, {"collect": lean.collect}
        head = "A = TorchRL's collector defaults, B = the loop's (collection only)"
    lines = [
        f"{head}; {args.clock} clock; overrides {overrides}; "
        f"torch threads {torch.get_num_threads()}"
    ]
    lines += paired(a, b, args.rounds, clock=args.clock)
    print("\n".join(lines))
    return lines


if __name__ == "__main__":
    main()
