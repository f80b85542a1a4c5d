"""Readable text tables of evaluation summaries. numpy only."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from quadrl.results.io import AXES, run_metric
from quadrl.results.scoring import EvalResult

TABLE_METRICS = (
    ("steady_state_mae_deg", "MAE_ss [deg]", "{:.3f}"),
    ("settling_time_s", "t_settle [s]", "{:.2f}"),
    ("iae_deg_s", "IAE [deg s]", "{:.2f}"),
)
"""(metric, heading, format) of the per-axis columns of :func:`format_table`."""
SCALAR_METRICS = (
    ("action_smoothness", "du", "{:.3f}"),
    ("mean_motor_output", "u mean", "{:.3f}"),
)
"""(metric, heading, format) of the per-run columns after them: GymFC's action smoothness
(mean |delta u| per rotor and step of the commanded throttle) and mean motor output."""

_CELL = 7


def _cell(x: float, fmt: str) -> str:
    if math.isinf(x):
        return "never".rjust(_CELL)
    if math.isnan(x):
        return "n/a".rjust(_CELL)
    return fmt.format(x).rjust(_CELL)


def _scalar(summary: Mapping[str, Any], name: str) -> np.ndarray:
    """``(R,)`` values of a per-run metric; NaN for a summary written before it existed."""
    try:
        return run_metric(summary, name)
    except KeyError:
        return np.full(len(summary["runs"]), np.nan)


def _scalar_mean(values: np.ndarray, fmt: str) -> str:
    finite = np.isfinite(values)
    if not finite.any():
        return _cell(float("nan"), fmt) + " "
    return _cell(float(values[finite].mean()), fmt) + ("*" if not finite.all() else " ")


def _summary(item: EvalResult | Mapping[str, Any]) -> Mapping[str, Any]:
    return item.summary() if isinstance(item, EvalResult) else item


def _mean_cells(values: np.ndarray, fmt: str) -> list[str]:
    """Per-axis mean over runs; ``never``/``n/a`` only if no run has a finite value, and a
    ``*`` where some runs were left out."""
    cells = []
    for axis in range(values.shape[1]):
        v = values[:, axis]
        finite = np.isfinite(v)
        if not finite.any():
            cells.append(_cell(float(np.inf if np.isinf(v).any() else np.nan), fmt))
            continue
        text = _cell(float(v[finite].mean()), fmt)
        cells.append(text + ("*" if not finite.all() else " "))
    return [c if c.endswith(("*", " ")) else c + " " for c in cells]


def format_table(items: Sequence[EvalResult | Mapping[str, Any]], per_run: bool = False) -> str:
    """Per-axis steady-state MAE, settling time and IAE, then action smoothness and mean
    motor output, one row per controller and scenario (mean over runs) or, with
    ``per_run``, one row per run.

    Args:
        items: :class:`EvalResult` objects or ``summary.json`` contents.
        per_run: one row per run (arm length, start and the swept ``scenario.params``
            values shown) instead of the mean.

    Returns:
        The table; ``never`` = did not settle (or left the envelope), ``n/a`` = undefined,
        ``*`` = mean over the runs where the value is finite, ``left`` = how many runs left
        the flight envelope (the legend under the table says so).
    """
    summaries = [_summary(i) for i in items]
    swept = list(dict.fromkeys(k for s in summaries for k in _swept(s)))
    widths = [max(len(k), _CELL) for k in swept]
    left_head = f"{'scenario':<16} {'controller':<24} {'runs':>4} {'left':>4}"
    if per_run:
        left_head = f"{'scenario':<16} {'controller':<24} {'L [m]':>5} {'start [deg]':>17}"
        left_head += "".join(f" {k:>{w}}" for k, w in zip(swept, widths, strict=True))
    group_w = 3 * (_CELL + 1)
    head1 = left_head + "".join(f" | {h:^{group_w}}" for _, h, _ in TABLE_METRICS)
    head1 += " | " + "".join(f"{h:>{_CELL}} " for _, h, _ in SCALAR_METRICS)
    sub = "".join(f"{a:>{_CELL}} " for a in AXES)
    head2 = " " * len(left_head) + "".join(f" | {sub}" for _ in TABLE_METRICS)
    lines = [head1, head2, "-" * len(head1)]
    for s in summaries:
        scen = s["scenario"]["name"] if isinstance(s["scenario"], Mapping) else s["scenario"]
        ctrl = str(s["controller"])
        values = {k: run_metric(s, k) for k, _, _ in TABLE_METRICS}
        scalars = {k: _scalar(s, k) for k, _, _ in SCALAR_METRICS}
        if per_run:
            arms = run_metric(s, "arm_length")
            starts = run_metric(s, "initial_attitude_deg")
            params = {k: _param(s, k) for k in swept}
            for i in range(len(arms)):
                start = ",".join(f"{x:.0f}" for x in starts[i])
                left = f"{scen:<16} {ctrl:<24} {arms[i]:>5.2f} {start:>17}"
                left += "".join(
                    f" {params[k][i]:>{w}.4g}" for k, w in zip(swept, widths, strict=True)
                )
                cells = [
                    _cell(float(values[k][i, a]), fmt) + " "
                    for k, _, fmt in TABLE_METRICS
                    for a in range(3)
                ]
                tail = "".join(_cell(float(scalars[k][i]), f) + " " for k, _, f in SCALAR_METRICS)
                lines.append(left + _join(cells) + " | " + tail)
        else:
            n = len(s["runs"])
            n_left = int(run_metric(s, "left_envelope").sum())
            left = f"{scen:<16} {ctrl:<24} {n:>4} {n_left:>4}"
            cells = [c for k, _, fmt in TABLE_METRICS for c in _mean_cells(values[k], fmt)]
            tail = "".join(_scalar_mean(scalars[k], f) for k, _, f in SCALAR_METRICS)
            lines.append(left + _join(cells) + " | " + tail)
    band = summaries[0].get("metric_options", {}).get("band_deg", 1.0) if summaries else 1.0
    lines.append(
        f"never: did not settle within {band:g} deg (or left the envelope); n/a: undefined; "
        "*: mean over the runs where finite"
        + ("" if per_run else "; left: runs that left the flight envelope (terminated)")
        + "; du: mean |delta u| per rotor and step (commanded); u mean: mean throttle"
    )
    return "\n".join(lines)


def _swept(summary: Mapping[str, Any]) -> list[str]:
    """The ``scenario.params`` fields a summary sweeps, in run-record order."""
    return list(dict.fromkeys(k for r in summary["runs"] for k in r.get("params", {})))


def _param(summary: Mapping[str, Any], name: str) -> np.ndarray:
    """``(R,)`` values of a swept field; NaN for runs (summaries) that do not sweep it."""
    return np.array([r.get("params", {}).get(name, np.nan) for r in summary["runs"]], float)


def _join(cells: list[str]) -> str:
    return "".join(" | " + "".join(cells[i : i + 3]) for i in range(0, len(cells), 3))
