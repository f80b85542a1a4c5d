"""cProfile of steady-state ``ppo`` iterations, grouped by where the time goes (the
speed-ups it found are library code now: GAE without vmap, the lean losses and the
collection policy)."""

from __future__ import annotations

import cProfile
import pstats
import tempfile
from collections import defaultdict
from pathlib import Path

from benchmarks.runs import compose_cfg
from quadrl.training import loop

# (label, file suffix, function name): phases of one iteration, cumulative time
PHASES = (
    ("collection (Collector rollout)", "collectors/_single.py", "rollout"),
    ("  env step + reset (TorchRL step_and_maybe_reset)", "envs/common.py", "step_and_maybe_reset"),
    ("update epochs (loop.ppo_epochs; not GAE)", "quadrl/training/loop.py", "ppo_epochs"),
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
