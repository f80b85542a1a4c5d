"""Throughput of the quadrotor attitude env, in env-steps per second.

Measures (a) the raw dynamics (``quadrl.dynamics.integrate`` in a Python loop), (b) the bare
``QuadrotorAttitudeEnv`` and (c) the SAS-wrapped env through ``env.rollout(n_steps,
policy=<fixed action>, break_when_any_done=False)``, both as ``TransformedEnv(env,
StabilityAugmentationTransform)`` and with the SAS fused into the env step
(``QuadrotorAttitudeEnv.fuse_sas``, the training default), also without the entries the
step never reads back (``info_keys=False``, as training builds it), (d) the fused env in
``rollout``'s own step loop stacked time-first, and (e) the same arithmetic in a plain
torch loop without TensorDict or TorchRL (the reference of the 0.5x goal); optionally
``torch.compile`` of the dynamics step and of the plain loop. ``--breakdown`` times the
pieces of one SAS step and ``--profile`` groups a cProfile of a SAS rollout by package, to
show where the time of a step goes. ``--device cuda`` runs everything on the GPU.

Usage:
    python scripts/bench_env.py --threads 1 --compile --collector --breakdown --profile \
        --write docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import cProfile
import ctypes
import math
import os
import pstats
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Sequence

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import step_mdp

from benchmarks.doc import publish
from benchmarks.rounds import rotated
from quadrl import keys
from quadrl.controllers.laws import pd_gain_matrix
from quadrl.dynamics import integrate
from quadrl.envs import QuadrotorAttitudeEnv
from quadrl.results.machine import machine_info, machine_line
from quadrl.results.tables import md_table
from quadrl.transforms import StabilityAugmentationTransform

SECTION = "## Environment throughput"
DEFAULT_STEPS = {1: 2000, 64: 1000, 256: 1000, 4096: 300, 16384: 200, 65536: 40, 262144: 40}


# ---------------------------------------------------------------- timing helpers
CLOCKS: dict[str, Callable[[], float]] = {"wall": time.perf_counter, "cpu": time.process_time}
"""``cpu``: this process's CPU time (one torch thread only: it sums over threads), which
leaves out the waits for a core while other processes run: far less noisy than wall-clock
on a loaded machine (caches and memory bandwidth are still shared); ``wall`` on CUDA,
where the GPU's time is not this process's CPU time. Shared with ``benchmarks.paired``."""
CLOCK: Callable[[], float] = time.perf_counter


def time_once(fn: Callable[[], object]) -> float:
    sync()
    t0 = CLOCK()
    fn()
    sync()
    return CLOCK() - t0


def rate(n_envs: int, steps: int, seconds: list[float]) -> tuple[float, float]:
    """(best, median) env-steps/s."""
    per = [n_envs * steps / s for s in seconds]
    return max(per), statistics.median(per)


def interleaved(
    runners: dict[str, Callable[[], object]], repeats: int
) -> tuple[dict[str, list[float]], dict[str, float]]:
    """Time every runner once per round, ``repeats`` rounds, the order rotating between
    rounds, so that load drift on a shared machine hits every column alike. Returns the
    seconds per run of each column and the seconds of each one's first (warm-up, compiling)
    call."""
    first = {name: time_once(fn) for name, fn in runners.items()}
    names = list(runners)
    seconds: dict[str, list[float]] = {name: [] for name in names}
    for r in range(repeats):
        for name in rotated(names, r):
            seconds[name].append(time_once(runners[name]))
    return seconds, first


def paired_ratio(a: list[float], b: list[float]) -> float:
    """Median over rounds of the rate of ``a`` over the rate of ``b`` (same work per run):
    the ratio of two columns measured side by side."""
    return statistics.median(tb / ta for ta, tb in zip(a, b, strict=True))


def keep_freed_memory() -> None:
    """Ask glibc's malloc to keep freed memory for reuse instead of returning it to the OS
    (no trimming, no mmap for large blocks): ``env.rollout`` keeps every step's tensors
    alive until its final stack, and with glibc's defaults each run faults those pages in
    afresh (a third of a fused SAS rollout step at 4096 envs on the reference machine).
    Changes no number, only where the memory comes from.

    Raises:
        SystemExit: not glibc (the option is Linux/glibc only).
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        raise SystemExit("--keep-freed-memory needs glibc (Linux)") from None
    # M_TRIM_THRESHOLD, M_TOP_PAD, M_MMAP_THRESHOLD (glibc caps the last at 32 MiB)
    for param, value in ((-1, 1 << 30), (-2, 256 << 20), (-3, 32 << 20)):
        if mallopt(param, value) != 1:
            raise SystemExit(f"--keep-freed-memory: mallopt({param}) failed")


def fixed_policy(action: torch.Tensor) -> Callable[[TensorDictBase], TensorDictBase]:
    def policy(td: TensorDictBase) -> TensorDictBase:  # TorchRL calls it with the td
        return td.set("action", action)

    return policy


# ---------------------------------------------------------------- the measured things
DEVICE = torch.device("cpu")


def make_env(
    n: int, sas: bool, fused: bool = False, **kwargs
) -> QuadrotorAttitudeEnv | TransformedEnv:
    env = QuadrotorAttitudeEnv(n, seed=0, device=DEVICE, **kwargs)
    if sas and fused:
        env.fuse_sas(StabilityAugmentationTransform("param_iii"))
        return env
    return TransformedEnv(env, StabilityAugmentationTransform("param_iii")) if sas else env


def zeros(*shape: int) -> torch.Tensor:
    return torch.zeros(*shape, device=DEVICE)


def sync() -> None:
    if DEVICE.type == "cuda":
        torch.cuda.synchronize(DEVICE)


def raw_runner(n: int, steps: int, compiled: bool = False) -> Callable[[], None]:
    """``quadrl.dynamics.integrate`` in a Python loop."""
    env = QuadrotorAttitudeEnv(n, seed=0, device=DEVICE)
    c, p = env.coefficients, env.params
    throttle = torch.full((n, 4), 0.5, device=DEVICE)
    step = integrate
    if compiled:
        step = torch.compile(integrate, dynamic=False)
    att0 = torch.deg2rad(torch.full((n, 3), -30.0, device=DEVICE))

    def run():
        att, rates = att0, zeros(n, 3)
        for _ in range(steps):
            att, rates = step(att, rates, throttle, c, p.dt, p.rate_limit)

    return run


def rollout_runner(n: int, steps: int, sas: bool, fused: bool = False, **kwargs):
    env = make_env(n, sas, fused, **kwargs)
    action = zeros(n, 4) if sas else torch.full((n, 4), 0.5, device=DEVICE)
    policy = fixed_policy(action)
    return lambda: env.rollout(steps, policy, break_when_any_done=False)


def collector_runner(n: int, steps: int, fused: bool = False):
    """SAS env through torchrl.collectors.Collector (the training path), one batch per run
    (the collector is never shut down: it runs in this process)."""
    env = make_env(n, True, fused)
    collector = Collector(
        env,
        fixed_policy(zeros(n, 4)),
        frames_per_batch=n * steps,
        total_frames=-1,
        split_trajs=False,
        device=DEVICE,
        auto_register_policy_transforms=False,
    )
    batches = iter(collector)
    return lambda: next(batches)


def time_first_runner(n: int, steps: int):
    """env.rollout's own loop (step_and_maybe_reset) on the fused SAS env, stacked time-first.

    ``torch.stack(.., 0)`` gives (T, N); ``.transpose(0, 1)`` is a free view when TorchRL's
    (N, T) layout is wanted. The per-key copy along dim 1 of the (N, T) stack is the slow part.
    """
    env = make_env(n, True, fused=True)
    policy = fixed_policy(zeros(n, 4))

    def run():
        td, frames = env.reset(), []
        for _ in range(steps):
            frame, td = env.step_and_maybe_reset(policy(td))
            frames.append(frame)
        return torch.stack(frames, 0)

    return run


# Microbenchmarks on this machine (4096 envs, one thread): an elementwise op costs about
# 2-3 us, but a reduction over the last dim of width 3 or 4 (any, sum, norm, all) about
# 20 us, torch.isfinite(x).all() 40 us, torch.cat along the last dim 15-50 us, fancy
# indexing 40 us. The library's step avoids those where it can.
def sas_physics_step(att, rates, desired, residual, kmat, lift4, c, dt, rate_limit, limit, beta):
    """One SAS-wrapped env step in plain torch (Eqs. 3, 14-18; alpha = 1): no TensorDict."""
    error = att - desired
    throttle = (torch.cat((error, rates), -1) @ kmat).add_(lift4).add_(residual).clamp_(0.0, 1.0)
    att, rates = integrate(att, rates, throttle, c, dt, rate_limit)
    error = att - desired
    reward = rates.square().sum(-1, keepdim=True).mul_(-beta).sub_(error.norm(dim=-1, keepdim=True))
    terminated = att.abs().amax(-1, keepdim=True) > limit
    obs = torch.cat((error / limit, rates / rate_limit), -1)
    return att, rates, throttle, reward, terminated, obs


def plain_runner(n: int, steps: int, compiled: bool = False):
    """The SAS env's arithmetic in a Python loop writing into preallocated (T, N, .) buffers."""
    env = make_env(n, True)
    base = env.base_env
    td = env.reset()
    kmat = pd_gain_matrix(env.transform.gains, DEVICE, torch.float32)
    lift4 = 0.25 * base.total_lift.reshape(-1, 1)
    c, p = base.coefficients, base.params
    step = torch.compile(sas_physics_step, dynamic=False) if compiled else sas_physics_step
    residual = zeros(n, 4)
    bufs = {
        k: torch.empty(steps, n, d, device=DEVICE) for k, d in (("obs", 6), ("act", 4), ("rew", 1))
    }
    done = torch.empty(steps, n, 1, dtype=torch.bool, device=DEVICE)

    def run():
        att, rates, desired = td[keys.ATTITUDE], td[keys.RATES], td[keys.DESIRED_ATTITUDE]
        for t in range(steps):
            att, rates, thr, rew, term, obs = step(
                att, rates, desired, residual, kmat, lift4, c, p.dt, p.rate_limit,
                p.angle_limit, base.beta,
            )  # fmt: skip
            bufs["obs"][t], bufs["act"][t], bufs["rew"][t], done[t] = obs, thr, rew, term

    return run


RUNNERS: dict[str, tuple[Callable[..., Callable[[], object]], dict]] = {
    "raw dynamics": (raw_runner, {}),
    "raw, torch.compile": (raw_runner, {"compiled": True}),
    "env": (rollout_runner, {"sas": False}),
    "env + SAS (TransformedEnv)": (rollout_runner, {"sas": True}),
    "env + SAS (fused)": (rollout_runner, {"sas": True, "fused": True}),
    "fused, training keys": (rollout_runner, {"sas": True, "fused": True, "info_keys": False}),
    # env.compile: the step's arithmetic compiled (the warm-up call compiles it)
    "fused, compiled step": (rollout_runner, {"sas": True, "fused": True, "compile_step": True}),
    "training keys, compiled step": (
        rollout_runner,
        {"sas": True, "fused": True, "info_keys": False, "compile_step": True},
    ),
    "env + SAS (fused), Collector": (collector_runner, {"fused": True}),
    "fused, time-first stack": (time_first_runner, {}),
    "SAS math, plain loop": (plain_runner, {}),
    "SAS math, plain loop, compiled": (plain_runner, {"compiled": True}),
}
"""Each column: the function that builds its run (one call = ``steps`` steps of ``n`` envs)."""


def make_runner(column: str, n: int, steps: int) -> Callable[[], object]:
    fn, kwargs = RUNNERS[column]
    return fn(n, steps, **kwargs)


# ---------------------------------------------------------------- where the time goes
def per_call_ms(fn: Callable[[], object], reps: int = 100, repeats: int = 9) -> float:
    fn()
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        best = min(best, (time.perf_counter() - t0) / reps)
    return best * 1e3


def breakdown(n: int, steps: int) -> list[tuple[str, float]]:
    env = make_env(n, True)
    base = env.base_env
    td = env.reset().set("action", zeros(n, 4))
    tdb = base.reset().set("action", torch.full((n, 4), 0.5, device=DEVICE))
    c, p = base.coefficients, base.params
    att, rates, thr = tdb[keys.ATTITUDE], tdb[keys.RATES], tdb["action"]
    stepped = env.step(td.clone(False))
    policy = fixed_policy(zeros(n, 4))
    frames, cur = [], td
    for _ in range(steps):
        out, cur = env.step_and_maybe_reset(policy(cur))
        frames.append(out)
    extras = [keys.ARM_LENGTH, keys.DESIRED_ATTITUDE]
    lean = [f.exclude(*extras, *[("next", k) for k in extras]) for f in frames]

    def once(fn):
        return per_call_ms(fn, reps=1) / steps

    rows = [
        (
            "integrate (Euler, Eq. 3)",
            per_call_ms(lambda: integrate(att, rates, thr, c, p.dt, p.rate_limit)),
        ),
        ("_check_action (validate_actions)", per_call_ms(lambda: base._check_action(thr))),
        ("env._step (physics, reward, new TensorDict)", per_call_ms(lambda: base._step(tdb))),
        (
            "env.step (+ _step_proc_data, set 'next')",
            per_call_ms(lambda: base.step(tdb.clone(False))),
        ),
        (
            "SAS _inv_call (k(s) + residual, clip)",
            per_call_ms(lambda: env.transform._inv_call(td.clone(False))),
        ),
        (
            "TransformedEnv.step (SAS inv + env.step)",
            per_call_ms(lambda: env.step(td.clone(False))),
        ),
        ("step_mdp", per_call_ms(lambda: step_mdp(stepped))),
        ("step_and_maybe_reset", per_call_ms(lambda: env.step_and_maybe_reset(td.clone(False)))),
        ("rollout per step", once(lambda: env.rollout(steps, policy, break_when_any_done=False))),
        ("  of which the final stack (N, T), per step", once(lambda: torch.stack(frames, 1))),
        (
            "  the same stack without arm_length, desired_attitude",
            once(lambda: torch.stack(lean, 1)),
        ),
        ("  the same stack time-first (T, N)", once(lambda: torch.stack(frames, 0))),
        (
            "rollout per step, return_contiguous=False",
            once(
                lambda: env.rollout(
                    steps, policy, break_when_any_done=False, return_contiguous=False
                )
            ),
        ),
    ]
    env_f = make_env(n, True, fused=True)
    td_f = env_f.reset().set("action", zeros(n, 4))
    rows.append(
        (
            "fused SAS env.step (law inside _step)",
            per_call_ms(lambda: env_f.step(td_f.clone(False))),
        )
    )
    rows.append(
        (
            "fused SAS rollout per step",
            once(lambda: env_f.rollout(steps, policy, break_when_any_done=False)),
        )
    )
    return rows


def profile_by_package(n: int, steps: int) -> tuple[list[tuple[str, float]], list[str]]:
    env = make_env(n, True, fused=True)
    policy = fixed_policy(zeros(n, 4))
    env.rollout(5, policy, break_when_any_done=False)
    prof = cProfile.Profile()
    prof.enable()
    env.rollout(steps, policy, break_when_any_done=False)
    prof.disable()
    stats = pstats.Stats(prof)
    groups: dict[str, float] = defaultdict(float)
    rows = []
    for (file, line, func), (_, _, tottime, _, _) in stats.stats.items():  # type: ignore[attr-defined]
        if "quadrl" in file:
            g = "quadrl (env, SAS, dynamics, laws)"
        elif "torchrl" in file:
            g = "torchrl (EnvBase/TransformedEnv/rollout Python)"
        elif "tensordict" in file:
            g = "tensordict (Python)"
        elif func.startswith("<built-in method torch.stack"):
            g = "torch.stack (rollout result)"
        elif file == "~":
            g = "torch kernels called directly (C)"
        else:
            g = "other Python"
        groups[g] += tottime
        rows.append((tottime, f"{func} ({os.path.basename(file)}:{line})"))
    total = sum(groups.values())
    out = [(g, 1e3 * t / steps) for g, t in sorted(groups.items(), key=lambda kv: -kv[1])]
    top = [f"{1e3 * t / steps:7.3f} ms/step  {name}" for t, name in sorted(rows, reverse=True)[:12]]
    return [("total (profiled)", 1e3 * total / steps), *out], top


# ---------------------------------------------------------------- report
def goal_lines(
    results: dict[int, dict[str, tuple[float, float]]], ratios: dict[int, dict[str, float]]
) -> list[str]:
    """The issue-8 goals at 4096 envs: SAS env >= 5 M env-steps/s (best run) and >= 0.5x the
    plain loop (the median over rounds of the two measured side by side)."""
    out = []
    for n, r in results.items():
        if n != 4096:
            continue
        for col in (
            "env + SAS (TransformedEnv)",
            "env + SAS (fused)",
            "fused, training keys",
            "fused, compiled step",
            "training keys, compiled step",
            "env + SAS (fused), Collector",
        ):
            if col not in r:
                continue
            best, ratio = r[col][0], ratios[n][col]
            out.append(
                f"Goal at 4096 envs, {col}: {best / 1e6:.2f} M/s "
                f"({'met' if best >= 5e6 else 'missed'} >= 5 M/s), {ratio:.2f}x the plain "
                f"loop ({'met' if ratio >= 0.5 else 'missed'} >= 0.5x)."
            )
        plain = r.get("SAS math, plain loop")
        if plain is not None and plain[0] < 5e6:
            out.append(
                f"The plain loop itself runs {plain[0] / 1e6:.2f} M/s here: 5 M/s is beyond "
                "this machine's plain-torch arithmetic, so the ratio is the goal to read."
            )
    return out


def fmt(x: float) -> str:
    return f"{x / 1e6:.3f}" if x >= 1e5 else f"{x / 1e6:.4f}"


def main(argv: Sequence[str] | None = None) -> str:
    """Run the benchmark; print (and with ``--write`` store) its markdown section, which
    is also returned."""
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--sizes", type=int, nargs="+", default=list(DEFAULT_STEPS))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps-scale", type=float, default=1.0, help="multiply the step counts")
    ap.add_argument("--threads", type=int, default=None, help="torch.set_num_threads")
    ap.add_argument("--compile", action="store_true", help="also torch.compile the dynamics step")
    ap.add_argument("--device", default="cpu", help="cpu or cuda[:N]")
    ap.add_argument(
        "--breakdown", action="store_true", help="time the pieces of a SAS step at 4096"
    )
    ap.add_argument("--collector", action="store_true", help="also time a Collector (SAS env)")
    ap.add_argument("--profile", action="store_true", help="cProfile a SAS rollout at 4096 envs")
    ap.add_argument("--write", default=None, help="write the markdown section into this file")
    ap.add_argument(
        "--clock",
        choices=("auto", *CLOCKS),
        default="auto",
        help="cpu: this process's CPU time (auto: on CPU with one torch thread), else wall",
    )
    ap.add_argument(
        "--keep-freed-memory",
        action="store_true",
        help="glibc keeps freed memory (no page faults for env.rollout's retained steps)",
    )
    args = ap.parse_args(argv)
    if args.keep_freed_memory:
        keep_freed_memory()
    if args.threads:
        torch.set_num_threads(args.threads)
    global DEVICE
    DEVICE = torch.device(args.device)
    if DEVICE.type == "cuda" and not torch.cuda.is_available():
        raise SystemExit(f"--device {args.device}: CUDA is not available on this machine")
    info = dict(machine_info(), **{"torch threads": str(torch.get_num_threads())})
    cols = [
        "raw dynamics",
        "env",
        "env + SAS (TransformedEnv)",
        "env + SAS (fused)",
        "fused, training keys",
    ]
    if args.collector:
        cols += ["env + SAS (fused), Collector"]
    if args.compile:
        cols.insert(1, "raw, torch.compile")
        cols.insert(cols.index("env + SAS (fused)") + 1, "fused, compiled step")
        cols.insert(cols.index("fused, training keys") + 1, "training keys, compiled step")
    cols += ["fused, time-first stack", "SAS math, plain loop"]
    if args.compile:
        cols.append("SAS math, plain loop, compiled")
    global CLOCK
    clock = args.clock
    if clock == "auto":  # the CPU clock only where it measures the run: one thread, no GPU
        clock = "cpu" if DEVICE.type == "cpu" and torch.get_num_threads() == 1 else "wall"
    CLOCK = CLOCKS[clock]
    results: dict[int, dict[str, tuple[float, float]]] = {}
    ratios: dict[int, dict[str, float]] = {}
    compile_s = None
    for n in args.sizes:
        steps = max(10, round(DEFAULT_STEPS.get(n, 300) * args.steps_scale))
        active = {c: make_runner(c, n, steps) for c in cols}
        seconds, first = interleaved(active, args.repeats)
        results[n] = {c: rate(n, steps, seconds[c]) for c in active}
        plain = seconds["SAS math, plain loop"]
        ratios[n] = {c: paired_ratio(seconds[c], plain) for c in active}
        compiled = [first[c] for c in active if "compile" in c]
        if compiled:
            compile_s = max(compile_s or 0.0, *compiled)
        print(
            f"{n:>6} envs x {steps} steps: "
            + ", ".join(f"{k} {fmt(v[0])}" for k, v in results[n].items())
        )

    lines = [
        "Env-steps per second, in millions: best of "
        f"{args.repeats} runs (median in brackets), the columns timed in interleaved "
        f"rounds by the {clock} clock; the ratios to the plain loop are medians over the "
        "rounds of the two measured side by side. Fixed action, "
        "`env.rollout(n_steps, policy, break_when_any_done=False)` for the env columns; "
        "`quadrl.dynamics.integrate` in a Python loop for the raw column; the Collector "
        'column gathers `frames_per_batch = envs x steps` per batch; "fused" is the SAS law '
        "inside the env step (`QuadrotorAttitudeEnv.fuse_sas`, the training default, the same "
        'numbers as the transform); "training keys" is the fused env as training builds it, '
        "without the entries the step never reads back (`info_keys=False`: no "
        "`arm_length`, `applied_action` and fixed `desired_attitude`, the same numbers "
        'otherwise); "compiled step" adds `env.compile` (the step\'s '
        "arithmetic through `torch.compile`, compiled in the warm-up run); "
        '"time-first stack" is the fused env in `rollout`\'s own '
        "loop with the result stacked (T, N) instead of (N, T); "
        '"plain loop" is the SAS env\'s arithmetic without TensorDict or TorchRL.',
        "",
        md_table(
            ["envs", *cols],
            [[n, *(f"{fmt(r[c][0])} ({fmt(r[c][1])})" for c in cols)] for n, r in results.items()],
            ["right"] * (len(cols) + 1),
        ),
        "",
        machine_line(info)
        + (
            " glibc malloc kept freed memory (`--keep-freed-memory`)."
            if args.keep_freed_memory
            else ""
        ),
    ]
    if compile_s is not None:
        lines.append(f"First `torch.compile` call (compilation included): up to {compile_s:.1f} s.")
    lines += ["", *goal_lines(results, ratios)]
    cmd = " ".join(["python scripts/bench_env.py", *(sys.argv[1:] if argv is None else argv)])
    lines += ["", f"Command: `{cmd}`"]
    if args.breakdown:
        lines += [
            "",
            "Pieces of one SAS step at 4096 envs (ms, best of 9):",
            "",
            md_table(
                ["piece", "ms"],
                [[name, f"{ms:.3f}"] for name, ms in breakdown(4096, 100)],
                ["left", "right"],
            ),
        ]
    if args.profile:
        groups, top = profile_by_package(4096, 100)
        lines += [
            "",
            "cProfile of a 100-step SAS rollout at 4096 envs, self time by package (ms/step):",
            "",
        ]
        lines.append(
            md_table(
                ["package", "ms/step"], [[g, f"{ms:.3f}"] for g, ms in groups], ["left", "right"]
            )
        )
        lines += ["", "Top functions by self time:", "", "```", *top, "```"]
    return publish(lines, args.write, SECTION, "bench_env.py")
