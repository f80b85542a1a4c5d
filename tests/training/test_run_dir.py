"""Run-dir ownership, resume rules, divergence guard and stray files, in process.

The script-level behaviour (exit codes, sweeps, concurrent processes) is in
``test_scripts_reliability.py``; these tests drive :func:`quadrl.training.run.run` directly.
"""

from __future__ import annotations

import logging

import pytest
import torch

from quadrl.checkpoint import load_checkpoint
from quadrl.errors import CheckpointError, ConfigError, DataError, RunDirError
from quadrl.policies import load_policy
from quadrl.rundir import RunDir
from quadrl.training.logger import truncate_csv
from quadrl.training.run import prepare, run

CSV = "logs/train/scalars/loss_critic.csv"


def _steps(run_dir, name="loss_critic"):
    text = (run_dir / f"logs/train/scalars/{name}.csv").read_text()
    return [float(line.split(",")[0]) for line in text.split()]


def _values(run_dir, name):
    text = (run_dir / f"logs/train/scalars/{name}.csv").read_text()
    return [float(line.split(",")[1]) for line in text.split()]


def test_a_second_holder_of_a_run_dir_is_refused(tmp_path):
    first = RunDir(tmp_path / "run", RunDir.TRAIN_ARTEFACTS).acquire()
    try:
        with pytest.raises(RunDirError, match="in use by another run"):
            RunDir(tmp_path / "run", RunDir.TRAIN_ARTEFACTS).acquire()
    finally:
        first.release()
    RunDir(tmp_path / "run", RunDir.TRAIN_ARTEFACTS).acquire().release()  # free again once released


def test_fresh_run_into_a_finished_run_dir_is_refused_and_touches_nothing(
    compose_cfg, tiny, tmp_path
):
    cfg = compose_cfg(*tiny, "algo=ppo", "collector.total_frames=4096")
    run(cfg, tmp_path, [])
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    with pytest.raises(RunDirError, match="already holds a run"):
        run(compose_cfg(*tiny, "algo=ppo", "seed=1", "collector.total_frames=4096"), tmp_path, [])
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    assert after == before


def test_rejected_resume_of_a_finished_run_keeps_its_files(compose_cfg, tiny, tmp_path):
    cfg = compose_cfg(*tiny, "algo=ppo", "collector.total_frames=4096")
    run(cfg, tmp_path, [])
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    again = compose_cfg(*tiny, "algo=ppo", "collector.total_frames=4096", f"resume={tmp_path}")
    with pytest.raises(ConfigError, match="already trained 2 iterations"):
        run(again, tmp_path / "hydra_dir", [f"resume={tmp_path}"])
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == before


def test_resume_path_writes_only_into_the_run_it_continues(compose_cfg, tiny, tmp_path, caplog):
    caplog.set_level(logging.INFO)
    part = tmp_path / "part"
    cfg = compose_cfg(*tiny, "algo=ppo")
    typed, container, _ = prepare(cfg)
    from quadrl.training.loop import train

    train(typed, part, container, max_iterations=1)
    (part / "checkpoint.pt.zzz.tmp").write_bytes(b"x" * 1000)  # a write killed mid-way
    hydra_dir = tmp_path / "outputs" / "new"
    hydra_dir.mkdir(parents=True)
    summary = run(compose_cfg(*tiny, "algo=ppo", f"resume={part}"), hydra_dir, [f"resume={part}"])
    assert summary["frames"] == 8192
    assert not hydra_dir.exists(), "the resume left Hydra's dir behind"
    assert not list(part.glob("*.tmp")), "stray temporary checkpoint not removed"
    assert "training ppo" in (part / "train.log").read_text()


def test_resume_accepts_equal_overrides_and_names_the_differing_one(compose_cfg, tiny, tmp_path):
    from quadrl.training.loop import train

    cfg = compose_cfg(*tiny, "algo=ppo", "optim.lr=1e-3")
    typed, container, _ = prepare(cfg)
    train(typed, tmp_path, container, max_iterations=1)
    same = [*tiny, "algo=ppo", "optim.lr=1e-3", "resume=auto"]
    typed2, _, resume_dir = prepare(compose_cfg(*same), same, run_dir=tmp_path)
    assert resume_dir == tmp_path and typed2.optim.lr == 1e-3
    differ = [*tiny, "algo=ppo", "optim.lr=2e-3", "model.hidden=32", "resume=auto"]
    with pytest.raises(
        ConfigError, match=r"optim\.lr=0\.002 \(the run has 0\.001\).*model\.hidden"
    ):
        prepare(compose_cfg(*differ), differ, run_dir=tmp_path)
    with pytest.raises(ConfigError, match="algo="):  # a group override compares its whole node
        prepare(compose_cfg(*tiny, "algo=ppo_dwc", "resume=auto"), ["algo=ppo_dwc"], tmp_path)


def test_resume_auto_starts_fresh_then_skips_a_finished_run(compose_cfg, tiny, tmp_path):
    args = [*tiny, "algo=ppo", "collector.total_frames=4096", "resume=auto"]
    first = run(compose_cfg(*args), tmp_path, args)
    assert first["status"] == "finished" and first["frames"] == 4096
    ckpt = (tmp_path / "checkpoint.pt").read_bytes()
    again = run(compose_cfg(*args), tmp_path, args)
    assert again["status"] == "skipped"
    assert (tmp_path / "checkpoint.pt").read_bytes() == ckpt


def test_larger_budget_continues_the_lr_decay_without_a_jump(compose_cfg, tiny, tmp_path):
    from quadrl.training.loop import train

    cfg = compose_cfg(*tiny, "algo=ppo", "logger.log_every=1")
    typed, container, _ = prepare(cfg)
    train(typed, tmp_path, container, max_iterations=2)  # 2 of 4 iterations
    args = [*tiny, "algo=ppo", "collector.total_frames=16384", f"resume={tmp_path}"]
    run(compose_cfg(*args), tmp_path, args)
    lrs = _values(tmp_path, "lr")
    assert len(lrs) == 8
    lr0 = 3e-4
    # iterations 1-2 on the 4-iteration schedule, then from lr(2) = lr0 / 2 to 0 at iteration 8
    expected = [lr0 * (1 - k / 4) for k in range(2)] + [lr0 / 2 * (1 - j / 6) for j in range(6)]
    assert lrs == pytest.approx(expected, rel=1e-9)
    assert all(b < a for a, b in zip(lrs, lrs[1:], strict=False)), "the rate jumped up"


def test_extending_a_finished_run_versions_its_outputs_or_is_refused(compose_cfg, tiny, tmp_path):
    base = [*tiny, "algo=ppo", "collector.total_frames=4096"]
    annealed = tmp_path / "annealed"
    run(compose_cfg(*base), annealed, [])
    more = [f"resume={annealed}", "collector.total_frames=8192"]
    with pytest.raises(ConfigError, match="decayed to 0"):
        run(compose_cfg(*base, *more), tmp_path / "h", more)

    const = tmp_path / "const"
    run(compose_cfg(*base, "optim.anneal_lr=false"), const, [])
    summary_before = (const / "train_summary.json").read_text()
    ckpt_before = (const / "checkpoint.pt").read_bytes()
    more = [f"resume={const}", "collector.total_frames=8192"]
    run(compose_cfg(*base, "optim.anneal_lr=false", *more), tmp_path / "h2", more)
    kept = const / "versions" / "iter2"
    assert (kept / "train_summary.json").read_text() == summary_before
    assert (kept / "checkpoint.pt").read_bytes() == ckpt_before
    assert load_checkpoint(const)["iteration"] == 4


def test_a_resume_is_checked_against_the_run_it_continues(compose_cfg, tiny, tmp_path, monkeypatch):
    base = [*tiny, "algo=ppo", "collector.total_frames=4096", "optim.anneal_lr=false"]
    const = tmp_path / "const"
    run(compose_cfg(*base), const, [])
    # the documented extension names only the new budget: it must fit the run's batch
    # (2048 frames), not the command's default one (32768)
    more = [f"resume={const}", "collector.total_frames=8192"]
    typed, _, where = prepare(compose_cfg(*more), more)
    assert (typed.collector.frames_per_batch, typed.collector.total_frames) == (2048, 8192)
    assert where == const
    odd = [f"resume={const}", "collector.total_frames=5000"]
    with pytest.raises(ConfigError, match="total_frames=5000 is invalid: .*frames_per_batch=2048"):
        prepare(compose_cfg(*odd), odd)
    # a run stored with a device this machine lacks: refused before the run is touched
    payload = torch.load(const / "checkpoint.pt", weights_only=False)
    payload["config"]["device"] = "cuda"
    torch.save(payload, const / "checkpoint.pt")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    files = {
        p: p.read_bytes() for p in sorted(const.rglob("*")) if p.is_file() and p.name != ".lock"
    }
    with pytest.raises(ConfigError, match="device='cuda' is invalid"):
        run(compose_cfg(*more), tmp_path / "h", more)
    after = {
        p: p.read_bytes() for p in sorted(const.rglob("*")) if p.is_file() and p.name != ".lock"
    }
    assert after == files, "a refused resume changed the run it would continue"


def test_truncated_and_mismatched_checkpoints_give_one_line_errors(compose_cfg, tiny, tmp_path):
    cfg = compose_cfg(*tiny, "algo=ppo", "collector.total_frames=4096")
    run(cfg, tmp_path / "ok", [])
    data = (tmp_path / "ok" / "checkpoint.pt").read_bytes()
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "checkpoint.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="could not be read") as info:
        prepare(compose_cfg(f"resume={bad}"), [f"resume={bad}"])
    assert "\n" not in str(info.value)
    payload = torch.load(tmp_path / "ok" / "checkpoint.pt", weights_only=False)
    payload["actor"] = {k: v[..., :1] for k, v in payload["actor"].items()}
    torch.save(payload, bad / "checkpoint.pt")
    with pytest.raises(CheckpointError, match="does not match its config") as info:
        load_policy(bad)
    assert "\n" not in str(info.value)


def test_csv_torn_last_line_is_dropped_and_garbage_is_named(tmp_path):
    folder = tmp_path / "logs/train/scalars"
    folder.mkdir(parents=True)
    f = folder / "x.csv"
    f.write_text("2048,1.0\n4096,2.0\n6144,3.0\n8192,4")  # killed while writing a line
    truncate_csv(tmp_path, 4096)
    assert f.read_text() == "2048,1.0\n4096,2.0\n"
    f.write_text("2048,1.0\nnot a row\n4096,2.0\n")
    with pytest.raises(DataError, match=r"x\.csv line 2"):
        truncate_csv(tmp_path, 4096)


def test_a_failed_command_removes_only_the_empty_dirs_hydra_made(tmp_path):
    from quadrl.rundir import PREEXISTING, remove_if_empty

    made = tmp_path / "outputs" / "2026-01-01" / "run"
    made.mkdir(parents=True)
    remove_if_empty(made, root=tmp_path)
    assert not (tmp_path / "outputs").exists() and tmp_path.is_dir()  # never the root
    mine = tmp_path / "mine"
    mine.mkdir()
    PREEXISTING.add(mine.resolve())
    try:
        remove_if_empty(mine, root=tmp_path)
        assert mine.is_dir(), "removed a dir the user had made"
    finally:
        PREEXISTING.discard(mine.resolve())
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / ".lock").write_text("1\n")
    remove_if_empty(busy, root=tmp_path)
    assert busy.is_dir()
