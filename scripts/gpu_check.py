"""One prepared check of the CUDA path: gpu tests, env throughput, time to threshold.

On a machine with a CUDA device (``--device cuda``, the default) it runs, within about
``--budget-s`` seconds (default 450, under 8 minutes):

1. the ``gpu``-marked tests (``pytest -m gpu``): CUDA training/evaluation and the absence
   of host syncs in the per-step path;
2. ``scripts/bench_env.py`` (:mod:`benchmarks.env`) at 4096-262144 envs on the device (raw
   dynamics, SAS env through ``TransformedEnv`` and fused, the Collector, the plain-torch
   loop);
3. ``ppo`` and ``ppo_dwc_pd`` trained on the device to the threshold of
   ``scripts/bench_train.py`` (:mod:`benchmarks.threshold`; one seed each by default,
   capped);

and writes the results between its markers in ``docs/benchmarks.md``. With ``--device cpu``
the same steps run at small sizes (the test suite runs it so: it is not dead code); the
gpu tests then skip. A step that would start past the budget is skipped and said so.

Usage:
    python scripts/gpu_check.py                       # on the GPU machine
    python scripts/gpu_check.py --device cpu --quick  # smoke test, ~1-2 min on 2 cores
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
sys.path.insert(0, str(ROOT))  # benchmarks/

from benchmarks import runs, threshold  # noqa: E402
from benchmarks.doc import publish  # noqa: E402
from quadrl.config import register_configs  # noqa: E402
from quadrl.results.machine import load_average  # noqa: E402

SECTION = "## GPU check"
GPU_SIZES = (4096, 16384, 65536, 262144)


def _env() -> dict[str, str]:
    env = dict(os.environ, WANDB_MODE="disabled", MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def run_gpu_tests(timeout_s: float) -> tuple[str, bool]:
    cmd = [sys.executable, "-m", "pytest", "-n", "0", "-m", "gpu", "-q", "-p", "no:cacheprovider"]
    proc = subprocess.run(
        cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=timeout_s
    )
    lines = [ln for ln in proc.stdout.strip().splitlines() if ln.strip()]
    summary = lines[-1] if lines else proc.stderr.strip()[-300:]
    # exit 5: nothing collected/run (all skipped counts as success for pytest itself)
    return summary.strip("= "), proc.returncode in (0, 5)


def run_env_bench(device: str, sizes: list[int], repeats: int, scale: float, timeout_s: float):
    cmd = [
        sys.executable,
        str(SCRIPTS / "bench_env.py"),
        "--device",
        device,
        "--threads",
        "1",
        "--collector",
        "--repeats",
        str(repeats),
        "--steps-scale",
        str(scale),
        "--sizes",
        *map(str, sizes),
    ]
    proc = subprocess.run(
        cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=timeout_s
    )
    if proc.returncode != 0:
        raise RuntimeError(f"bench_env.py failed:\n{proc.stderr[-2000:]}")
    out = proc.stdout
    start = out.find("Env-steps per second")
    return out[start:].strip() if start >= 0 else out.strip()


def run_threshold(
    device: str, variant: str, seed: int, cap: int, extra: list[str], every: int
) -> dict:
    register_configs()
    cfg0, _ = runs.compose_cfg([f"algo={variant}", f"device={device}", *extra])
    pd = threshold.pd_reference(cfg0) if variant.endswith("_pd") else {}
    ov = [f"algo={variant}", f"device={device}", "torch_threads=1", *extra]
    return runs.run_quadrl(ov, seed, cap=cap, every=every, passes=threshold.passes_for(variant, pd))


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--quick", action="store_true", help="small sizes and caps (smoke test)")
    ap.add_argument("--sizes", type=int, nargs="+", default=None)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--cap", type=float, default=None, help="frames after which a run misses")
    ap.add_argument("--budget-s", type=float, default=450.0)
    ap.add_argument("--write", default=None, help="default docs/benchmarks.md on CUDA")
    ap.add_argument("--no-tests", action="store_true", help="skip step 1")
    args = ap.parse_args()
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise SystemExit(f"--device {args.device}: CUDA is not available on this machine")
    on_gpu = device.type == "cuda"
    small = args.quick or not on_gpu
    sizes = args.sizes or ([64, 256] if small else list(GPU_SIZES))
    cap = int(args.cap or (8192 if args.quick else 3e5 if small else 3e6))
    extra = ["env.num_envs=64", "collector.frames_per_batch=2048"] if small else []
    write = args.write or (str(ROOT / "docs" / "benchmarks.md") if on_gpu else None)
    t0 = time.perf_counter()

    def left() -> float:
        return args.budget_s - (time.perf_counter() - t0)

    lines: list[str] = []
    name = torch.cuda.get_device_name(device) if on_gpu else "CPU (no CUDA: gpu tests skip)"
    lines.append(
        f"Device: {args.device} ({name}); torch {torch.__version__}; load average "
        f"at start {load_average()}."
    )
    if args.no_tests:
        lines.append("gpu-marked tests: not run (--no-tests).")
    else:
        summary, ok = run_gpu_tests(max(30.0, 0.3 * left()))
        lines.append(f"gpu-marked tests (`pytest -m gpu`): {summary}{'' if ok else ' (FAILED)'}.")
        print(lines[-1], flush=True)
    lines.append("")
    if left() > 30:
        block = run_env_bench(
            args.device, sizes, 1 if small else 3, 0.1 if small else 1.0, max(30.0, 0.5 * left())
        )
        lines += [block, ""]
        print(block, flush=True)
    else:
        lines += ["Env benchmark: skipped (budget spent).", ""]
    rows = [
        "| run | seed | reached | wall s | M frames | frames/s |",
        "|---|---:|---|---:|---:|---:|",
    ]
    for variant in ("ppo", "ppo_dwc_pd"):
        for seed in range(args.seeds):
            if left() < 20:
                rows.append(f"| {variant} | {seed} | skipped (budget spent) | | | |")
                continue
            with tempfile.TemporaryDirectory():
                # the SAS run needs millions of frames: evaluate less often (budget)
                every = 1 if small or variant == "ppo" else 4
                r = run_threshold(args.device, variant, seed, cap, extra, every)
            hit = r["hit"]
            wall = f"{hit['wall_s']:.1f}" if hit else "-"
            frames = f"{hit['frames'] / 1e6:.2f}" if hit else f"miss at {r['frames'] / 1e6:.2f}"
            rows.append(
                f"| {variant} | {seed} | {'yes' if hit else 'no'} | {wall} | {frames} | "
                f"{r['fps'] / 1e3:.0f} k |"
            )
            print(rows[-1], flush=True)
    lines += [
        f"Time to the threshold of `scripts/bench_train.py` on {args.device} (cap "
        f"{cap / 1e6:g} M frames{', ' + ' '.join(extra) if extra else ''}; evaluated every "
        f"{'iteration' if small else 'iteration (ppo) / 4 iterations (ppo_dwc_pd)'}, "
        "evaluation excluded from the wall-clock):",
        "",
        *rows,
        "",
        f"Total {time.perf_counter() - t0:.0f} s. Command: "
        f"`python scripts/gpu_check.py {' '.join(sys.argv[1:])}`",
    ]
    publish(lines, write, SECTION, "gpu_check.py")


if __name__ == "__main__":
    main()
