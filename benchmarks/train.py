"""Training throughput and wall-clock / frames to a control-quality threshold.

1. Throughput (:mod:`benchmarks.throughput`): frames/s of collection and of the update,
   separately, and end to end, for each variant at the default settings with torch
   threads 1 and 2.
2. Time to threshold (:mod:`benchmarks.runs`): each variant over ``--seeds`` seeds, trained
   until the deterministic evaluation of :mod:`benchmarks.threshold` (the actor's mean,
   every ``--every`` iterations from the callback) passes, or until ``--cap`` frames (a
   miss). Evaluation time is *excluded* from the reported wall-clock (it is reported next
   to it); set-up (env, collector) is included.
3. ``--peers``: the same threshold and evaluation for a hand-written plain-torch PPO
   (:mod:`benchmarks.peers.plain_ppo`) and Stable-Baselines3's PPO over a batched VecEnv
   (:mod:`benchmarks.peers.sb3_ppo`), on the same dynamics, with quadrl ``ppo``'s
   hyperparameters.
4. ``--profile`` (:mod:`benchmarks.profiling`): cProfile of steady-state iterations of
   ``ppo``; ``--sweep`` adds runs with hyperparameter overrides (of ``ppo``, another
   variant via ``algo=X``, or a peer via ``peer=plain|sb3``).

Runs are interleaved (seeds outer, configurations inner) because other processes share
the machine: load drift then hits every configuration alike. The configurations' order
rotates from seed to seed, and each runs one untimed iteration before the first seed
(``--no-warmup`` skips it), so that no configuration always runs first in the process or
after the same other one. Timings stay noisy.

Usage:
    python scripts/bench_train.py --quick                     # smoke test, ~2 min
    python scripts/bench_train.py --seeds 5 --sas-seeds 3 --peers --profile --sweep \
        --write docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import datetime
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

from benchmarks.doc import publish
from benchmarks.peers.vec_env import check_against_quadrl
from benchmarks.profiling import profile_iterations
from benchmarks.rounds import rotated
from benchmarks.runs import SCHEDULE, compose_cfg, run_peer, run_quadrl
from benchmarks.threshold import (
    ARM_LENGTHS,
    ARM_START_DEG,
    BAND_DEG,
    HORIZON_S,
    N_RANDOM,
    RANDOM_RANGE_DEG,
    TRACK_START_DEG,
    WINDOW_S,
    base_pass,
    describe,
    passes_for,
    pd_reference,
)
from benchmarks.throughput import plain_throughput, throughput
from quadrl.config import register_configs
from quadrl.results.machine import machine_line
from quadrl.results.tables import md_table

SECTION = "## Training throughput and time to threshold"
VARIANTS = ("ppo", "ppo_dwc", "ppo_pd", "ppo_dwc_pd")
PLAIN, SB3 = "peer: plain-torch PPO", "peer: SB3 PPO"
DEFAULT_SWEEP = [
    "algo.num_epochs=2",
    "collector.frames_per_batch=16384",
    "optim.lr=1e-3",
    "optim.lr=1e-3,algo.num_epochs=2",
    "optim.lr=1e-3,algo.num_epochs=2,collector.frames_per_batch=16384",
    "algo=ppo_dwc,optim.lr=1e-3,algo.num_epochs=2,collector.frames_per_batch=16384",
    "algo=ppo_pd,optim.lr=1e-3,algo.num_epochs=2,collector.frames_per_batch=16384",
    "algo=ppo_dwc_pd,optim.lr=1e-3,algo.num_epochs=2,collector.frames_per_batch=16384",
    "peer=plain,optim.lr=1e-3,algo.num_epochs=2,collector.frames_per_batch=16384",
    "peer=sb3,optim.lr=1e-3,algo.num_epochs=2,collector.frames_per_batch=16384",
]
Runner = Callable[..., dict[str, Any]]


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="1 seed, small caps (~1-2 min)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--cap", type=float, default=6e6, help="frames after which a run misses")
    ap.add_argument(
        "--schedule",
        type=float,
        default=float(SCHEDULE),
        help="collector.total_frames of the threshold runs (the learning-rate decay "
        "horizon), at least --cap; the cap itself is applied by the callback",
    )
    ap.add_argument("--every", type=int, default=1, help="evaluate every k iterations")
    ap.add_argument("--threads", type=int, default=1, help="torch threads of the threshold runs")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    ap.add_argument("--peers", action="store_true", help="also plain-torch and SB3 PPO")
    ap.add_argument(
        "--profile",
        nargs="*",
        default=None,
        metavar="OVERRIDES",
        help="cProfile ppo iterations at the default settings and with these override sets",
    )
    ap.add_argument(
        "--sweep",
        nargs="*",
        default=None,
        metavar="OVERRIDES",
        help="extra runs, one override set each ('a=1,b=2'; 'algo=X' picks the variant, "
        "default ppo; 'peer=plain|sb3' a peer); "
        "given with no values: a built-in list",
    )
    ap.add_argument("--no-throughput", action="store_true")
    ap.add_argument("--repeats", type=int, default=3, help="throughput repeats")
    ap.add_argument(
        "--tput-variants", nargs="+", default=list(VARIANTS), choices=VARIANTS,
        help="variants of the throughput table",
    )  # fmt: skip
    ap.add_argument(
        "--tput-threads", type=int, nargs="+", default=[1, 2],
        help="torch_threads of the throughput table (0 = the auto default)",
    )  # fmt: skip
    ap.add_argument(
        "--sas-seeds",
        type=int,
        default=None,
        help="seeds for the SAS variants (default: --seeds); they run to the cap",
    )
    ap.add_argument("--extra", nargs="*", default=[], help="overrides for every quadrl run")
    ap.add_argument(
        "--no-warmup",
        dest="warmup",
        action="store_false",
        help="skip the untimed first iteration of every threshold configuration",
    )
    ap.add_argument("--verbose", action="store_true", help="print every evaluation")
    ap.add_argument("--write", default=None, help="write the markdown section into this file")
    return ap.parse_args(argv)


# ---------------------------------------------------------------- throughput section
def throughput_section(args: argparse.Namespace) -> list[str]:
    reps = 1 if args.quick else args.repeats
    iters = 3 if args.quick else 6
    tv = ["ppo"] if args.quick else args.tput_variants
    configs = [(v, n) for v in tv for n in args.tput_threads]
    if args.peers:
        configs += [(PLAIN, n) for n in args.tput_threads if n > 0]
    tput: dict[tuple[str, int], list[dict[str, float]]] = defaultdict(list)
    for _ in range(reps):  # round-robin: load drift hits every row alike
        for name, n in configs:
            ov = [f"algo={'ppo' if name == PLAIN else name}", f"torch_threads={n}", *args.extra]
            t = (plain_throughput if name == PLAIN else throughput)(ov, iters)
            print(f"throughput {name} threads={n}: {t}")
            tput[(name, n)].append(t)
    rows = []
    for (name, n), ts in tput.items():
        cells = []
        for key in ("collect", "update", "e2e"):
            vals = [t[key] for t in ts]
            cells.append(f"{statistics.median(vals) / 1e3:.0f} k ({max(vals) / 1e3:.0f} k)")
        used = sorted({int(t.get("threads", n)) for t in ts})
        shown = f"auto (= {'/'.join(map(str, used))})" if n == 0 else str(n)
        rows.append([name, shown, *cells])
    headers = ["run", "threads", "collection", "update", "end to end"]
    return [
        "### Throughput (default settings)",
        "",
        f"Frames/s of steady-state iterations (k = 1000 frames/s): median over {reps} "
        f"repeats of the median of {iters} iterations, best repeat in brackets. "
        "Collection = time between two iterations' callbacks minus the update; end to end "
        "= frames_per_batch over the time between callbacks.",
        "",
        md_table(headers, rows, ["left"] + ["right"] * 4),
        "",
    ]


# ---------------------------------------------------------------- threshold section
def threshold_jobs(
    args: argparse.Namespace, pd: dict[str, Any], cap: int, schedule: int
) -> list[tuple[str, Runner]]:
    """``(label, runner(seed=...))`` of every threshold run: the variants, the sweep, the
    peers."""
    common = [f"torch_threads={args.threads}", *args.extra]
    kw = {"cap": cap, "every": args.every, "schedule": schedule, "verbose": args.verbose}
    jobs: list[tuple[str, Runner]] = []
    for variant in args.variants:
        runner = partial(
            run_quadrl, [f"algo={variant}", *common], passes=passes_for(variant, pd), **kw
        )
        jobs.append((variant, runner))
    for s in DEFAULT_SWEEP if args.sweep == [] else args.sweep or []:
        ov = [o for o in s.split(",") if o]
        peer = next((o.split("=", 1)[1] for o in ov if o.startswith("peer=")), None)
        if peer is not None:
            rest = [o for o in ov if not o.startswith("peer=")]
            label = f"{PLAIN if peer == 'plain' else SB3} {' '.join(rest)}"
            runner = partial(run_peer, peer, ["algo=ppo", *common, *rest], passes=base_pass, **kw)
            jobs.append((label, runner))
            continue
        variant = next((o.split("=", 1)[1] for o in ov if o.startswith("algo=")), "ppo")
        rest = [o for o in ov if not o.startswith("algo=")]
        runner = partial(
            run_quadrl, [f"algo={variant}", *common, *rest], passes=passes_for(variant, pd), **kw
        )
        jobs.append((f"{variant} {' '.join(rest)}", runner))
    if args.peers:
        for name, label in (("plain", PLAIN), ("sb3", SB3)):
            if name == "sb3" and not _has_sb3():
                print("stable-baselines3 is not installed: SB3 peer skipped")
                continue
            jobs.append(
                (label, partial(run_peer, name, ["algo=ppo", *common], passes=base_pass, **kw))
            )
    return jobs


def warm_up(jobs: list[tuple[str, Runner]]) -> None:
    """One untimed iteration (and evaluation) of every job before the timed runs.

    The first run in the process otherwise pays its one-time costs (lazy imports and
    initialisation, the allocator growing the heap, the evaluator's first envs), and it
    would always be the same configuration's seed 0. Every run seeds itself, so this
    changes no result.
    """
    for label, runner in jobs:
        t = time.perf_counter()
        runner(seed=0, cap=1)  # the cap check after the first iteration stops it
        print(f"warm-up {label}: {time.perf_counter() - t:.1f} s (not timed)")


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    hits = [r["hit"] for r in runs if r["hit"]]
    return {
        "reached": len(hits),
        "n": len(runs),
        "wall": statistics.median([h["wall_s"] for h in hits]) if hits else None,
        "frames": statistics.median([h["frames"] for h in hits]) if hits else None,
        "walls": [h["wall_s"] if (h := r["hit"]) else None for r in runs],
        "frames_each": [h["frames"] if (h := r["hit"]) else None for r in runs],
        "fps": statistics.median([r["fps"] for r in runs]),
        "eval_s": statistics.median([r["eval_s"] for r in runs]),
        "iae": statistics.median([r["last"]["track_iae"] for r in runs]),
        "arm": statistics.median([r["last"]["arm_settled"] for r in runs]),
    }


def goal_lines(rows: dict[str, dict[str, Any]]) -> list[str]:
    """Issue 8's training goals, judged from one run's threshold rows (:func:`summarise`).

    For ``ppo`` at the defaults and at every sweep setting that a peer ran too: the median
    wall-clock to the threshold must be at most the best peer's (a configuration that
    reached it on no seed has no time: it misses, or loses to any peer that reached it).
    At the defaults also: the end-to-end frames/s at least plain torch's.
    """
    lines = []
    short = {PLAIN: "plain torch", SB3: "SB3"}
    for label, row in rows.items():
        if label.split()[0] != "ppo":
            continue
        rest = label[len("ppo") :].strip()
        peers = {n: rows[key] for n in (PLAIN, SB3) if (key := f"{n} {rest}".strip()) in rows}
        if not peers:
            continue
        where = f"`ppo` at {f'`{rest}`' if rest else 'the defaults'}"
        reached = {n: r["wall"] for n, r in peers.items() if r["wall"] is not None}
        if row["wall"] is None:
            verdict = "missed: quadrl reached the threshold on no seed"
        elif not reached:
            verdict = f"met: no peer reached the threshold ({row['wall']:.2f} s)"
        else:
            best = min(reached, key=lambda n: reached[n])
            ratio = row["wall"] / reached[best]
            each = ", ".join(f"{row['wall'] / w:.2f}x {short[n]}" for n, w in reached.items())
            verdict = (
                f"{row['wall']:.2f} s against the best peer's {reached[best]:.2f} s "
                f"({short[best]}): {ratio:.2f}x, {'met' if ratio <= 1 else 'missed'} "
                f"(<= 1.00x; {each})"
            )
        lines.append(f"Goal, time to threshold of {where}: {verdict}.")
        if not rest and PLAIN in peers:
            ratio = row["fps"] / peers[PLAIN]["fps"]
            lines.append(
                f"Goal, frames/s of {where}: {row['fps'] / 1e3:.1f} k against plain "
                f"torch's {peers[PLAIN]['fps'] / 1e3:.1f} k: {ratio:.2f}x, "
                f"{'met' if ratio >= 1 else 'missed'} (>= 1.00x)."
            )
    return lines


def _each(values: list[Any], fmt: str) -> str:
    return ", ".join("miss" if v is None else format(v, fmt) for v in values)


def threshold_table(rows: dict[str, dict[str, Any]], cap: int) -> list[str]:
    headers = [
        "run",
        "reached",
        "median wall s (each)",
        "median M frames (each)",
        "frames/s",
        "eval s/run",
        "IAE at stop",
        "arm 0.7-1.0 m settled at stop",
    ]
    cells = []
    for name, s in rows.items():
        wall = "-" if s["wall"] is None else f"{s['wall']:.1f}"
        frames = "-" if s["frames"] is None else f"{s['frames'] / 1e6:.2f}"
        each_f = _each([f and f / 1e6 for f in s["frames_each"]], ".2f")
        cells.append(
            [
                name,
                f"{s['reached']}/{s['n']}",
                f"{wall} ({_each(s['walls'], '.1f')})",
                f"{frames} ({each_f})",
                f"{s['fps'] / 1e3:.0f} k",
                f"{s['eval_s']:.1f}",
                f"{s['iae']:.1f}",
                f"{s['arm']:g}/{len(ARM_LENGTHS)}",
            ]
        )
    align = ["left", "right", "left", "left"] + ["right"] * 4
    return [
        md_table(headers, cells, align),
        f"\nA miss: not reached within {cap / 1e6:g} M frames. IAE at stop: tracking IAE "
        "(deg s, sum over axes) at the last evaluation, median over seeds; arm column: "
        f"how many of {len(ARM_LENGTHS)} airframes with L = {ARM_LENGTHS} m (start "
        f"{list(ARM_START_DEG)} deg) settled at the last evaluation (median; information "
        "only, not part of the threshold).",
    ]


def threshold_section(args: argparse.Namespace, seeds: int, cap: int, schedule: int) -> list[str]:
    cfg0, _ = compose_cfg(["algo=ppo", f"torch_threads={args.threads}"])
    pd = pd_reference(cfg0)
    print(f"PD-III alone: {describe(pd)}; meets the base threshold: {base_pass(pd)}")
    if args.peers:
        check_against_quadrl(cfg0.env)  # raises if the peers' env differs from quadrl's
        print("peer env: rewards, terminations, truncations and observations match quadrl's")
    jobs = threshold_jobs(args, pd, cap, schedule)
    results: dict[str, list[dict[str, Any]]] = defaultdict(list)
    sas_seeds = seeds if args.sas_seeds is None else min(args.sas_seeds, seeds)
    if args.warmup:
        warm_up(jobs)
    for seed in range(seeds):  # seeds outer: load drift hits every configuration alike
        for label, runner in rotated(jobs, seed):  # no configuration always runs first
            if label.split()[0].endswith("_pd") and seed >= sas_seeds:
                continue
            r = runner(seed=seed)
            print(
                f"{label} seed {seed}: hit={r['hit']} frames={r['frames']} fps={r['fps']:.0f} "
                f"eval_s={r['eval_s']:.1f} last: {describe(r['last'])}"
            )
            results[label].append(r)
    rows = {label: summarise(runs) for label, runs in results.items()}
    order = (
        "Every configuration ran one untimed iteration first, and their order rotates from "
        "seed to seed."
        if args.warmup
        else "No warm-up (`--no-warmup`); the order rotates from seed to seed."
    )
    return [
        "### Time to threshold",
        "",
        f"Threshold: tracking test (start {list(TRACK_START_DEG)} deg, target 0, "
        f"{HORIZON_S:g} s) steady-state MAE (last {WINDOW_S:g} s) < {BAND_DEG:g} deg on every "
        f"axis, and all {N_RANDOM} seeded random starts (uniform in +-{RANDOM_RANGE_DEG:g} deg) "
        f"stay within {BAND_DEG:g} deg over the last {WINDOW_S:g} s without leaving the "
        "envelope. SAS variants (`ppo_pd`, `ppo_dwc_pd`) must also have a tracking IAE (sum "
        f"over axes) below PD-III's. PD-III alone: {describe(pd)} (so it meets the first "
        f"part{'' if base_pass(pd) else ' : NOT'}). Scored by `quadrl.evaluation.evaluate` "
        "and `quadrl.results.metrics` (a run that left the envelope counts at 45 deg).",
        "",
        f"Deterministic evaluation (the actor's mean) every {args.every} iterations from the "
        "training callback; its time is excluded from the wall-clock and shown per run "
        f"(eval s/run). Learning-rate decay over {schedule / 1e6:g} M frames "
        f"(`collector.total_frames`) whatever the cap. Wall-clock includes set-up. {order} "
        f"Medians over the seeds that reached the threshold; seeds 0..{seeds - 1}; torch threads "
        f"{args.threads}. frames/s: frames over wall-clock without evaluation, up to the hit "
        "or the cap (median over seeds).",
        "",
        *threshold_table(rows, cap),
        "",
        *(f"{line}\n" for line in goal_lines(rows)),
    ]


def profile_section(args: argparse.Namespace) -> list[str]:
    lines: list[str] = []
    for s in ["", *args.profile]:
        ov = [o for o in s.split(",") if o]
        phases, groups, top = profile_iterations(
            ["algo=ppo", f"torch_threads={args.threads}", *args.extra, *ov]
        )
        lines += [
            f"### Profile of one `ppo` iteration ({' '.join(ov) or 'default settings'})",
            "",
            "cProfile, ms per iteration (cProfile itself adds overhead). Phases (cumulative time):",
            "",
            md_table(
                ["phase", "ms/iter"],
                [[g.replace("  ", "&nbsp;&nbsp;"), f"{ms:.1f}"] for g, ms in phases],
                ["left", "right"],
            ),
            "",
            "Self time by part:",
            "",
            md_table(
                ["part", "ms/iter"], [[g, f"{ms:.1f}"] for g, ms in groups[:8]], ["left", "right"]
            ),
            "",
            "Largest cumulative entries:",
            "",
            "```",
            *top,
            "```",
            "",
        ]
    return lines


# ---------------------------------------------------------------- main
def main(argv: Sequence[str] | None = None) -> str:
    """Run the benchmark; print (and with ``--write`` store) its markdown section, which
    is also returned."""
    args = parse_args(argv)
    register_configs()
    seeds = 1 if args.quick else args.seeds
    cap = int(5e5 if args.quick else args.cap)
    schedule = int(max(args.schedule, cap))
    machine = machine_line()  # the load at the start
    lines: list[str] = []
    if not args.no_throughput:
        lines += throughput_section(args)
    lines += threshold_section(args, seeds, cap, schedule)
    cmd = " ".join(["python scripts/bench_train.py", *(sys.argv[1:] if argv is None else argv)])
    lines += [machine, f"Date: {datetime.date.today().isoformat()}. Command: `{cmd}`", ""]
    if args.profile is not None:
        lines += profile_section(args)
    return publish(lines, args.write, SECTION, "bench_train.py")


def _has_sb3() -> bool:
    try:
        import stable_baselines3  # noqa: F401  (optional dependency, only probed)
    except ImportError:
        return False
    return True
