"""Training throughput: frames/s of collection and of the update, separately, and end to
end, over steady-state iterations of ``quadrl.training.loop.train`` (collection time = the
time between two iterations' callbacks minus the iteration's ``update_time_s``), and the
same figures for the plain-torch peer (which times its own collection and update).
"""

from __future__ import annotations

import statistics
import tempfile
import time

import torch

from benchmarks.peers import plain_ppo
from benchmarks.runs import compose_cfg
from quadrl.training import loop


def throughput(overrides: list[str], iters: int, warmup: int = 2) -> dict[str, float]:
    """Median steady-state collection / update / end-to-end frames/s over ``iters``."""
    cfg, container = compose_cfg(overrides + ["collector.total_frames=100000000"])
    marks: list[tuple[float, float, float]] = []  # (callback entry, exit, update_time_s)
    last_exit = [0.0]

    def record(stats, actor) -> bool:
        enter = time.perf_counter()
        marks.append((enter, last_exit[0], stats["update_time_s"]))
        last_exit[0] = time.perf_counter()
        return len(marks) >= warmup + iters

    with tempfile.TemporaryDirectory() as run_dir:
        loop.train(cfg, run_dir, container, callback=record)
    used = torch.get_num_threads()  # what torch_threads=0 (auto) chose last
    fpb = cfg.collector.frames_per_batch
    steady = marks[warmup:]
    collect = [fpb / (enter - prev_exit - upd) for enter, prev_exit, upd in steady]
    update = [fpb / upd for _, _, upd in steady]
    e2e = [fpb / (b[0] - a[0]) for a, b in zip(marks[warmup - 1 :], steady, strict=False)]
    return {
        "collect": statistics.median(collect),
        "update": statistics.median(update),
        "e2e": statistics.median(e2e),
        "threads": float(used),
    }


def plain_throughput(overrides: list[str], iters: int, warmup: int = 2) -> dict[str, float]:
    """The same figures for the plain-torch peer (it times its own collection and update)."""
    cfg, _ = compose_cfg(overrides + ["collector.total_frames=100000000"])
    rows: list[tuple[float, dict[str, float]]] = []

    def record(stats, agent) -> bool:
        rows.append((time.perf_counter(), stats))
        return len(rows) >= warmup + iters

    plain_ppo.train(cfg, record)
    fpb = cfg.collector.frames_per_batch
    steady = rows[warmup:]
    e2e = [fpb / (b[0] - a[0]) for a, b in zip(rows[warmup - 1 :], steady, strict=False)]
    return {
        "collect": statistics.median(fpb / s["collect_time_s"] for _, s in steady),
        "update": statistics.median(fpb / s["update_time_s"] for _, s in steady),
        "e2e": statistics.median(e2e),
    }
