"""quadrl's training loop vs TorchRL's PPOTrainer path (quadrl.integrations): the measurements
behind docs/architecture.md ("Training loop: quadrl's loop vs TorchRL's trainer").

1. Frames and wall-clock to scripts/bench_train.py's threshold, same seeds and settings
   (``algo=ppo_dwc``, conf defaults, learning-rate decay over the benchmark's schedule),
   evaluation every iteration excluded from the wall-clock; runs interleaved.
2. Steady-state frames/s over ``--iters`` iterations without evaluation, interleaved
   repeats; the load average is recorded next to every run.
3. Resume after ``kill -9``: a child process trains, is killed with SIGKILL after its
   ``--kill-after``-th checkpoint is on disk (mid-iteration), a second child resumes it;
   its final weights are compared with an uninterrupted child's. For the trainer path also
   without quadrl's :class:`~quadrl.integrations.ExactResumeState` (TorchRL's checkpoint
   alone).
4. What each logs (keys) and checkpoint size.

Usage:
    python scripts/compare_trainer.py --seeds 3 --repeats 3      # ~10 min on 2 loaded cores
    python scripts/compare_trainer.py --quick
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repo root: benchmarks/
from benchmarks import runs, threshold  # noqa: E402  (threshold, evaluator, config composition)
from quadrl.config import register_configs  # noqa: E402
from quadrl.integrations.torchrl_trainer import make_ppo_trainer  # noqa: E402
from quadrl.results.machine import load_average  # noqa: E402
from quadrl.rundir import RunDir  # noqa: E402
from quadrl.training import loop  # noqa: E402

register_configs()
ALGO = "algo=ppo_dwc"
RESUME_SETTINGS = [
    "algo=ppo_dwc_pd",
    "env.num_envs=256",
    "collector.frames_per_batch=8192",
    "collector.total_frames=98304",  # 12 iterations
    "checkpoint.every_iters=2",
    "env.randomize_arm_length=[0.2,0.6]",  # per-env airframes resampled at resets
    "env.episode_length_s=1.0",
]


def load() -> str:
    return load_average()


# ---------------------------------------------------------------- threshold
def threshold_run(path: str, seed: int, cap: int) -> dict[str, Any]:
    cfg, container = runs.compose_cfg(
        [ALGO, f"seed={seed}", f"collector.total_frames={runs.SCHEDULE}"]
    )
    watch = runs.Watch(threshold.Evaluator(cfg), threshold.base_pass, 1, cap, runs.quadrl_policy)
    before = load()
    with tempfile.TemporaryDirectory() as run_dir:
        watch.t0 = time.perf_counter()
        if path == "loop":
            loop.train(cfg, run_dir, container, callback=watch)
        else:
            trainer = make_ppo_trainer(cfg)
            it = [0]

            def step() -> None:
                it[0] += 1
                stats = {"frames": trainer.collected_frames, "iteration": it[0]}
                if watch(stats, trainer.loss_module.actor_network):
                    trainer.request_stop("threshold or cap")

            trainer.register_op("post_steps", step)
            trainer.train()
    return {**watch.result(), "load": f"{before} -> {load()}"}


# ---------------------------------------------------------------- throughput
def throughput_run(path: str, iters: int, warmup: int = 2) -> dict[str, Any]:
    cfg, container = runs.compose_cfg([ALGO, "collector.total_frames=100000000"])
    marks: list[float] = []
    cpu: list[float] = []  # process CPU time: far less sensitive to other processes' load
    before = load()
    with tempfile.TemporaryDirectory() as run_dir:
        if path == "loop":

            def cb(stats, actor) -> bool:
                marks.append(time.perf_counter())
                cpu.append(time.process_time())
                return len(marks) >= warmup + iters + 1

            loop.train(cfg, run_dir, container, callback=cb)
        else:
            trainer = make_ppo_trainer(cfg)

            def mark() -> None:
                marks.append(time.perf_counter())
                cpu.append(time.process_time())
                if len(marks) >= warmup + iters + 1:
                    trainer.request_stop("done")

            trainer.register_op("post_steps", mark)
            trainer.train()
    fpb = cfg.collector.frames_per_batch
    per_iter = [b - a for a, b in zip(marks[warmup:], marks[warmup + 1 :], strict=False)]
    per_iter_cpu = [b - a for a, b in zip(cpu[warmup:], cpu[warmup + 1 :], strict=False)]
    return {
        "fps": fpb / statistics.median(per_iter),
        "cpu_fps": fpb / statistics.median(per_iter_cpu),
        "load": f"{before} -> {load()}",
    }


# ---------------------------------------------------------------- kill -9 resume
def child(path: str, run_dir: str, resume: bool, exact: bool, out: str) -> None:
    """Train (or resume) RESUME_SETTINGS into ``run_dir``; save the final loss state."""
    torch.set_num_threads(1)
    cfg, container = runs.compose_cfg(RESUME_SETTINGS)
    if path == "loop":
        if resume:
            cfg.resume = str(RunDir(run_dir).checkpoint)
        loop.train(cfg, run_dir, container)
        state = torch.load(RunDir(run_dir).checkpoint, weights_only=False)["loss"]
    else:
        trainer = make_ppo_trainer(cfg, run_dir, exact_resume=exact)
        if resume:
            trainer.load_from_file(Path(run_dir) / "checkpoints")
        trainer.train()
        state = trainer.loss_module.state_dict()
    torch.save(state, out)


def _spawn(path: str, run_dir: Path, resume: bool, exact: bool, out: Path) -> subprocess.Popen:
    cmd = [sys.executable, __file__, "--child", path, "--run-dir", str(run_dir), "--out", str(out)]
    cmd += ["--resume"] if resume else []
    cmd += [] if exact else ["--no-exact"]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _checkpoints(path: str, run_dir: Path) -> int:
    """How many checkpoints the child has written so far (from its iteration counter)."""
    if path == "loop":
        f = RunDir(run_dir).checkpoint
        if not f.is_file():
            return 0
        try:
            return int(torch.load(f, weights_only=False)["iteration"]) // 2
        except Exception:  # being replaced right now
            return 0
    frames_per_ckpt = 8192 * 2  # RESUME_SETTINGS: frames_per_batch x checkpoint.every_iters
    steps = [int(p.name.split("-")[-1]) for p in (run_dir / "checkpoints").glob("checkpoint-*")]
    return max(steps, default=0) // frames_per_ckpt


def resume_check(path: str, kill_after: int, exact: bool = True) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        tmp_p = Path(tmp)
        full_out, cut_out = tmp_p / "full.pt", tmp_p / "cut.pt"
        proc = _spawn(path, tmp_p / "full", False, exact, full_out)
        assert proc.wait() == 0, f"{path}: uninterrupted child failed"
        proc = _spawn(path, tmp_p / "cut", False, exact, cut_out)
        while _checkpoints(path, tmp_p / "cut") < kill_after:
            if proc.poll() is not None:
                raise RuntimeError(f"{path}: child ended before the kill")
            time.sleep(0.05)
        time.sleep(0.3)  # mid-iteration, past the checkpoint
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        killed_at = _checkpoints(path, tmp_p / "cut")
        proc = _spawn(path, tmp_p / "cut", True, exact, cut_out)
        assert proc.wait() == 0, f"{path}: resumed child failed"
        a = torch.load(full_out, weights_only=False)
        b = torch.load(cut_out, weights_only=False)
        same = a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
        diff = max(float((a[k].float() - b[k].float()).abs().max()) for k in a)
        size = _size(tmp_p / "cut", path)
    return {"same": same, "max_abs_diff": diff, "killed_after_ckpt": killed_at, "ckpt_mb": size}


def _size(run_dir: Path, path: str) -> float:
    if path == "loop":
        files = [RunDir(run_dir).checkpoint]
    else:
        latest = sorted((run_dir / "checkpoints").glob("checkpoint-*"))[-1]
        files = [p for p in latest.rglob("*") if p.is_file()]
    return sum(p.stat().st_size for p in files) / 1e6


# ---------------------------------------------------------------- logs
def logged_keys() -> dict[str, list[str]]:
    cfg, container = runs.compose_cfg([ALGO, "collector.total_frames=65536"])
    with tempfile.TemporaryDirectory() as run_dir:
        result = loop.train(cfg, run_dir, container)
    trainer = make_ppo_trainer(cfg)
    trainer.train()
    return {"loop": sorted(result.history[-1]), "trainer": sorted(trainer._log_dict)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--iters", type=int, default=10)
    ap.add_argument("--cap", type=int, default=3_000_000)
    ap.add_argument("--kill-after", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--skip-resume", action="store_true")
    ap.add_argument("--skip-threshold", action="store_true")
    ap.add_argument("--child", choices=["loop", "trainer"])
    ap.add_argument("--run-dir")
    ap.add_argument("--out")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--no-exact", action="store_true")
    args = ap.parse_args()
    if args.child:
        child(args.child, args.run_dir, args.resume, not args.no_exact, args.out)
        return
    torch.set_num_threads(1)
    if args.quick:
        args.seeds, args.repeats, args.iters = 1, 1, 4
    print(f"# compare_trainer, torch threads 1, nproc {os.cpu_count()}, load {load()}")
    print(f"command: {' '.join(sys.argv)}\n")

    print("## Resume after kill -9 (final weights vs an uninterrupted run)")
    for path, exact in (("loop", True), ("trainer", True), ("trainer", False)):
        if args.skip_resume:
            break
        r = resume_check(path, args.kill_after, exact)
        label = path if path == "loop" else f"trainer{'' if exact else ' (TorchRL state only)'}"
        print(f"{label}: {r}", flush=True)

    print("\n## Frames / wall-clock to the threshold (ppo_dwc)")
    for seed in range(0 if args.skip_threshold else args.seeds):
        for path in ("loop", "trainer"):
            r = threshold_run(path, seed, args.cap)
            hit = r["hit"] or {}
            print(
                f"seed {seed} {path}: frames {hit.get('frames', 'miss')}, wall {hit.get('wall_s')}"
                f" s, fps {r['fps']:.0f}, load {r['load']}",
                flush=True,
            )

    print("\n## Steady-state frames/s (no evaluation), interleaved")
    fps: dict[str, list[float]] = {"loop": [], "trainer": []}
    cpu_fps: dict[str, list[float]] = {"loop": [], "trainer": []}
    for rep in range(args.repeats):
        for path in ("loop", "trainer") if rep % 2 == 0 else ("trainer", "loop"):
            r = throughput_run(path, args.iters)
            fps[path].append(r["fps"])
            cpu_fps[path].append(r["cpu_fps"])
            print(
                f"repeat {rep} {path}: {r['fps']:.0f} frames/s wall, {r['cpu_fps']:.0f} frames "
                f"per CPU-s, load {r['load']}",
                flush=True,
            )
    for label, d in (("wall", fps), ("CPU", cpu_fps)):
        ratios = [t / lo for t, lo in zip(d["trainer"], d["loop"], strict=True)]
        print(f"{label}: trainer / loop per repeat: {[round(x, 3) for x in ratios]}")
        print(f"{label}: median trainer / loop: {statistics.median(ratios):.3f}")

    print("\n## Logged keys")
    for path, names in logged_keys().items():
        print(f"{path}: {names}")


if __name__ == "__main__":
    main()
