"""``scripts/reproduce.py --quick`` end to end (6-7 min at load 17 on 2 cores), its
refusals and (marked slow) its re-report with ``--skip-train`` and a rerun, in
subprocesses as a user runs it.

The quick study goes where a user's would (``outputs/reproduce/``, git-ignored) and is
removed afterwards."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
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


def _git_status() -> str:
    return subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=all"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout


def _quick_in_default_dir() -> tuple[Path, subprocess.CompletedProcess]:
    """``--quick`` exactly as the README gives it; returns the study dir it reported."""
    before = _git_status()
    res = _run("--quick")
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    report = next(line for line in res.stdout.splitlines() if line.startswith("report: "))
    study = (ROOT / report.removeprefix("report: ")).parent
    # under the git-ignored outputs/, and nothing else in the checkout changed
    assert study.parent == ROOT / "outputs" / "reproduce", study
    assert _git_status() == before
    return study, res


@pytest.fixture(scope="module")
def quick_study() -> Iterator[tuple[Path, subprocess.CompletedProcess]]:
    study, res = _quick_in_default_dir()
    yield study, res
    shutil.rmtree(study)


def test_quick_study_end_to_end(quick_study):
    top, res = quick_study
    summary = (top / "REPORT.md").read_text()
    assert "## Verdicts per regime" in summary and "## Clip activity per cell" in summary
    assert "[`default`](default/REPORT.md)" in summary
    study = top / "default"  # the one regime of --quick
    text = (study / "REPORT.md").read_text()
    assert str(ROOT) not in text and "/tmp/" not in text  # repo-relative paths only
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
    verdicts = {"holds", "does not hold", "inconclusive", "not tested", "not measured"}
    assert all(c["verdict"] in verdicts for c in claims)
    assert all(f"**{c['verdict']}**" in text for c in claims)
    assert "first primary finding" in res.stdout and "report:" in res.stdout
    # 12 runs (6 variants x 2 seeds), all evaluated with the 4 baselines on 6 scenarios
    meta = json.loads((top / "study.json").read_text())
    assert meta["spec"]["seeds"] == 2 and meta["spec"]["quick"] is True
    assert [s["returncode"] for s in meta["sweeps"]] == [0] * 12
    assert len(meta["eval_tasks"]) == 16 and not any(t["error"] for t in meta["eval_tasks"])
    assert {"train", "evaluate (default)", "figures (default)"} <= set(meta["phases"])
    assert len(list((study / "runs").glob("*/*/checkpoint.pt"))) == 12
    assert len(list((study / "eval").glob("*/*/tracking/summary.json"))) >= 12
    assert "12 finished runs, 0 failed" in text and "## Wall time per phase" in text
    # the clip activity of every cell, and the convergence evaluation behind the verdicts
    assert "## Clip activity" in text and "binding fraction, first half" in text
    # the run dirs are the ones holding a checkpoint (the sweep summary files sit beside them)
    run_dirs = [c.parent for c in study.glob("runs/*/*/checkpoint.pt")]
    assert len(run_dirs) == 12
    assert all((r / "logs/train/scalars/eval_return.csv").is_file() for r in run_dirs)

    # the smoke-test caveat is printed next to the verdicts
    lines = res.stdout.splitlines()
    head = next(i for i, line in enumerate(lines) if "first primary finding" in line)
    assert "say nothing about the paper" in lines[head - 1]
    assert "say nothing about the paper" in lines[head + 9]

    # a second run into the same named study would mix runs into it: refused
    again = _run("--quick", "--out", str(top.parent), "--name", top.name, timeout=60)
    assert again.returncode == 2 and "--skip-train" in again.stderr


@pytest.mark.slow
def test_quick_twice_in_a_row_leaves_the_checkout_clean():
    first, _ = _quick_in_default_dir()
    try:
        second, _ = _quick_in_default_dir()
        shutil.rmtree(second)
        assert second != first
    finally:
        shutil.rmtree(first)


@pytest.mark.slow
def test_skip_train_rereports_the_same_runs(quick_study):
    study, _ = quick_study
    meta = json.loads((study / "study.json").read_text())
    claims = json.loads((study / "default" / "claims.json").read_text())["claims"]
    redo = _run("--quick", "--out", str(study.parent), "--name", study.name, "--skip-train")
    assert redo.returncode == 0, redo.stderr[-3000:]
    meta2 = json.loads((study / "study.json").read_text())
    assert meta2["phases"]["train"] == meta["phases"]["train"]
    assert "skipped" in (study / "REPORT.md").read_text()
    claims2 = json.loads((study / "default" / "claims.json").read_text())["claims"]
    assert [c["verdict"] for c in claims2] == [c["verdict"] for c in claims]


BAD_ARGUMENTS = [
    (["--seeds", "0"], "--seeds"),
    (["--name", "a/b"], "--name"),
    (["--quick", "--frames", "10"], "--frames"),
    (["--quick", "--out", "{tmp}/a,b"], "Hydra"),
    (["--quick", "--out", "{tmp}", "--skip-train"], "--name"),
    (["--quick", "--out", "{tmp}", "--name", "x", "--skip-train"], "no finished runs"),
    (["--quick", "--regimes", "nope"], "--regimes"),
    (["--quick", "--max-train-s", "0"], "--max-train-s"),
    (["--quick", "--variants", "nope"], "variants"),
]


def test_bad_arguments_exit_2_without_traceback(tmp_path, capsys, monkeypatch):
    """Every refusal exits 2 with a one-line error before any work: the script itself in a
    subprocess for one case (exit status and stderr as a user sees them), the same
    ``main`` in this process for the rest (a subprocess costs the torch import, ~6 s
    each)."""
    from quadrl.apps.reproduce import study

    real_run_study = study.run_study

    def run_study(spec, skip_train, *rest):  # only a re-report may get this far, and fail
        assert skip_train, "a refused command started the study"
        return real_run_study(spec, skip_train, *rest)

    monkeypatch.setattr(study, "run_study", run_study)
    args, expected = BAD_ARGUMENTS[0]
    # the bound only catches a case that starts a study by mistake; generous so that a
    # loaded machine (the interpreter and torch import alone) cannot trip it
    res = _run(*args, timeout=300)
    assert res.returncode == 2, args
    assert expected in res.stderr and "Traceback" not in res.stderr, (args, res.stderr)
    for args, expected in BAD_ARGUMENTS:
        argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
        try:
            code = study.main(argv)
        except SystemExit as err:  # argparse's own refusals
            code = err.code
        err_text = capsys.readouterr().err
        assert code == 2, argv
        assert expected in err_text, (argv, err_text)
    assert list(tmp_path.iterdir()) == [], "a refused command left files behind"


@pytest.mark.parametrize(
    "args", [["--bogus"], ["--seeds", "0"], ["--quick", "--skip-train"], ["--jobs", "0"]]
)
def test_a_bad_command_is_refused_before_the_study_is_imported(args, refusal):
    # argparse and the spec's checks answer from light imports (the study's are seconds)
    assert refusal("reproduce.py", *args) == (2, [])
