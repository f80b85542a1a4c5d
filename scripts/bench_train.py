"""Training throughput and wall-clock / frames to a control-quality threshold.

1. Throughput: frames/s of collection and of the update, separately, and end to end, for
   each variant at the default settings with torch threads 1 and 2 (steady-state
   iterations of ``quadrl.training.loop.train``; collection time = time between two
   iterations' callbacks minus the iteration's ``update_time_s``).
2. Time to threshold: each variant over ``--seeds`` seeds, trained until a deterministic
   batched evaluation (the actor's mean, run every ``--every`` iterations from the
   callback) passes, or until ``--cap`` frames (a miss). Evaluation time is *excluded*
   from the reported wall-clock (it is reported next to it); set-up (env, collector) is
   included.

   Threshold (all variants), on the training airframe: the tracking test (start
   [-30, -20, -10] deg, target 0, 10 s) has a steady-state MAE (last 2 s) < 1 deg on every
   axis, and all of 20 seeded random starts (uniform in +-40 deg) settle: within 1 deg of
   the target on every axis over the last 2 s of 10 s, never leaving the envelope.
   SAS variants must also beat PD-III alone, which meets the first part: tracking IAE
   (sum over axes, deg s) below PD-III's (measured first and printed).
3. ``--peers``: the same threshold and evaluation for a hand-written plain-torch PPO
   (``scripts/peers/plain_ppo.py``) and Stable-Baselines3's PPO over a batched VecEnv
   (``scripts/peers/sb3_ppo.py``), on the same dynamics, with quadrl ``ppo``'s
   hyperparameters.
4. ``--profile``: cProfile of steady-state iterations of ``ppo``, grouped by where the time
   goes (the speed-ups it found are library code now: GAE without vmap, the lean losses and
   collection policy); ``--sweep`` adds runs with hyperparameter overrides (of ``ppo``,
   another variant via ``algo=X``, or a peer via ``peer=plain|sb3``).

Runs are interleaved (seeds outer, configurations inner) because other processes share
the machine: load drift then hits every configuration alike. Timings stay noisy.

Usage:
    python scripts/bench_train.py --quick                     # smoke test, ~2 min
    python scripts/bench_train.py --seeds 5 --sas-seeds 3 --peers --profile --sweep \
        --write docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import datetime
import os
import platform
import pstats
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import torch
import torchrl
from _benchdoc import write_section  # scripts/ is on sys.path when run as a script
from hydra import compose, initialize_config_dir
from tensordict.nn import TensorDictModule

from quadrl.config import TrainConfig, register_configs
from quadrl.controllers import PDController
from quadrl.training import loop
from quadrl.training.checkpoint import deterministic_policy
from quadrl.training.factory import make_env
from quadrl.training.run import prepare

CONF_DIR = str(Path(__file__).resolve().parents[1] / "conf")
SECTION = "## Training throughput and time to threshold"
VARIANTS = ("ppo", "ppo_dwc", "ppo_pd", "ppo_dwc_pd")
PLAIN = "peer: plain-torch PPO"
BASE = ["logger=csv", "progress=false", "eval.enabled=false", "checkpoint.every_iters=1000000"]
TRACK_START_DEG = (-30.0, -20.0, -10.0)
N_RANDOM, RANDOM_RANGE_DEG, EVAL_SEED = 20, 40.0, 2024
HORIZON_S, WINDOW_S, BAND_DEG = 10.0, 2.0, 1.0
ARM_LENGTHS, ARM_START_DEG = (0.7, 0.8, 0.9, 1.0), (-15.0, -10.0, -10.0)  # robustness I
VERBOSE = False
SCHEDULE = 6_000_000  # collector.total_frames of the threshold runs: sets the lr decay


def compose_cfg(overrides: list[str]) -> tuple[TrainConfig, dict[str, Any]]:
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose("config", overrides=BASE + overrides)
    # whole iterations, as the trainer rounded the budget itself before it refused to
    fpb = cfg.collector.frames_per_batch
    cfg.collector.total_frames = -(-cfg.collector.total_frames // fpb) * fpb
    typed, container, _ = prepare(cfg)
    return typed, container


# ---------------------------------------------------------------- evaluation
class Evaluator:
    """Deterministic batched evaluation: env 0 is the tracking test, envs 1..20 the seeded
    random starts; 10 s each, in an env with the run's SAS (``sas`` config)."""

    def __init__(self, cfg: TrainConfig, sas_cfg=None) -> None:
        g = torch.Generator().manual_seed(EVAL_SEED)
        rand = (2 * torch.rand(N_RANDOM, 3, generator=g) - 1) * RANDOM_RANGE_DEG
        arm = torch.tensor(ARM_START_DEG).expand(len(ARM_LENGTHS), 3)
        starts = torch.cat((torch.tensor([TRACK_START_DEG]), rand, arm))
        lengths = torch.full((len(starts),), cfg.env.params.arm_length)
        lengths[-len(ARM_LENGTHS) :] = torch.tensor(ARM_LENGTHS)
        self.env = make_env(
            cfg.env,
            cfg.sas if sas_cfg is None else sas_cfg,
            cfg.device,  # the run's device: the actor is evaluated where it trains
            seed=0,
            num_envs=len(starts),
            track_returns=False,
            initial_attitude_deg=starts,
            episode_length_s=HORIZON_S,
            params_overrides={"arm_length": lengths},
        )
        self.dt = cfg.env.params.dt
        self.steps = round(HORIZON_S / self.dt)

    def __call__(self, policy) -> dict[str, Any]:
        with torch.no_grad():
            td = self.env.rollout(self.steps, policy, break_when_any_done=False)
        err0 = td["attitude"][:, :1] - td["desired_attitude"][:, :1]
        err = td["next", "attitude"] - td["next", "desired_attitude"]
        e = torch.rad2deg(torch.cat((err0, err), 1)).abs()  # (R, T + 1, 3) deg
        left = td["next", "terminated"].squeeze(-1).any(1)  # (R,)
        window = e[:, -(round(WINDOW_S / self.dt) + 1) :]  # samples with t >= 8 s
        mae = window.mean(1)
        settled = ~left & (window <= BAND_DEG).all(-1).all(-1)
        iae = self.dt * (e.sum(1) - 0.5 * (e[:, 0] + e[:, -1]))  # trapezoid, (R, 3)
        return {
            "track_mae": mae[0].tolist(),
            "track_ok": bool(~left[0] & (mae[0] < BAND_DEG).all()),
            "track_iae": float(iae[0].sum()) if not bool(left[0]) else float("inf"),
            "settled": int(settled[1 : N_RANDOM + 1].sum()),
            "arm_settled": int(settled[N_RANDOM + 1 :].sum()),
            "arm_mae_max": float(mae[N_RANDOM + 1 :].max()),
        }


def base_pass(m: dict[str, Any]) -> bool:
    return m["track_ok"] and m["settled"] == N_RANDOM


def pd_reference(cfg: TrainConfig) -> dict[str, Any]:
    """PD-III alone on the bare env (the baseline that the SAS criterion must beat)."""
    from quadrl.config import SasConfig

    return Evaluator(cfg, SasConfig())(PDController("param_iii", cfg.env.params.total_lift))


def describe(m: dict[str, Any]) -> str:
    mae = "/".join(f"{x:.2f}" for x in m["track_mae"])
    return (
        f"MAE {mae} deg, IAE {m['track_iae']:.1f} deg s, settled {m['settled']}/{N_RANDOM}"
        f", arm 0.7-1.0 m settled {m['arm_settled']}/{len(ARM_LENGTHS)} "
        f"(max MAE {m['arm_mae_max']:.2f} deg)"
    )


# ---------------------------------------------------------------- threshold watch
class Watch:
    """Callback: evaluate every ``every`` iterations; stop when ``passes`` or past ``cap``.

    ``to_policy`` turns the trainer's actor into a TensorDict policy. Wall-clock to the
    threshold excludes the evaluations (``eval_s`` totals them)."""

    def __init__(
        self,
        evaluator: Evaluator,
        passes: Callable[[dict], bool],
        every: int,
        cap: int,
        to_policy: Callable[[Any], Any],
    ) -> None:
        self.evaluator, self.passes, self.every, self.cap = evaluator, passes, every, cap
        self.to_policy = to_policy
        self.t0 = time.perf_counter()
        self.eval_s, self.hit, self.last, self.frames, self.train_s = 0.0, None, None, 0, 0.0

    def __call__(self, stats: dict[str, float], actor) -> bool:
        now = time.perf_counter()
        self.frames = int(stats["frames"])
        self.train_s = now - self.t0 - self.eval_s
        if stats["iteration"] % self.every == 0 or self.frames >= self.cap:
            before = self.eval_s
            t = time.perf_counter()
            self.last = self.evaluator(self.to_policy(actor))
            self.eval_s += time.perf_counter() - t
            if VERBOSE:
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


def run_quadrl(overrides: list[str], seed: int, cap: int, every: int, passes) -> dict[str, Any]:
    cfg, container = compose_cfg(overrides + [f"seed={seed}", f"collector.total_frames={SCHEDULE}"])
    watch = Watch(Evaluator(cfg), passes, every, cap, quadrl_policy)
    with tempfile.TemporaryDirectory() as run_dir:
        watch.t0 = time.perf_counter()
        loop.train(cfg, run_dir, container, callback=watch)
    return watch.result()


def run_peer(
    name: str, overrides: list[str], seed: int, cap: int, every: int, passes
) -> dict[str, Any]:
    cfg, _ = compose_cfg(overrides + [f"seed={seed}", f"collector.total_frames={SCHEDULE}"])
    if name == "plain":
        from peers import plain_ppo

        def to_policy(agent):
            return peer_policy(agent.mean)

        watch = Watch(Evaluator(cfg), passes, every, cap, to_policy)
        watch.t0 = time.perf_counter()
        plain_ppo.train(cfg, watch)
    else:
        from peers import sb3_ppo

        def to_policy(policy):
            return peer_policy(lambda obs: sb3_ppo.mean_throttle(policy, obs))

        watch = Watch(Evaluator(cfg), passes, every, cap, to_policy)
        watch.t0 = time.perf_counter()
        sb3_ppo.train(cfg, watch)
    return watch.result()


# ---------------------------------------------------------------- throughput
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
    from peers import plain_ppo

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


# ---------------------------------------------------------------- profile and speed-ups
# (label, file suffix, function name): phases of one iteration, cumulative time
PHASES = (
    ("collection (Collector rollout)", "collectors/_single.py", "rollout"),
    ("  env step + reset (TorchRL step_and_maybe_reset)", "envs/common.py", "step_and_maybe_reset"),
    ("update (loop._update)", "quadrl/training/loop.py", "_update"),
    ("  GAE", "objectives/value/advantages.py", "forward"),
    ("  replay buffer sample", "replay_buffers/replay_buffers/base.py", "sample"),
    ("  loss forward (ClipPPOLoss)", "torchrl/objectives/ppo.py", "forward"),
    ("  backward", "~", "<method 'run_backward' of 'torch._C._EngineBase' objects>"),
    ("  Adam step", "torch/optim/adam.py", "step"),
)


def profile_iterations(
    overrides: list[str], iters: int = 3
) -> tuple[list[tuple[str, float]], list[tuple[str, float]], list[str]]:
    """cProfile ``iters`` steady-state iterations; (phases and self time by part in ms/iter,
    top cumulative lines)."""
    cfg, container = compose_cfg(overrides + ["collector.total_frames=100000000"])
    prof, count = cProfile.Profile(), [0]

    def cb(stats, actor) -> bool:
        count[0] += 1
        if count[0] == 2:
            prof.enable()
        if count[0] == 2 + iters:
            prof.disable()
        return count[0] >= 2 + iters

    with tempfile.TemporaryDirectory() as run_dir:
        loop.train(cfg, run_dir, container, callback=cb)
    st = pstats.Stats(prof)
    groups: dict[str, float] = defaultdict(float)
    for (file, _, fn), (_, _, tottime, _, _) in st.stats.items():  # type: ignore[attr-defined]
        groups[_part(file, fn)] += tottime
    rows = sorted(((k, 1e3 * v / iters) for k, v in groups.items()), key=lambda r: -r[1])
    phases = [("total profiled", 1e3 * st.total_tt / iters)]  # type: ignore[attr-defined]
    for label, suffix, name in PHASES:
        cts = [
            v[3]
            for (f, _, fn), v in st.stats.items()  # type: ignore[attr-defined]
            if f.endswith(suffix) and fn == name
        ]
        if cts:
            phases.append((label, 1e3 * max(cts) / iters))
    out = []
    st.sort_stats("cumulative")
    for func in st.fcn_list[:400]:  # type: ignore[attr-defined]
        cc, nc, tt, ct, _ = st.stats[func]  # type: ignore[attr-defined]
        file, line, name = func
        short = file.split("site-packages/")[-1].replace(str(Path.cwd()) + "/", "")
        if ct / iters > 0.01 and any(k in short for k in ("torchrl/", "tensordict/", "quadrl/")):
            out.append(f"{1e3 * ct / iters:8.1f} ms/iter cum {nc:6d} calls  {short}:{line}({name})")
    return phases, rows, out[:25]


def _part(file: str, fn: str) -> str:
    if "{" in fn or file == "~":
        if "run_backward" in fn:
            return "autograd backward (C++)"
        if any(k in fn for k in ("linear", "tanh", "addmm", "matmul")):
            return "nn forward kernels (C++)"
        return "other torch C++ calls"
    for key in ("torchrl", "tensordict", "torch", "quadrl"):
        if f"/{key}/" in file:
            return f"{key} (Python)"
    return "other Python"


# ---------------------------------------------------------------- report
def machine() -> dict[str, str]:
    cpu = platform.processor() or "?"
    with contextlib.suppress(OSError), open("/proc/cpuinfo") as f:
        cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    return {
        "nproc": str(os.cpu_count()),
        "CPU": cpu,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "torchrl": torchrl.__version__,
        "load average at start": " ".join(f"{x:.1f}" for x in os.getloadavg()),
    }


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


def _each(values: list[Any], fmt: str) -> str:
    return ", ".join("miss" if v is None else format(v, fmt) for v in values)


def threshold_table(rows: dict[str, dict[str, Any]], cap: int) -> list[str]:
    out = [
        "| run | reached | median wall s (each) | median M frames (each) | frames/s "
        "| eval s/run | IAE at stop | arm 0.7-1.0 m settled at stop |",
        "|---|---:|---|---|---:|---:|---:|---:|",
    ]
    for name, s in rows.items():
        wall = "-" if s["wall"] is None else f"{s['wall']:.1f}"
        frames = "-" if s["frames"] is None else f"{s['frames'] / 1e6:.2f}"
        each_f = _each([f and f / 1e6 for f in s["frames_each"]], ".2f")
        out.append(
            f"| {name} | {s['reached']}/{s['n']} | {wall} ({_each(s['walls'], '.1f')}) | "
            f"{frames} ({each_f}) | {s['fps'] / 1e3:.0f} k | {s['eval_s']:.1f} | "
            f"{s['iae']:.1f} | {s['arm']:g}/{len(ARM_LENGTHS)} |"
        )
    out.append(
        f"\nA miss: not reached within {cap / 1e6:g} M frames. IAE at stop: tracking IAE "
        "(deg s, sum over axes) at the last evaluation, median over seeds; arm column: "
        f"how many of {len(ARM_LENGTHS)} airframes with L = {ARM_LENGTHS} m (start "
        f"{list(ARM_START_DEG)} deg) settled at the last evaluation (median; information "
        "only, not part of the threshold)."
    )
    return out


# ---------------------------------------------------------------- main
def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="1 seed, small caps (~1-2 min)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--cap", type=float, default=6e6, help="frames after which a run misses")
    ap.add_argument(
        "--schedule",
        type=float,
        default=6e6,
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
    ap.add_argument("--verbose", action="store_true", help="print every evaluation")
    ap.add_argument("--write", default=None, help="write the markdown section into this file")
    args = ap.parse_args()
    register_configs()
    global VERBOSE, SCHEDULE
    VERBOSE = args.verbose
    seeds = 1 if args.quick else args.seeds
    cap = int(5e5 if args.quick else args.cap)
    SCHEDULE = int(max(args.schedule, cap))
    tput_iters = 3 if args.quick else 6
    threads = [f"torch_threads={args.threads}"]
    info = machine()
    lines: list[str] = []
    log = print

    if not args.no_throughput:
        reps = 1 if args.quick else args.repeats
        tv = ["ppo"] if args.quick else args.tput_variants
        configs = [(v, n) for v in tv for n in args.tput_threads]
        if args.peers:
            configs += [(PLAIN, n) for n in args.tput_threads if n > 0]
        tput: dict[tuple[str, int], list[dict[str, float]]] = defaultdict(list)
        for _ in range(reps):  # round-robin: load drift hits every row alike
            for name, n in configs:
                ov = [f"algo={'ppo' if name == PLAIN else name}", f"torch_threads={n}", *args.extra]
                t = (plain_throughput if name == PLAIN else throughput)(ov, tput_iters)
                log(f"throughput {name} threads={n}: {t}")
                tput[(name, n)].append(t)
        lines += [
            "### Throughput (default settings)",
            "",
            f"Frames/s of steady-state iterations (k = 1000 frames/s): median over {reps} "
            f"repeats of the median of {tput_iters} iterations, best repeat in brackets. "
            "Collection = time between two iterations' callbacks minus the update; end to end "
            "= frames_per_batch over the time between callbacks.",
            "",
            "| run | threads | collection | update | end to end |",
            "|---|---:|---:|---:|---:|",
        ]
        for (name, n), ts in tput.items():
            cells = []
            for key in ("collect", "update", "e2e"):
                vals = [t[key] for t in ts]
                cells.append(f"{statistics.median(vals) / 1e3:.0f} k ({max(vals) / 1e3:.0f} k)")
            used = sorted({int(t.get("threads", n)) for t in ts})
            shown = f"auto (= {'/'.join(map(str, used))})" if n == 0 else str(n)
            lines.append(f"| {name} | {shown} | " + " | ".join(cells) + " |")
        lines.append("")

    cfg0, _ = compose_cfg(["algo=ppo", *threads])
    pd = pd_reference(cfg0)
    log(f"PD-III alone: {describe(pd)}; meets the base threshold: {base_pass(pd)}")

    def passes_for(variant: str) -> Callable[[dict], bool]:
        if variant.endswith("_pd"):
            return lambda m: base_pass(m) and m["track_iae"] < pd["track_iae"]
        return base_pass

    # (label, runner(seed)); run round-robin, seeds outer, so that the machine's load drift
    # (other processes share the 2 cores) hits every configuration alike.
    common = [*threads, *args.extra]
    jobs: list[tuple[str, Callable[[int], dict[str, Any]]]] = []
    for variant in args.variants:
        jobs.append(
            (
                variant,
                partial(
                    run_quadrl,
                    [f"algo={variant}", *common],
                    cap=cap,
                    every=args.every,
                    passes=passes_for(variant),
                ),
            )
        )
    for s in DEFAULT_SWEEP if args.sweep == [] else args.sweep or []:
        ov = [o for o in s.split(",") if o]
        peer = next((o.split("=", 1)[1] for o in ov if o.startswith("peer=")), None)
        if peer is not None:
            rest = [o for o in ov if not o.startswith("peer=")]
            label = f"{PLAIN if peer == 'plain' else 'peer: SB3 PPO'} {' '.join(rest)}"
            jobs.append(
                (
                    label,
                    partial(
                        run_peer,
                        peer,
                        ["algo=ppo", *common, *rest],
                        cap=cap,
                        every=args.every,
                        passes=base_pass,
                    ),
                )
            )
            continue
        variant = next((o.split("=", 1)[1] for o in ov if o.startswith("algo=")), "ppo")
        rest = [o for o in ov if not o.startswith("algo=")]
        label = f"{variant} {' '.join(rest)}"
        runner = partial(
            run_quadrl,
            [f"algo={variant}", *common, *rest],
            cap=cap,
            every=args.every,
            passes=passes_for(variant),
        )
        jobs.append((label, runner))
    if args.peers:
        from peers.vec_env import check_against_quadrl

        check_against_quadrl(cfg0.env)  # raises if the peers' env differs from quadrl's
        log("peer env: rewards, terminations, truncations and observations match quadrl's")
        for name, label in (("plain", PLAIN), ("sb3", "peer: SB3 PPO")):
            if name == "sb3" and not _has_sb3():
                log("stable-baselines3 is not installed: SB3 peer skipped")
                continue
            jobs.append(
                (
                    label,
                    partial(
                        run_peer,
                        name,
                        ["algo=ppo", *common],
                        cap=cap,
                        every=args.every,
                        passes=base_pass,
                    ),
                )
            )
    results: dict[str, list[dict[str, Any]]] = defaultdict(list)
    sas_seeds = seeds if args.sas_seeds is None else min(args.sas_seeds, seeds)
    for seed in range(seeds):
        for label, runner in jobs:
            if label.split()[0].endswith("_pd") and seed >= sas_seeds:
                continue
            r = runner(seed=seed)
            log(
                f"{label} seed {seed}: hit={r['hit']} frames={r['frames']} fps={r['fps']:.0f} "
                f"eval_s={r['eval_s']:.1f} last: {describe(r['last'])}"
            )
            results[label].append(r)
    rows = {label: summarise(runs) for label, runs in results.items()}

    lines += [
        "### Time to threshold",
        "",
        f"Threshold: tracking test (start {list(TRACK_START_DEG)} deg, target 0, "
        f"{HORIZON_S:g} s) steady-state MAE (last {WINDOW_S:g} s) < {BAND_DEG:g} deg on every "
        f"axis, and all {N_RANDOM} seeded random starts (uniform in +-{RANDOM_RANGE_DEG:g} deg) "
        f"stay within {BAND_DEG:g} deg over the last {WINDOW_S:g} s without leaving the "
        "envelope. SAS variants (`ppo_pd`, `ppo_dwc_pd`) must also have a tracking IAE (sum "
        f"over axes) below PD-III's. PD-III alone: {describe(pd)} (so it meets the first "
        f"part{'' if base_pass(pd) else ' : NOT'}).",
        "",
        f"Deterministic evaluation (the actor's mean) every {args.every} iterations from the "
        "training callback; its time is excluded from the wall-clock and shown per run "
        f"(eval s/run). Learning-rate decay over {SCHEDULE / 1e6:g} M frames "
        "(`collector.total_frames`) whatever the cap. Wall-clock includes set-up. Medians "
        f"over the seeds that reached the threshold; seeds 0..{seeds - 1}; torch threads "
        f"{args.threads}. frames/s: frames over wall-clock without evaluation, up to the hit "
        "or the cap (median over seeds).",
        "",
        *threshold_table(rows, cap),
        "",
    ]
    cmd = " ".join(["python scripts/bench_train.py", *sys.argv[1:]])
    lines += [
        "Machine: " + "; ".join(f"{k} {v}" for k, v in info.items()) + ".",
        f"Date: {datetime.date.today().isoformat()}. Command: `{cmd}`",
        "",
    ]
    if args.profile is not None:
        for s in ["", *args.profile]:
            ov = [o for o in s.split(",") if o]
            phases, groups, top = profile_iterations(["algo=ppo", *threads, *args.extra, *ov])
            lines += [
                f"### Profile of one `ppo` iteration ({' '.join(ov) or 'default settings'})",
                "",
                "cProfile, ms per iteration (cProfile itself adds overhead). Phases "
                "(cumulative time):",
                "",
                "| phase | ms/iter |",
                "|---|---:|",
            ]
            lines += [f"| {g.replace('  ', '&nbsp;&nbsp;')} | {ms:.1f} |" for g, ms in phases]
            lines += ["", "Self time by part:", "", "| part | ms/iter |", "|---|---:|"]
            lines += [f"| {g} | {ms:.1f} |" for g, ms in groups[:8]]
            lines += ["", "Largest cumulative entries:", "", "```", *top, "```", ""]
    block = "\n".join(lines) + "\n"
    print()
    print(block)
    if args.write:
        write_section(args.write, block, SECTION, "bench_train.py")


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


def _has_sb3() -> bool:
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return False
    return True


if __name__ == "__main__":
    main()
