"""What the checkout itself must not hold: machine paths in committed reports, citations of
notes that are not in the repository."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ABSOLUTE_PATH = re.compile(r"(?<![\w.:/~<>\-])/[\w.\-]+/[\w./\-]*")
"""A POSIX absolute path (``/work/main/x``, ``/tmp/q``); not ``deg/s``, URLs or
``figures/a.png``."""


def _tracked(*patterns: str) -> list[Path]:
    out = subprocess.run(
        ["git", "ls-files", "-z", "--", *patterns],
        cwd=ROOT,
        capture_output=True,
        check=True,
        text=True,
    ).stdout
    return [ROOT / p for p in out.split("\0") if p]


def test_the_path_pattern_finds_absolute_paths_only():
    found = ABSOLUTE_PATH.findall(
        '"command": "/work/main/.venv/bin/python x", log /tmp/q/a.log, see (/home/u/r)'
    )
    assert found == ["/work/main/.venv/bin/python", "/tmp/q/a.log", "/home/u/r"]
    clean = "45 deg/s, frames/s, ![f](figures/a.png), https://example.org/a/b, <out>/q/runs"
    assert ABSOLUTE_PATH.findall(clean) == []


def test_no_committed_report_contains_an_absolute_path():
    reports = _tracked("reports/*.md", "reports/*.json")
    assert reports, "no committed report found"
    for path in reports:
        hits = ABSOLUTE_PATH.findall(path.read_text())
        assert not hits, f"{path.relative_to(ROOT)} holds absolute paths: {hits[:3]}"


def test_nothing_cites_notes_outside_the_repository():
    # docs/deviations.md (or the paper, or DISC) is where decisions are written down
    files = _tracked("*.py", "*.md", "*.yaml", "*.toml", "*.cfg", "*.txt")
    offenders = [
        str(p.relative_to(ROOT))
        for p in files
        if p.name != "test_repo_hygiene.py" and "PAPER-NOTES" in p.read_text()
    ]
    assert offenders == []
