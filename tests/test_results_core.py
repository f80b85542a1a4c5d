"""The results core (``quadrl/results``): one definition of each number, used by every
consumer, importing neither torch nor any higher layer of quadrl."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quadrl.results import machine, metrics, stats, tables

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # benchmarks/ is a top-level directory, not installed
    sys.path.insert(0, str(ROOT))

# (defining module, name): what each consumer must import rather than define
DEFINITIONS = {
    "quadrl.results.metrics": (
        "final_window",
        "penalise_after_exit",
        "mask_after_exit",
        "steady_state_mae",
        "settled",
        "settling_time",
        "overshoot",
        "rise_time",
        "iae",
        "peak_rate",
        "control_effort",
        "saturation_fraction",
        "action_smoothness",
        "mean_motor_output",
    ),
    "quadrl.results.stats": ("student_t_quantile", "aggregate", "t_interval", "Interval"),
    "quadrl.results.machine": ("machine_info", "machine_line", "cpu_model", "load_average"),
    "quadrl.results.tables": ("md_table",),
    "quadrl.results.scoring": ("MetricOptions", "compute_metrics", "EvalResult"),
}

# consumer module -> {attribute the consumer reaches a definition through: defining module}
CONSUMERS = {
    "quadrl.results.scoring": {"m": "quadrl.results.metrics", "aggregate": None},
    "quadrl.evaluation.rollout": {
        "EvalResult": None,
        "MetricOptions": None,
        "compute_metrics": None,
    },
    "quadrl.evaluation.config": {"MetricOptions": None},
    "quadrl.apps.reproduce.data": {"metrics": "quadrl.results.metrics"},
    "quadrl.apps.reproduce.evaluate": {},
    "quadrl.apps.reproduce.stats": {"t_interval": None, "Interval": None},
    "quadrl.apps.reproduce.report": {"md_table": None, "write_json": None},
    "quadrl.apps.reproduce.study": {"machine_info": None},
    "quadrl.apps.robust.report": {"t_interval": None, "machine_info": None},
    "benchmarks.threshold": {"metrics": "quadrl.results.metrics"},
    "benchmarks.train": {"md_table": None, "machine_line": None},
    "benchmarks.env": {"md_table": None, "machine_info": None, "machine_line": None},
}


def _definer(name: str) -> str:
    return next(mod for mod, names in DEFINITIONS.items() if name in names)


@pytest.mark.parametrize("consumer", sorted(CONSUMERS))
def test_consumers_use_the_one_definition(consumer):
    mod = importlib.import_module(consumer)
    for attr, module_name in CONSUMERS[consumer].items():
        got = getattr(mod, attr)
        if module_name is not None:  # a module alias
            assert got is importlib.import_module(module_name), (consumer, attr)
            continue
        if attr == "write_json":
            from quadrl.results.io import write_json

            assert got is write_json
            continue
        want = getattr(importlib.import_module(_definer(attr)), attr)
        assert got is want, f"{consumer}.{attr} is not {_definer(attr)}.{attr}"


def _python_files() -> list[Path]:
    files = []
    for top in ("quadrl", "scripts", "benchmarks"):
        files += sorted((ROOT / top).rglob("*.py"))
    return files


def test_no_second_definition_anywhere():
    """No module outside the results core defines a function or class of the same name as
    one of its definitions (a copy would drift: IAE was once written four ways)."""
    names = {n for ns in DEFINITIONS.values() for n in ns}
    found = []
    for path in _python_files():
        if path.parent == ROOT / "quadrl" / "results":
            continue
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.ClassDef) and node.name in names:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}")
    assert not found, found


def test_results_core_imports_no_torch_and_no_higher_layer():
    for path in sorted((ROOT / "quadrl" / "results").glob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                mods = [node.module]
            elif isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            else:
                continue
            for m in mods:
                top = m.split(".")[0]
                assert top not in ("torch", "torchrl", "tensordict"), (path.name, m)
                assert top != "quadrl" or m.startswith("quadrl.results"), (path.name, m)
    code = (
        "import sys, quadrl.results.metrics, quadrl.results.stats, quadrl.results.io, "
        "quadrl.results.machine, quadrl.results.tables, quadrl.results.scoring; "
        "print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_final_window_holds_the_last_window_s_inclusive():
    # 10 s at dt = 0.02: samples 0..500; the window t >= 8 s is samples 400..500 = 101
    w = metrics.final_window(501, 0.02, 2.0)
    assert w.sum() == 101 and w[400] and not w[399] and w[-1]
    # a window longer than the horizon holds every sample
    assert metrics.final_window(11, 0.1, 5.0).all()
    for bad in ((0, 0.02, 2.0), (10, 0.0, 2.0), (10, 0.02, 0.0)):
        with pytest.raises(ValueError):
            metrics.final_window(*bad)


def test_steady_state_and_settled_share_the_final_window():
    # an error of 2 deg at sample 399 (t = 7.98 s) and 0 elsewhere: outside the window
    # of both metrics; moved to sample 400 (t = 8 s) it is inside both
    for k, inside in ((399, False), (400, True)):
        e = np.zeros((1, 501, 3))
        e[0, k, 0] = 2.0
        mae = metrics.steady_state_mae(e, 0.02, 2.0)[0, 0]
        ok = metrics.settled(e, 0.02, 1.0, 2.0)[0]
        assert (mae > 0) == inside and (ok == 0.0) == inside


def test_penalise_after_exit_counts_the_limit_from_the_exit_on():
    err = np.array([[[-10.0, 5.0, 0.0], [20.0, -3.0, 1.0], [50.0, 0.0, 0.0]]])
    alive = np.array([[True, True, False]])
    pen = metrics.penalise_after_exit(err, alive, 45.0)
    assert pen.tolist() == [[[10.0, 5.0, 0.0], [20.0, 3.0, 1.0], [45.0, 45.0, 45.0]]]
    # IAE of the penalised roll error, trapezoid: 0.1 * (10/2 + 20 + 45/2) = 4.75 deg s
    assert metrics.iae(pen, 0.1)[0, 0] == pytest.approx(4.75)
    assert err[0, 0, 0] == -10.0  # the input is left as it is
    with pytest.raises(ValueError, match="alive"):
        metrics.penalise_after_exit(err, alive[:, :2], 45.0)
    with pytest.raises(ValueError, match="limit_deg"):
        metrics.penalise_after_exit(err, alive, 0.0)


def test_t_interval_is_aggregate_of_the_finite_values():
    v = [1.0, np.nan, 2.5, np.inf, 4.0, 3.0]
    a = stats.aggregate(np.array([1.0, 2.5, 4.0, 3.0]))
    ci = stats.t_interval(v)
    assert (ci.mean, ci.low, ci.high, ci.n, ci.std) == (
        a["mean"],
        a["ci_low"],
        a["ci_high"],
        a["n"],
        a["std"],
    )
    # hand value: mean 2.625, s^2 = 4.6875 / 3 -> s = 1.25, t_0.975(3) = 3.18245,
    # half width 3.18245 * 1.25 / 2 = 1.98903
    assert ci.mean == pytest.approx(2.625) and ci.high - ci.mean == pytest.approx(1.98903, 1e-5)
    with pytest.raises(ValueError, match="level"):
        stats.aggregate([1.0, 2.0], level=1.5)


def test_machine_info_names_the_machine_without_torch_imported():
    info = machine.machine_info()
    assert info["cores"].isdigit() and info["python"].count(".") == 2
    assert info["cpu"] and info["torch"]  # torch is installed in the test environment
    assert len(info["load average"].split()) == 3
    assert "load average" not in machine.machine_info(load=False)
    assert "torch" not in machine.machine_info(packages=())
    assert machine.machine_line({"cpu": "X", "cores": "2"}) == "Machine: cpu X; cores 2."


def test_md_table_escapes_and_aligns():
    t = tables.md_table(["a", "b"], [["x|y", "1\n2"]], align=["left", "right"])
    assert t.splitlines() == ["| a | b |", "|---|---:|", "| x\\|y | 1 2 |"]
    assert tables.key_value_table({"k": 1}).splitlines()[-1] == "| k | 1 |"
    with pytest.raises(ValueError, match="align"):
        tables.md_table(["a"], [], align=["middle"])
