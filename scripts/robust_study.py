"""The robustness study of issue 9 in one command: train, evaluate, write the report.

``python scripts/robust_study.py`` (5 seeds, every variant) or e.g.
``python scripts/robust_study.py --seeds 0 1 --frames 6553600``; ``--quick`` is a smoke
test. Finished runs and evaluations are skipped on a rerun, so an interrupted study
resumes. Output: ``reports/robust/REPORT.md``, ``study.json``, ``figures/``.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from quadrl.apps.robust.report import write_report
from quadrl.apps.robust.spec import VARIANTS, RobustSpec
from quadrl.apps.robust.study import discover, eval_phase, train_phase


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("reports/robust"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument(
        "--frames", type=int, help="frames of the robust variants (default: regime=robust's)"
    )
    ap.add_argument(
        "--nominal-frames", type=int, help="frames of ppo-nominal (default: the config default)"
    )
    ap.add_argument("--phase", choices=("all", "train", "eval", "report"), default="all")
    ap.add_argument("--quick", action="store_true", help="smoke test: tiny budgets")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    for seed in args.seeds:  # a negative seed would launch every training only to fail
        if not 0 <= seed < 2**63:
            ap.error(f"--seeds: {seed} is invalid: expected seeds >= 0 (train.py's seed=)")
    if len(set(args.seeds)) != len(args.seeds):  # one run per seed: a repeat is counted twice
        ap.error(f"--seeds {' '.join(map(str, args.seeds))} is invalid: expected distinct seeds")
    for k in ("frames", "nominal_frames"):
        if getattr(args, k) is not None and getattr(args, k) < 1:
            ap.error(f"--{k.replace('_', '-')} must be >= 1, got {getattr(args, k)}")
    spec = RobustSpec(
        out=args.out,
        seeds=args.seeds,
        variants=args.variants,
        default_frames=args.frames,
        frames={} if args.nominal_frames is None else {"ppo-nominal": args.nominal_frames},
        quick=args.quick,
    )
    if args.quick:
        spec.default_frames = spec.frames["ppo-nominal"] = 8192
        spec.extra = ["env.num_envs=64", "collector.frames_per_batch=2048"]
    runs = train_phase(spec) if args.phase in ("all", "train") else discover(spec)
    outcomes = eval_phase(spec, runs) if args.phase in ("all", "eval") else []
    if args.phase in ("all", "report", "eval"):
        print(f"report: {write_report(spec, discover(spec), outcomes)}")


if __name__ == "__main__":
    main()
