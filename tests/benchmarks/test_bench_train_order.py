"""``benchmarks.train``'s threshold runs: one untimed warm-up of every configuration, then
the seeds with the configurations' order rotating (``benchmarks.rounds.rotated``)."""

from __future__ import annotations

import argparse

import pytest

from benchmarks import train as bench_train
from benchmarks.rounds import rotated


def test_rotated_starts_each_round_one_item_later():
    items = ["a", "b", "c"]
    assert [rotated(items, r) for r in range(4)] == [
        ["a", "b", "c"],
        ["b", "c", "a"],
        ["c", "a", "b"],
        ["a", "b", "c"],
    ]
    assert rotated([], 3) == []


def _result() -> dict:
    last = {"track_iae": 1.0, "arm_settled": 4}
    return {
        "hit": {"frames": 8, "wall_s": 1.0},
        "frames": 8,
        "eval_s": 0.1,
        "fps": 8.0,
        "last": last,
    }


@pytest.fixture
def calls(monkeypatch) -> list[tuple[str, int, int | None]]:
    """Fake jobs that record (label, seed, cap) instead of training."""
    log: list[tuple[str, int, int | None]] = []

    def job(label):
        def runner(seed, cap=None):
            log.append((label, seed, cap))
            return _result()

        return label, runner

    monkeypatch.setattr(bench_train, "threshold_jobs", lambda *a: [job(x) for x in "xyz"])
    monkeypatch.setattr(bench_train, "compose_cfg", lambda ov: (None, None))
    monkeypatch.setattr(bench_train, "pd_reference", lambda cfg: {})
    monkeypatch.setattr(bench_train, "describe", lambda r: "")
    monkeypatch.setattr(bench_train, "base_pass", lambda r: True)
    monkeypatch.setattr(bench_train, "threshold_table", lambda rows, cap: [])
    return log


def _args(warmup: bool) -> argparse.Namespace:
    args = bench_train.parse_args(["--seeds", "3", "--no-throughput"])
    args.warmup = warmup
    return args


def test_every_configuration_warms_up_once_then_the_order_rotates(calls):
    text = "\n".join(bench_train.threshold_section(_args(True), seeds=3, cap=100, schedule=100))
    warm, timed = calls[:3], calls[3:]
    assert warm == [("x", 0, 1), ("y", 0, 1), ("z", 0, 1)]  # one iteration each, untimed
    assert [(label, seed) for label, seed, _ in timed] == [
        ("x", 0), ("y", 0), ("z", 0),
        ("y", 1), ("z", 1), ("x", 1),
        ("z", 2), ("x", 2), ("y", 2),
    ]  # fmt: skip
    assert all(cap is None for _, _, cap in timed)  # the timed runs keep the job's own cap
    assert "ran one untimed iteration first" in text


def test_no_warmup_runs_only_the_timed_seeds(calls):
    text = "\n".join(bench_train.threshold_section(_args(False), seeds=3, cap=100, schedule=100))
    assert len(calls) == 9 and all(cap is None for _, _, cap in calls)
    assert "No warm-up" in text
