"""Resume where it matters: episodes end after the resume point, and the resumed run equals
the uninterrupted one in weights, loss state, optimiser state, every stream the checkpoint
carries and every CSV (timing columns excepted).

Short episodes (0.3 s = 15 steps, two per env per iteration), a crashing variant (PPO
without SAS, random initial policy) and a per-env random arm length make every piece of
resume state matter: the env generator draws new starts and airframes at each reset, the
episode window fills with episodes finished after the resume point, and the collector's
carrier holds envs mid-episode.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from quadrl import keys
from quadrl.checkpoint import load_checkpoint
from quadrl.training.loop import train
from quadrl.training.run import prepare

ROOT = Path(__file__).resolve().parents[2]
# wall-clock scalars: the only ones allowed to differ between two runs of the same config
TIMING = {"fps.csv", "update_time_s.csv"}

RESUME = [
    "logger=csv",
    "progress=false",
    "eval.enabled=false",
    "torch_threads=1",
    "env.num_envs=16",
    "collector.frames_per_batch=512",
    "collector.total_frames=3072",  # 6 iterations
    "checkpoint.every_iters=1",
    "env.episode_length_s=0.3",
    "env.randomize_arm_length=[0.2,0.6]",
    "algo.num_epochs=2",
]


def csvs(run_dir: Path) -> dict[str, str]:
    """Every scalar CSV of a run except the timing ones, by file name."""
    folder = run_dir / "logs" / "train" / "scalars"
    files = {f.name: f.read_text() for f in sorted(folder.glob("*.csv"))}
    assert files, f"no CSVs under {folder}"
    return {k: v for k, v in files.items() if k not in TIMING}


def assert_same_state(a: object, b: object, where: str = "") -> None:
    """Equal nested checkpoint contents: tensors bit for bit, containers element-wise."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and torch.equal(a, b), where
    elif isinstance(a, dict) or hasattr(a, "keys"):
        assert set(a.keys()) == set(b.keys()), where  # type: ignore[union-attr]
        for k in list(a.keys()):  # a TensorDict iterates over its batch, not its keys
            assert_same_state(a[k], b[k], f"{where}/{k}")  # type: ignore[index]
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where  # type: ignore[arg-type]
        for i, (x, y) in enumerate(zip(a, b, strict=True)):  # type: ignore[call-overload]
            assert_same_state(x, y, f"{where}[{i}]")
    else:
        assert a == b, (where, a, b)


def assert_same_run(full: Path, part: Path) -> None:
    f, p = load_checkpoint(full), load_checkpoint(part)
    # TorchRL's collector numbers trajectories from its own counter, which restarts with a
    # new collector; the ids label episodes for split_trajs (off here) and reach no loss
    ids = ("collector", "traj_ids")
    for ckpt in (f, p):
        ckpt["carrier"] = ckpt["carrier"].exclude(ids)
        if ckpt["reuse"] is not None:  # the kept batches carry them too
            ckpt["reuse"]["batches"] = [b.exclude(ids) for b in ckpt["reuse"]["batches"]]
    for key in (
        "iteration",
        "frames",
        "actor",
        "loss",
        "optimizer",
        "carrier",
        "env_transform",
        "env",  # the env's generator and per-env parameters
        "torch_rng",
        "episodes",
        "reuse",
        "lr_schedule",
    ):
        assert_same_state(f[key], p[key], key)
    assert csvs(full) == csvs(part)


@pytest.mark.parametrize("algo", ["ppo", "ppo_dwc_pd"])
def test_resumed_run_equals_the_uninterrupted_one(compose_cfg, tmp_path, algo):
    typed, container, _ = prepare(compose_cfg(*RESUME, f"algo={algo}"))
    full = train(typed, tmp_path / "full", container)
    train(typed, tmp_path / "part", container, max_iterations=3)
    assert load_checkpoint(tmp_path / "part")["iteration"] == 3
    resume = f"resume={tmp_path / 'part'}"
    typed2, container2, run_dir = prepare(compose_cfg(*RESUME, f"algo={algo}", resume), [resume])
    rest = train(typed2, run_dir, container2)
    assert [r["iteration"] for r in rest.history] == [4, 5, 6]
    # the resumed iterations end episodes (of new starts on new airframes) and, without
    # SAS, crash some: the env generator and the episode window are exercised
    assert all(r["episodes"] >= typed.env.num_envs for r in full.history[3:])
    if algo == "ppo":
        assert any(r["crash_fraction"] > 0 for r in full.history[3:])
    arms = load_checkpoint(tmp_path / "full")["env"]["params"]["arm_length"]
    assert len(set(arms.tolist())) == typed.env.num_envs  # drawn per env
    assert_same_run(tmp_path / "full", tmp_path / "part")


class SimulatedCrashError(RuntimeError):
    pass


def test_crash_after_logging_resumes_without_duplicate_rows(compose_cfg, tmp_path):
    # the callback runs after an iteration's stats are logged and before its checkpoint:
    # raising there is a crash that leaves the CSVs one iteration ahead of the checkpoint
    typed, container, _ = prepare(compose_cfg(*RESUME, "algo=ppo"))
    train(typed, tmp_path / "full", container)

    def crash_at_3(stats, actor):
        if stats["iteration"] == 3:
            raise SimulatedCrashError

    with pytest.raises(SimulatedCrashError):
        train(typed, tmp_path / "part", container, callback=crash_at_3)
    assert load_checkpoint(tmp_path / "part")["iteration"] == 2
    rows = (tmp_path / "part" / "logs/train/scalars/loss_critic.csv").read_text().split()
    assert len(rows) == 3  # logged past the checkpoint
    resume = f"resume={tmp_path / 'part'}"
    typed2, container2, run_dir = prepare(compose_cfg(*RESUME, "algo=ppo", resume), [resume])
    train(typed2, run_dir, container2)
    assert_same_run(tmp_path / "full", tmp_path / "part")


def test_killed_run_resumes_to_the_uninterrupted_result(compose_cfg, tiny, tmp_path):
    """SIGKILL a training process after its first checkpoint, resume it, and compare it
    with the same config trained without interruption."""
    run_dir = tmp_path / "run"
    overrides = [*tiny, "algo=ppo", "collector.total_frames=40960"]
    args = [sys.executable, str(ROOT / "scripts" / "train.py"), *overrides]
    env = {**os.environ, "WANDB_MODE": "disabled"}
    proc = subprocess.Popen(
        [*args, f"hydra.run.dir={run_dir}"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    ckpt = run_dir / "checkpoint.pt"
    deadline = time.time() + 120
    while not ckpt.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert ckpt.exists()
    killed_at = load_checkpoint(ckpt)["iteration"]
    assert killed_at < 20, "the run finished before it could be killed"
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "train.py"),
            f"resume={run_dir}",
            f"hydra.run.dir={tmp_path / 'resume_invocation'}",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    final = load_checkpoint(ckpt)
    assert final["iteration"] == 20 and final["frames"] == 40960
    typed, container, _ = prepare(compose_cfg(*overrides))
    train(typed, tmp_path / "uninterrupted", container)
    assert_same_run(tmp_path / "uninterrupted", run_dir)


def test_batch_reuse_resumes_to_the_uninterrupted_run(compose_cfg, tmp_path):
    # DISC's regime keeps old batches for the next iterations' minibatches (and normalises
    # observations and rewards): the checkpoint carries the reuse buffer, so the resumed
    # iterations train on the same old batches as the uninterrupted run
    disc = [*RESUME, "algo=ppo_dwc", "regime=disc", "algo.num_minibatches=4"]
    disc += ["env.num_envs=16", "collector.frames_per_batch=512"]  # after the regime's values
    typed, container, _ = prepare(compose_cfg(*disc))
    full = train(typed, tmp_path / "full", container)
    assert full.history[-1]["reused_batches"] >= 3
    train(typed, tmp_path / "part", container, max_iterations=3)
    assert len(load_checkpoint(tmp_path / "part")["reuse"]["batches"]) == 3
    resume = f"resume={tmp_path / 'part'}"
    typed2, container2, run_dir = prepare(compose_cfg(*disc, resume), [resume])
    rest = train(typed2, run_dir, container2)
    assert [r["reused_batches"] for r in rest.history] == [
        r["reused_batches"] for r in full.history[3:]
    ]
    assert_same_run(tmp_path / "full", tmp_path / "part")


def resume_from_rewritten(compose_cfg, tmp_path: Path, algo: str, rewrite) -> Path:
    """Train ``full`` (6 iterations) and ``part`` (3), pass part's checkpoint payload
    through ``rewrite`` (an older layout), resume part from it, and compare it with full;
    returns part's checkpoint path."""
    typed, container, _ = prepare(compose_cfg(*RESUME, f"algo={algo}"))
    train(typed, tmp_path / "full", container)
    train(typed, tmp_path / "part", container, max_iterations=3)
    ckpt = tmp_path / "part" / "checkpoint.pt"
    torch.save(rewrite(torch.load(ckpt, weights_only=False)), ckpt)
    resume = f"resume={tmp_path / 'part'}"
    typed2, container2, run_dir = prepare(compose_cfg(*RESUME, f"algo={algo}", resume), [resume])
    train(typed2, run_dir, container2)
    assert_same_run(tmp_path / "full", tmp_path / "part")
    return ckpt


def test_a_format_1_checkpoint_resumes_as_before(compose_cfg, tmp_path):
    # the layout before TrainState: env state as env_params / env_rng, the episode window
    # as a tuple, no "format" entry; resuming from it gives the uninterrupted run
    def format_1(payload):
        env = payload.pop("env")
        payload["env_params"], payload["env_rng"] = env["params"], env["generator"]
        episodes = payload["episodes"]
        payload["episodes"] = (episodes["returns"], episodes["lengths"], episodes["crashed"])
        for key in ("format", "reuse"):
            del payload[key]
        return payload

    ckpt = resume_from_rewritten(compose_cfg, tmp_path, "ppo", format_1)
    assert load_checkpoint(ckpt)["format"] == 2  # rewritten in the current layout


def test_a_checkpoint_of_a_functional_loss_resumes_as_before(compose_cfg, tmp_path):
    # the losses trained functional (TorchRL's default) before issue 8's last update-path
    # change: the loss entry names the networks' parameters actor_network_params.* and
    # critic_network_params.*; such a checkpoint resumes to the uninterrupted run
    def functional(payload):
        old = {}
        for key, value in payload["loss"].items():
            for net in ("actor_network.", "critic_network."):
                if key.startswith(net):
                    key = net[:-1] + "_params." + key[len(net) :]
            old[key] = value
        assert sum(k.startswith("critic_network_params.") for k in old) >= 2
        payload["loss"] = old
        return payload

    resume_from_rewritten(compose_cfg, tmp_path, "ppo_dwc_pd", functional)


def test_the_episode_window_carries_episodes_from_before_the_resume(compose_cfg, tmp_path):
    # 1 s = 50-step episodes, 32 steps per iteration: the first episodes end in iteration
    # 2, the next ones in iteration 4, so iteration 3 (the first after a resume at 2) logs
    # statistics of a window that holds only episodes finished before the resume
    overrides = [*RESUME, "algo=ppo_dwc_pd", "env.episode_length_s=1.0"]
    typed, container, _ = prepare(compose_cfg(*overrides))
    full = train(typed, tmp_path / "full", container)
    assert full.history[2]["episodes"] < typed.env.num_envs
    assert "return_mean" in full.history[2]
    train(typed, tmp_path / "part", container, max_iterations=2)
    resume = f"resume={tmp_path / 'part'}"
    typed2, container2, run_dir = prepare(compose_cfg(*overrides, resume), [resume])
    rest = train(typed2, run_dir, container2)
    assert rest.history[0]["return_mean"] == full.history[2]["return_mean"]
    assert_same_run(tmp_path / "full", tmp_path / "part")


def test_robust_env_with_history_resumes_to_the_uninterrupted_run(compose_cfg, tiny, tmp_path):
    # env=robust: CatFrames history (4 frames), rotor lag, a one-step delay line, sensor
    # noise and bias, constant and impulse torques, every field randomised per env, the
    # action-rate penalty's previous command. 0.5 s = 25-step episodes and crashes (PPO
    # without SAS) put the resume point (step 64) mid-episode for every env, with a history
    # of four frames of the current episode, and redraw airframes after the resume.
    overrides = [*tiny, "env=robust", "algo=ppo", "env.episode_length_s=0.5"]
    typed, container, _ = prepare(compose_cfg(*overrides))
    full = train(typed, tmp_path / "full", container)
    assert any(r["crash_fraction"] > 0 for r in full.history[2:])
    train(typed, tmp_path / "part", container, max_iterations=2)
    part = load_checkpoint(tmp_path / "part")
    assert part["iteration"] == 2
    # what the resume must restore is in the checkpoint, and not a fresh reset's value
    carrier, n = part["carrier"], typed.env.num_envs
    hover = torch.full((n, 4), 0.5)
    for key in (keys.ROTOR_SPEED, keys.COMMANDED_ACTION, keys.COMMAND_BUFFER):
        assert not torch.allclose(carrier[key].reshape(n, -1, 4)[:, 0].square(), hover), key
    for key in (keys.SENSOR_BIAS, keys.DISTURBANCE_TORQUE):
        assert carrier[key].abs().min() > 0, key
    history = part["env_transform"]["transforms.0._cat_buffers_observation"]
    frames = history.reshape(n, typed.env.history, -1)
    assert history.shape == carrier[keys.OBSERVATION].shape == (n, 40)
    # four different frames in most envs (an env that has just crashed and reset repeats
    # its first one)
    assert (frames[:, 0] != frames[:, -1]).any(-1).double().mean() > 0.5
    assert len(set(part["env"]["params"]["motor_tau_rise"].tolist())) == n  # drawn per env
    resume = f"resume={tmp_path / 'part'}"
    typed2, container2, run_dir = prepare(compose_cfg(*overrides, resume), [resume])
    rest = train(typed2, run_dir, container2)
    assert [r["iteration"] for r in rest.history] == [3, 4]
    assert_same_run(tmp_path / "full", tmp_path / "part")
