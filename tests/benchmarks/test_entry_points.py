"""``scripts/bench_env.py`` and ``scripts/bench_train.py`` (thin entry points over
``benchmarks/``) at tiny sizes: they run and write their sections of a benchmarks page.
Numbers are not checked: timings on a shared machine mean nothing."""

from __future__ import annotations

import subprocess
import sys

import pytest

from benchmarks import env as bench_env
from benchmarks.doc import write_section

from .conftest import ROOT


def test_bench_env_writes_its_section_and_keeps_the_others(tmp_path):
    page = tmp_path / "benchmarks.md"
    page.write_text("# Benchmarks\n\nhand-written text\n")
    write_section(str(page), "other\n", "## Other", "other.py")
    block = bench_env.main(
        ["--sizes", "4", "--repeats", "1", "--steps-scale", "0.01", "--write", str(page)]
    )
    assert "| envs | raw dynamics |" in block and "Machine: cpu " in block
    text = page.read_text()
    assert "hand-written text" in text and "<!-- other.py: begin -->\nother\n" in text
    assert text.count("<!-- bench_env.py: begin -->") == 1 and block in text
    bench_env.main(
        ["--sizes", "4", "--repeats", "1", "--steps-scale", "0.01", "--write", str(page)]
    )
    assert page.read_text().count("## Environment throughput") == 1  # replaced, not appended


@pytest.mark.slow
def test_bench_train_with_peers_runs_through_its_entry_point(tmp_path):
    page = tmp_path / "benchmarks.md"
    cmd = [
        sys.executable,
        str(ROOT / "scripts" / "bench_train.py"),
        "--no-throughput", "--peers", "--variants", "ppo", "ppo_pd", "--seeds", "1",
        "--cap", "1024", "--schedule", "2048", "--write", str(page),
        "--extra", "env.num_envs=16", "collector.frames_per_batch=512", "algo.num_minibatches=2",
    ]  # fmt: skip
    out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "peer env: rewards, terminations, truncations and observations match" in out.stdout
    for label in ("ppo", "ppo_pd", "peer: plain-torch PPO"):  # untimed, before the seeds
        assert f"warm-up {label}: " in out.stdout
    text = page.read_text()
    assert "Every configuration ran one untimed iteration first" in text
    # no run reached the threshold at this size: the goal lines say so
    assert "Goal, time to threshold of `ppo` at the defaults: missed: quadrl reached" in text
    assert "Goal, frames/s of `ppo` at the defaults:" in text
    for row in ("| ppo | 0/1 |", "| ppo_pd | 0/1 |", "| peer: plain-torch PPO | 0/1 |"):
        assert row in text
    assert "PD-III alone: MAE 0.00/0.00/0.00 deg" in text


@pytest.mark.parametrize("against", ["peer", "stock"])
def test_paired_phase_timing_runs_at_a_tiny_size(against):
    from benchmarks import paired

    tiny = ["env.num_envs=16", "collector.frames_per_batch=256"]
    lines = paired.main(["--against", against, "--rounds", "2", *tiny])
    phases = ("collect", "gae", "update", "total") if against == "peer" else ("collect", "total")
    assert [line.split()[0] for line in lines[1:]] == list(phases)
    assert all("A/B median" in line for line in lines[1:])
