"""``benchmarks.env``'s timing: interleaved rounds, paired ratios, the allocator option."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks import env as bench_env


def test_interleaved_rounds_rotate_the_order_and_time_every_column_once_per_round():
    calls: list[str] = []
    runners = {name: (lambda name=name: calls.append(name)) for name in "abc"}
    seconds, first = bench_env.interleaved(runners, repeats=3)
    assert set(first) == set("abc") and calls[:3] == list("abc")  # the warm-up calls
    assert calls[3:] == list("abc") + list("bca") + list("cab")
    assert all(len(v) == 3 for v in seconds.values())


def test_the_paired_ratio_is_the_median_of_per_round_rate_ratios():
    # column twice the plain loop's time in two rounds, equal in one: median 0.5x its rate
    assert bench_env.paired_ratio([2.0, 2.0, 1.0], [1.0, 1.0, 1.0]) == 0.5
    assert bench_env.paired_ratio([1.0, 3.0, 0.5], [2.0, 3.0, 0.5]) == 1.0


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt: Linux only")
def test_keep_freed_memory_runs_and_says_so():
    # in a subprocess: mallopt changes the allocator of the whole process for good
    script = Path(__file__).resolve().parents[2] / "scripts" / "bench_env.py"
    args = ["--sizes", "4", "--repeats", "1", "--steps-scale", "0.01", "--keep-freed-memory"]
    out = subprocess.run(
        [sys.executable, str(script), *args], capture_output=True, text=True, check=True
    ).stdout
    assert "glibc malloc kept freed memory" in out
    assert "fused, training keys" in out


@pytest.mark.parametrize(("plain", "says_beyond"), [(3.76e6, True), (9.6e6, False)])
def test_goal_lines_judge_both_goals_and_say_when_the_plain_loop_is_below_5m(plain, says_beyond):
    results = {
        4096: {"fused, training keys": (5.2e6, 5.0e6), "SAS math, plain loop": (plain, plain)},
        1024: {"fused, training keys": (9e6, 9e6), "SAS math, plain loop": (plain, plain)},
    }
    ratios = {4096: {"fused, training keys": 0.47}, 1024: {"fused, training keys": 0.9}}
    lines = bench_env.goal_lines(results, ratios)
    assert lines[0] == (
        "Goal at 4096 envs, fused, training keys: 5.20 M/s (met >= 5 M/s), 0.47x the plain "
        "loop (missed >= 0.5x)."
    )
    beyond = [line for line in lines if line.startswith("The plain loop itself")]
    assert len(lines) == 1 + len(beyond) and len(beyond) == int(says_beyond)
    if says_beyond:
        assert "3.76 M/s" in beyond[0]
