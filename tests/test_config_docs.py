"""docs/configuration.md: every schema key documented, and the committed page up to date."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from quadrl.config import TrainConfig
from quadrl.config_docs import SHARED_EVAL_SECTIONS, Composer, leaves, render, undocumented
from quadrl.evaluation.config import EvalAppConfig
from quadrl.export.config import ExportConfig
from quadrl.schema import doc

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "configuration.md"


@pytest.fixture(scope="module")
def page() -> str:
    return PAGE.read_text()


@pytest.mark.parametrize("schema", [TrainConfig, EvalAppConfig, ExportConfig])
def test_every_schema_key_has_a_meaning_and_a_source(schema):
    assert undocumented(schema) == []
    for leaf in leaves(schema):
        assert leaf.doc is not None and leaf.doc.source.strip(), leaf.key


@dataclass
class _Inner:
    a: int = doc(1, help="documented")
    b: int = 2


@dataclass
class _Outer:
    inner: _Inner = field(default_factory=_Inner)
    c: str = doc("x", help="  ")


def test_undocumented_catches_a_bare_field():
    assert undocumented(_Outer) == ["inner.b", "c"]


@pytest.mark.parametrize(("name", "schema"), [("config", TrainConfig), ("eval", EvalAppConfig)])
def test_schema_leaves_are_exactly_the_composed_keys(name, schema):
    # leaves() must walk every key the YAML composes, or the page would miss some
    composed = set(Composer(ROOT / "conf").flat(name))
    assert composed == {leaf.key for leaf in leaves(schema)}


def test_every_key_has_a_row_in_the_page(page):
    rows = set(re.findall(r"^\| `([a-z_.]+)` \|", page, flags=re.MULTILINE))
    for leaf in leaves(TrainConfig):
        assert leaf.key in rows, leaf.key
    for leaf in leaves(EvalAppConfig):
        shared = leaf.key.split(".")[0] in SHARED_EVAL_SECTIONS
        assert leaf.key in rows or shared, leaf.key
    # the shared eval sections are the training classes, documented in the training part
    assert {f.key for f in leaves(EvalAppConfig) if f.key.startswith("env.")} <= rows
    export = page[page.index("## Export: `scripts/export.py`") :]
    export_rows = set(re.findall(r"^\| `([a-z_.]+)` \|", export, flags=re.MULTILINE))
    assert export_rows == {leaf.key for leaf in leaves(ExportConfig)}


def test_committed_page_is_up_to_date(page):
    assert page == render(ROOT / "conf"), (
        "docs/configuration.md is stale: run python scripts/config_docs.py"
    )


def test_page_shows_composed_defaults_and_group_effects(page):
    # the bare command trains PPO-DWC-PD with the wandb logger, whatever the dataclasses say
    assert "| `sas.k_d` |" in page and "`[-0.25, -0.25, -0.35]`" in page
    assert re.search(r"^\| `logger.backend` \|.*\| `wandb` \|", page, flags=re.MULTILINE)
    ppo = next(line for line in page.splitlines() if line.startswith("| `algo` | `ppo` |"))
    assert "`algo.loss=clip`" in ppo and "`sas.name=none`" in ppo
    assert "/work/" not in page
