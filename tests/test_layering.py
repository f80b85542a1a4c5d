"""One-way layering (issue 11): the import graph of quadrl's subpackages has no cycle, the
lower layers import no higher one, the applications (``quadrl.apps``) sit on top and no
library package imports them, and no function-local import of quadrl is left except the
commented optional ones (matplotlib on demand; torch-free plotting)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "quadrl"

# lowest first; a package may import only packages listed before it (or itself)
LAYERS = [
    {"keys", "errors", "schema", "distributions", "results", "bounds"},
    {"dynamics", "cli"},
    {"controllers", "rundir", "config"},
    {"transforms", "sweeps", "checkpoint"},
    {"envs"},
    {"models", "policies"},
    {"objectives"},
    {"training"},
    {"evaluation", "plotting"},
    {"gym", "export", "integrations", "config_docs"},
    # the applications: each app of quadrl.apps is a package of its own here
    {"apps.evaluate", "apps.reproduce"},
    {"apps.robust"},
]
RANK = {pkg: i for i, layer in enumerate(LAYERS) for pkg in layer}

# above training but independent of it: a trained policy comes from quadrl.policies and its
# env from quadrl.envs.factory, so evaluating or exporting a checkpoint needs no training code
NOT_TRAINING = ("evaluation", "export", "gym", "plotting")


def _package(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    if parts[0] == "apps":
        return "_root" if parts[1] == "__init__" else f"apps.{parts[1]}"
    return parts[0] if parts[0] != "__init__" else "_root"


def _target(parts: list[str]) -> str:
    """The package of ``quadrl.<parts[1]>...`` in :data:`LAYERS` (apps by app)."""
    return f"apps.{parts[2]}" if parts[1] == "apps" and len(parts) > 2 else parts[1]


def _imports(path: Path):
    """(target package, line, top-level?, type-checking only?, source line) of every
    ``quadrl.*`` import in ``path``."""
    text = path.read_text()
    lines = text.splitlines()
    tree = ast.parse(text)
    top = {id(n) for n in tree.body}
    checking = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            checking |= {id(n) for n in ast.walk(node)}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + (
                [f"{node.module}.{a.name}" for a in node.names]
                if node.module in ("quadrl", "quadrl.apps")
                else []
            )
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "quadrl" and len(parts) > 1 and name != "quadrl.apps":
                yield (
                    _target(parts),
                    node.lineno,
                    id(node) in top,
                    id(node) in checking,
                    lines[node.lineno - 1],
                )


FILES = sorted(p for p in ROOT.rglob("*.py"))


def test_every_package_has_a_layer():
    packages = {_package(p) for p in FILES} - {"_root"}
    assert packages <= set(RANK), sorted(packages - set(RANK))


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_import_runs_up_a_layer(path):
    pkg = _package(path)
    if pkg == "_root":
        return
    for target, line, _top, checking, _src in _imports(path):
        if target == pkg or checking or target not in RANK:
            continue
        assert RANK[target] <= RANK[pkg], (
            f"{path.relative_to(ROOT)}:{line}: {pkg} (layer {RANK[pkg]}) imports {target} "
            f"(layer {RANK[target]})"
        )


def test_the_applications_are_the_top_layer_and_no_library_module_imports_them():
    apps = {pkg for pkg in RANK if pkg.startswith("apps.")}
    assert apps == {_package(p) for p in FILES if p.relative_to(ROOT).parts[0] == "apps"} - {
        "_root"
    }
    assert min(RANK[a] for a in apps) > max(RANK[p] for p in RANK if p not in apps)
    for path in FILES:
        if _package(path).startswith("apps.") or path.parent.name == "apps":
            continue
        for target, line, _top, _checking, _src in _imports(path):
            assert not target.startswith("apps"), (
                f"{path.relative_to(ROOT)}:{line}: the library imports quadrl.{target}"
            )


@pytest.mark.parametrize("pkg", NOT_TRAINING)
def test_evaluation_and_export_do_not_import_training(pkg):
    assert pkg in RANK and RANK[pkg] > RANK["training"]
    files = [p for p in FILES if _package(p) == pkg]
    assert files
    for path in files:
        # every import counts here: module-level, function-local and type-checking only
        for target, line, _top, _checking, _src in _imports(path):
            assert target != "training", (
                f"{path.relative_to(ROOT)}:{line}: {pkg} imports quadrl.training"
            )


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_function_local_import_except_commented_optional_ones(path):
    if path.name == "__init__.py":
        return  # packages re-export lazily (module __getattr__) to keep imports light
    for target, line, top, checking, src in _imports(path):
        if top or checking:
            continue
        assert "optional" in src or "torch-free" in src or "torch" in _comment_above(path, line), (
            f"{path.relative_to(ROOT)}:{line}: function-local import of quadrl.{target}"
        )


def _comment_above(path: Path, line: int) -> str:
    lines = path.read_text().splitlines()
    above = []
    i = line - 2
    while i >= 0 and lines[i].strip().startswith("#"):
        above.append(lines[i])
        i -= 1
    return " ".join(above)


def test_layers_have_no_cycle_between_same_layer_packages():
    # packages sharing a layer must not import each other both ways
    edges = set()
    for path in FILES:
        pkg = _package(path)
        for target, _line, top, checking, _src in _imports(path):
            if target != pkg and top and not checking:
                edges.add((pkg, target))
    both = {tuple(sorted(e)) for e in edges if (e[1], e[0]) in edges}
    assert not both, sorted(both)
