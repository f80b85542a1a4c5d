"""``scripts/reproduce.py --quick`` end to end (1-2 min on 2 cores), its refusals and (marked
slow) its re-report with ``--skip-train``, in subprocesses as a user runs it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _run(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1", WANDB_MODE="disabled", MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "reproduce.py"), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
    )


@pytest.fixture(scope="module")
def quick_study(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("reports")
    res = _run("--quick", "--out", str(out), "--name", "q")
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return out, res


def test_quick_study_end_to_end(quick_study):
    out, res = quick_study
    study = out / "q"
    text = (study / "REPORT.md").read_text()
    # every figure the report links exists and is a real image
    links = [
        line.split("](figures/")[1].rstrip(")")
        for line in text.splitlines()
        if "](figures/" in line
    ]
    assert len(links) >= 22 and "not drawn" not in text
    for name in links:
        assert (study / "figures" / name).stat().st_size > 5_000, name
    for fig in (
        "fig06_07",
        "fig08",
        "fig09",
        "fig11",
        "fig12",
        "fig13_14",
        "fig15",
        "fig16",
        "fig17_18",
        "fig19",
        "robustness_map_pid",
        "robustness_map_ppo_dwc",
    ):
        assert any(n.startswith(fig) for n in links), fig
    # the claims table: 8 claims, each with a verdict, also printed at the end
    claims = json.loads((study / "claims.json").read_text())["claims"]
    assert [c["id"] for c in claims] == [str(i) for i in range(1, 9)]
    verdicts = {"holds", "does not hold", "inconclusive"}
    assert all(c["verdict"] in verdicts for c in claims)
    assert all(f"**{c['verdict']}**" in text for c in claims)
    assert "first primary finding" in res.stdout and "report:" in res.stdout
    # 12 runs (6 variants x 2 seeds), all evaluated with the 4 baselines on 6 scenarios
    meta = json.loads((study / "study.json").read_text())
    assert meta["spec"]["seeds"] == 2 and meta["spec"]["quick"] is True
    assert [s["returncode"] for s in meta["sweeps"]] == [0, 0]
    assert len(meta["eval_tasks"]) == 16 and not any(t["error"] for t in meta["eval_tasks"])
    assert {"train", "evaluate", "figures"} <= set(meta["phases"])
    assert len(list((study / "runs").glob("*/*/checkpoint.pt"))) == 12
    assert len(list((study / "eval").glob("*/*/tracking/summary.json"))) >= 12
    assert "12 finished runs, 0 failed" in text and "## Wall time per phase" in text

    # a second plain run would mix runs into the study: refused
    again = _run("--quick", "--out", str(out), "--name", "q", timeout=60)
    assert again.returncode == 2 and "--skip-train" in again.stderr


@pytest.mark.slow
def test_skip_train_rereports_the_same_runs(quick_study):
    out, _ = quick_study
    study = out / "q"
    meta = json.loads((study / "study.json").read_text())
    claims = json.loads((study / "claims.json").read_text())["claims"]
    redo = _run("--quick", "--out", str(out), "--name", "q", "--skip-train")
    assert redo.returncode == 0, redo.stderr[-3000:]
    meta2 = json.loads((study / "study.json").read_text())
    assert meta2["phases"]["train"] == meta["phases"]["train"]
    assert "skipped" in (study / "REPORT.md").read_text()
    claims2 = json.loads((study / "claims.json").read_text())["claims"]
    assert [c["verdict"] for c in claims2] == [c["verdict"] for c in claims]


def test_bad_arguments_exit_2_without_traceback(tmp_path):
    for args, expected in [
        (["--seeds", "0"], "--seeds"),
        (["--name", "a/b"], "--name"),
        (["--quick", "--frames", "10"], "--frames"),
        (["--quick", "--out", str(tmp_path / "a,b")], "Hydra"),
        (["--quick", "--out", str(tmp_path), "--skip-train"], "no finished runs"),
    ]:
        res = _run(*args, timeout=60)
        assert res.returncode == 2, args
        assert expected in res.stderr and "Traceback" not in res.stderr, (args, res.stderr)
