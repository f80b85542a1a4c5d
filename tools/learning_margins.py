"""Measure the margins of ``tests/training/test_train.py``'s learning checks over seeds.

For each variant and seed, trains exactly the test's configuration and prints the ratio of
each observed improvement to the threshold the test asserts (return: ``(last - first) /
(0.1 |first|)``; crash fraction: ``first - last``). A wiring bug should push a ratio below
1, noise should not: the test's thresholds are set from the minimum over seeds.

    nice -n 5 python tools/learning_margins.py --seeds 0 1 2 3 4
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from hydra import compose, initialize_config_dir

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from quadrl.config import register_configs  # noqa: E402
from quadrl.training.loop import train  # noqa: E402
from quadrl.training.run import prepare  # noqa: E402

BASE = [
    "logger=csv",
    "progress=false",
    "eval.enabled=false",
    "env.num_envs=64",
    "collector.frames_per_batch=2048",
    "torch_threads=1",
    "env.episode_length_s=1.0",
    "collector.total_frames=163840",
    "checkpoint.every_iters=100",
    "optim.lr=1e-3",
]


def _mean(rows, key, part):
    vals = [r[key] for r in rows if key in r]
    k = max(1, len(vals) // 4)
    return sum(vals[:k]) / k if part == "first" else sum(vals[-k:]) / k


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--algos", nargs="+", default=["ppo", "ppo_dwc", "ppo_pd", "ppo_dwc_pd"])
    ap.add_argument("--extra", nargs="*", default=[], help="more overrides (e.g. a mutant's)")
    args = ap.parse_args()
    register_configs()
    for algo in args.algos:
        for seed in args.seeds:
            with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
                cfg = compose(
                    "config", overrides=[*BASE, f"algo={algo}", f"seed={seed}", *args.extra]
                )
            typed, container, _ = prepare(cfg)
            t0 = time.perf_counter()
            with tempfile.TemporaryDirectory() as tmp:
                h = train(typed, tmp, container).history
            first, last = _mean(h, "return_mean", "first"), _mean(h, "return_mean", "last")
            row = {
                "algo": algo,
                "seed": seed,
                "return_first": first,
                "return_last": last,
                "return_ratio": (last - first) / (0.1 * abs(first)),
                "crash_first": _mean(h, "crash_fraction", "first"),
                "crash_last": _mean(h, "crash_fraction", "last"),
                "wall_s": time.perf_counter() - t0,
            }
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
