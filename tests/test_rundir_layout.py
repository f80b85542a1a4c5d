"""The run-dir layout is spelled once (issue 11): no module of quadrl, scripts or benchmarks
but ``quadrl/rundir.py`` (and the results core's ``quadrl/results/io.py``, for the eval
result files) writes one of its file names as a string; and the paths :class:`RunDir`
gives are the files the runs write (the tests elsewhere spell the names literally)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from quadrl.results.io import RESULT_FILES
from quadrl.rundir import RunDir

ROOT = Path(__file__).resolve().parents[1]
OWNERS = {ROOT / "quadrl" / "rundir.py", ROOT / "quadrl" / "results" / "io.py"}
NAMES = {
    RunDir.LOCK,
    RunDir.STATUS,
    RunDir.FAILED,
    RunDir.CONFIG,
    RunDir.OVERRIDES,
    RunDir.CHECKPOINT,
    RunDir.TRAIN_SUMMARY,
    RunDir.EVAL_SUMMARY,
    RunDir.RESPONSE_PLOT,
    RunDir.TRAIN_LOG,
    RunDir.EVAL_LOG,
    *RESULT_FILES,
}
FILES = sorted(
    p
    for top in ("quadrl", "scripts", "benchmarks")
    for p in (ROOT / top).rglob("*.py")
    if p not in OWNERS
)


def _docstrings(tree: ast.AST) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            out.add(id(body[0].value))
    return out


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_spells_a_run_dir_file_name(path):
    tree = ast.parse(path.read_text())
    docs = _docstrings(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            assert node.value not in NAMES, (
                f"{path.relative_to(ROOT)}:{node.lineno}: {node.value!r} is spelled here; "
                "take it from quadrl.rundir.RunDir (or quadrl.results.io.RESULT_FILES)"
            )


def test_the_layout_paths(tmp_path):
    rd = RunDir(tmp_path / "run")
    assert not rd.path.exists()  # constructing reads and writes nothing
    assert rd.checkpoint == tmp_path / "run" / "checkpoint.pt"
    assert rd.config == tmp_path / "run" / "config.yaml"
    assert rd.overrides == tmp_path / "run" / "overrides.yaml"
    assert rd.scalar_csv("loss") == tmp_path / "run" / "logs" / "train" / "scalars" / "loss.csv"
    assert rd.eval_dir("tracking", "pid") == tmp_path / "run" / "eval" / "tracking" / "pid"
    assert rd.eval_summary == tmp_path / "run" / "eval.json"
    assert rd.train_summary == tmp_path / "run" / "train_summary.json"
    assert rd.status == tmp_path / "run" / "status.json"
    assert rd.failed == tmp_path / "run" / "FAILED"
    assert rd.version(3) == tmp_path / "run" / "versions" / "iter3"
    assert set(RunDir.FINISHED_OUTPUTS) <= set(RunDir.TRAIN_ARTEFACTS) | {RunDir.RESPONSE_PLOT}
    assert set(RESULT_FILES) <= set(RunDir.EVAL_ARTEFACTS)
    with rd:
        assert (rd.path / ".lock").is_file()
