"""The curated mutants of ``tools/mutate.py`` still apply to the code: each one's text
occurs exactly once in its module and its tests exist. A mutant whose text went away
with a refactor is reported "stale" by the tool and tests nothing; this catches it in the
default suite instead of at the next (minutes-long) mutation run."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _mutants():
    spec = importlib.util.spec_from_file_location("quadrl_mutate", ROOT / "tools" / "mutate.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["quadrl_mutate"] = module  # dataclasses look their module up
    try:
        spec.loader.exec_module(module)
    finally:
        sys.modules.pop("quadrl_mutate", None)
    return module.MUTANTS


MUTANTS = _mutants()


def test_mutant_ids_are_unique():
    ids = [m.id for m in MUTANTS]
    assert len(ids) == len(set(ids))


@pytest.mark.parametrize("mutant", MUTANTS, ids=[m.id for m in MUTANTS])
def test_mutant_applies_once_and_its_tests_exist(mutant):
    source = (ROOT / mutant.path).read_text()
    assert source.count(mutant.old) == 1, f"{mutant.id}: stale ({source.count(mutant.old)}x)"
    assert mutant.old != mutant.new
    for path in mutant.tests:
        assert (ROOT / path.split("::")[0]).exists(), f"{mutant.id}: no {path}"
