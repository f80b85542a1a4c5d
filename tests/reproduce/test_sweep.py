"""The training sweeps' command lines, what they train, and run discovery."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from quadrl.apps.reproduce.spec import REGIMES, VARIANTS, make_spec
from quadrl.apps.reproduce.sweep import discover_runs, finished, hydra_path, train_jobs
from quadrl.config import register_configs, to_train_config

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")


def test_each_variants_overrides_train_it_in_every_regime():
    register_configs()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        for regime in REGIMES:
            for v in VARIANTS:
                cfg = to_train_config(
                    compose("config", overrides=[*v.overrides, f"regime={regime}"])
                )
                assert (cfg.variant, cfg.regime.name) == (v.key, regime)


def test_train_jobs_are_seed_major_one_run_each(tmp_path):
    spec = make_spec("s", tmp_path, seeds=2, jobs=2, regimes=("paper", "default"))
    jobs = train_jobs(spec, python="py")
    cells = [(r, v.key) for r in ("paper", "default") for v in VARIANTS]
    assert [(j.regime, j.variant, j.seed) for j in jobs] == [
        (r, v, s) for s in range(2) for r, v in cells
    ]
    first = jobs[0].command
    assert first[:4] == ["py", first[1], "-m", "hydra/launcher=local"]
    assert first[1].endswith("scripts/train.py") and "hydra.launcher.n_jobs=1" in first
    assert f"hydra.sweep.dir={(tmp_path / 's' / 'paper' / 'runs' / 'ppo').resolve()}" in first
    assert "seed=0" in first and "regime=paper" in first and "env.stagger_start=true" in first
    # each regime's own iteration size and budget, the convergence evaluation on
    assert "collector.total_frames=81920" in first and "eval.convergence_every=2" in first
    default = next(j for j in jobs if j.regime == "default").command
    assert "collector.total_frames=3276800" in default and "regime=default" in default
    # --frames: the same budget in every regime, in whole iterations of each regime's size
    given = train_jobs(make_spec("s", tmp_path, seeds=1, frames=40_000), python="py")
    assert {
        "collector.total_frames=40960",  # 20 x 2048 (paper, disc)
        "collector.total_frames=65536",  # 2 x 32768 (default)
    } == {o for j in given for o in j.command if o.startswith("collector.total_frames")}
    quick = train_jobs(make_spec(out=tmp_path, quick=True), python="py")[0].command
    assert "env.num_envs=128" in quick and "collector.frames_per_batch=4096" in quick


def test_finished_runs_are_skipped_on_resume(tmp_path):
    spec = make_spec("s", tmp_path, seeds=1, regimes=("disc",))
    job = train_jobs(spec)[0]
    assert not finished(spec, job)
    run = spec.for_regime("disc").runs_dir / job.variant / f"{job.variant}_sas-none_seed0"
    run.mkdir(parents=True)
    (run / "train_summary.json").write_text("{}")
    assert finished(spec, job) and not finished(spec, train_jobs(spec)[1])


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
    with pytest.raises(ValueError, match="--regimes"):
        make_spec(out=tmp_path, regimes=("nope",))
    full = make_spec(out=tmp_path)
    assert full.seeds == 10 and full.regimes == ("paper", "disc", "default")
    default = full.for_regime("default")
    assert (default.run_frames, default.iterations) == (3_276_800, 100)
    assert full.for_regime("disc").frames_per_batch == 2048
    # whole iterations of the regime's size
    assert make_spec(out=tmp_path, frames=40_000).for_regime("default").run_frames == 65_536


def test_discover_runs_sets_aside_failed_and_incomplete_runs(synthetic_study, tmp_path):
    records = discover_runs(synthetic_study.runs_dir)
    assert len(records) == len(VARIANTS) * 3 + 1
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

    from quadrl.apps.reproduce.spec import QUICK_OUT, quick_name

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


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--name", ""], "--name=''"),
        (["--regimes", ""], "--regimes=''"),
        (["--regimes", ","], "--regimes=''"),
        (["--variants", ""], "variants=()"),
        (["--quick", "--name", ""], "--name=''"),
    ],
)
def test_an_empty_argument_is_refused_not_read_as_the_default(tmp_path, args, needle):
    from quadrl.apps.reproduce.cli import parse_args, study_spec

    with pytest.raises(ValueError, match=re.escape(needle)):
        study_spec(parse_args(["--out", str(tmp_path), *args]))
