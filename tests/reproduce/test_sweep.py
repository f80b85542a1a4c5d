"""The training sweeps' command lines, what they train, and run discovery."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from quadrl.config import register_configs, to_train_config
from quadrl.reproduce.spec import SWEEPS, VARIANTS, make_spec
from quadrl.reproduce.sweep import discover_runs, hydra_path, split_jobs, sweep_commands

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")


def _expand(overrides: tuple[str, ...]) -> list[list[str]]:
    """The jobs of a Hydra basic sweep: the Cartesian product of comma lists."""
    choices = [[f"{o.split('=')[0]}={v}" for v in o.split("=")[1].split(",")] for o in overrides]
    return [list(c) for c in itertools.product(*choices)]


def test_the_two_sweeps_train_exactly_the_six_variants():
    register_configs()
    trained = []
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        for _, overrides in SWEEPS:
            for job in _expand(overrides):
                trained.append(to_train_config(compose("config", overrides=job)).variant)
    assert sorted(trained) == sorted(v.key for v in VARIANTS)
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        for v in VARIANTS:  # and each variant's own overrides select it
            assert to_train_config(compose("config", overrides=list(v.overrides))).variant == v.key


def test_sweep_commands(tmp_path):
    spec = make_spec("s", tmp_path, seeds=3, frames=65536, jobs=2)
    cmds = sweep_commands(spec, python="py")
    assert len(cmds) == 2
    for cmd, (tag, overrides) in zip(cmds, SWEEPS, strict=True):
        assert cmd[:4] == ["py", cmd[1], "-m", "hydra/launcher=local"]
        assert cmd[1].endswith("scripts/train.py")
        assert "hydra.launcher.n_jobs=1" in cmd and "seed=0,1,2" in cmd
        assert f"hydra.sweep.dir={(tmp_path / 's' / 'runs' / tag).resolve()}" in cmd
        assert "collector.total_frames=65536" in cmd and "logger=csv" in cmd
        assert all(o in cmd for o in overrides)
    quick = sweep_commands(make_spec(out=tmp_path, quick=True), python="py")[0]
    assert "env.num_envs=128" in quick and "collector.frames_per_batch=4096" in quick


def test_split_jobs():
    assert split_jobs(1) == (1, 1)  # one sweep after the other
    assert split_jobs(2) == (1, 1)  # side by side
    assert split_jobs(3) == (2, 1)
    assert split_jobs(4) == (2, 2)


def test_hydra_path_refuses_what_an_override_cannot_hold(tmp_path):
    assert hydra_path(tmp_path / "ok_dir-1.x") == str((tmp_path / "ok_dir-1.x").resolve())
    for bad in ("a,b", "a=b", "a b", "a'b", "a[0]"):
        with pytest.raises(ValueError, match="Hydra"):
            hydra_path(tmp_path / bad)


def test_spec_validation(tmp_path):
    with pytest.raises(ValueError, match="--frames"):
        make_spec(out=tmp_path, frames=100)
    with pytest.raises(ValueError, match="--jobs"):
        make_spec(out=tmp_path, jobs=0)
    full = make_spec(out=tmp_path)
    assert (full.seeds, full.run_frames, full.iterations) == (5, 3_276_800, 100)
    assert make_spec(out=tmp_path, frames=40_000).run_frames == 65_536  # whole iterations


def test_discover_runs_sets_aside_failed_and_incomplete_runs(synthetic_study, tmp_path):
    records = discover_runs(synthetic_study.runs_dir)
    assert len(records) == 6 * 3 + 1
    bad = [r for r in records if not r.ok]
    assert [(r.variant, r.seed) for r in bad] == [("ppo", 3)] and "boom" in bad[0].reason
    # a run whose job died without writing FAILED (no summary, no checkpoint)
    run = tmp_path / "sweep" / "x"
    run.mkdir(parents=True)
    (run / "config.yaml").write_text((records[0].path / "config.yaml").read_text())
    (only,) = discover_runs(tmp_path)
    assert not only.ok and only.reason.startswith("incomplete")


def test_quick_studies_default_to_a_fresh_git_ignored_dir(tmp_path):
    import datetime as dt
    import subprocess

    from quadrl.reproduce.spec import QUICK_OUT, quick_name

    spec = make_spec(quick=True)
    assert spec.out == QUICK_OUT and spec.name.startswith("quick-")
    root = Path(__file__).resolve().parents[2]
    ignored = subprocess.run(["git", "check-ignore", "-q", str(spec.study_dir)], cwd=root)
    assert ignored.returncode == 0, f"{spec.study_dir} is not ignored by git"
    # a second run in the same second gets its own dir
    now = dt.datetime(2026, 1, 2, 3, 4, 5)
    first = quick_name(tmp_path, now)
    assert first == "quick-2026-01-02_03-04-05"
    (tmp_path / first).mkdir()
    assert quick_name(tmp_path, now) == first + "-2"
    hydra_path(tmp_path / quick_name(tmp_path, now))  # a valid Hydra override value
    assert make_spec(out=tmp_path, quick=True, name="q").name == "q"
    assert make_spec().study_dir == Path("reports") / "paper"
