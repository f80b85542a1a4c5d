"""The reproduction command's arguments: parsed and checked with light imports only.

``scripts/reproduce.py`` refuses a bad command from here before it imports the study
(TorchRL, matplotlib: seconds), and :func:`quadrl.apps.reproduce.study.main` uses the same
two functions.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from quadrl.apps.reproduce.spec import StudySpec, make_spec
from quadrl.apps.reproduce.sweep import hydra_path


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="scripts/reproduce.py",
        description="Train every variant over N seeds, evaluate them and the PD/PID "
        "baselines on every scenario, and write reports/<name>/REPORT.md with figures, "
        "tables and the paper's claims tested (docs/reproduction.md).",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="smoke-test budget (2 seeds, 10 small iterations, 4 s scenarios)",
    )
    p.add_argument("--seeds", type=int, default=None, help="seeds per cell (default 10)")
    p.add_argument(
        "--frames",
        type=int,
        default=None,
        help="frames per run in every regime (default: each regime's budget, "
        "quadrl.apps.reproduce.spec.REGIMES)",
    )
    p.add_argument(
        "--regimes",
        default=None,
        help="comma-separated regimes (default paper,disc,default; --quick: default)",
    )
    p.add_argument(
        "--variants",
        default=None,
        help="comma-separated variant keys trained in every regime (default: all, "
        "quadrl.apps.reproduce.spec.VARIANTS)",
    )
    p.add_argument(
        "--max-train-s",
        type=float,
        default=None,
        help="start no training run after this many seconds (the running ones finish); "
        "the report counts the seeds each cell got",
    )
    p.add_argument(
        "--name",
        default=None,
        help="study name (default: paper; with --quick a fresh quick-<date>_<time>)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="parent dir of the study (default reports/; with --quick outputs/reproduce/, "
        "which git ignores)",
    )
    p.add_argument("--jobs", type=int, default=2, help="parallel jobs, 1 torch thread each")
    p.add_argument(
        "--resume-train",
        action="store_true",
        help="continue a study's training: runs that finished are kept and skipped",
    )
    p.add_argument(
        "--train-only",
        action="store_true",
        help="stop after training (report later with --skip-train)",
    )
    p.add_argument(
        "--skip-train",
        action="store_true",
        help="re-evaluate and re-report the study's existing runs",
    )
    return p.parse_args(argv)


def study_spec(args: argparse.Namespace) -> StudySpec:
    """The study ``args`` ask for.

    Raises:
        ValueError: a bad or contradictory argument (one line, for ``error: ...``).
    """
    if args.quick and args.skip_train and args.name is None:
        raise ValueError(
            "--quick --skip-train needs --name NAME of the quick study to re-report "
            "(each --quick run writes a fresh quick-<date>_<time>)"
        )
    # an empty --name / --regimes / --variants is refused by the spec, not read as the default
    regimes = None if args.regimes is None else tuple(r for r in args.regimes.split(",") if r)
    spec = make_spec(args.name, args.out, args.seeds, args.frames, args.jobs, args.quick, regimes)
    if args.variants is not None:
        spec = replace(spec, variants=tuple(v for v in args.variants.split(",") if v))
    hydra_path(spec.study_dir)
    if args.max_train_s is not None and not args.max_train_s > 0:
        raise ValueError(f"--max-train-s={args.max_train_s!r} is invalid: expected > 0")
    return spec
