"""Per-axis MAE bars (Figs. 9, 16) and summed error against arm length (Fig. 11), from
saved ``summary.json`` files."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.transforms import blended_transform_factory

from quadrl.plotting._common import colour_map, display_name, load_summaries, new_figure, save
from quadrl.results.io import AXES, run_metric

METRIC_LABELS = {
    "steady_state_mae_deg": "steady-state MAE [deg]",
    "iae_deg_s": "IAE [deg s]",
    "settling_time_s": "settling time [s]",
    "overshoot_pct": "overshoot [%]",
    "rise_time_s": "rise time [s]",
    "peak_rate_deg_s": "peak rate [deg/s]",
}


def run_conditions(summary: Mapping[str, Any]) -> list[tuple[float, tuple[float, ...]]]:
    """``(arm length, start)`` of every run: runs that share one are repeats (seeds)."""
    arm = run_metric(summary, "arm_length")
    start = run_metric(summary, "initial_attitude_deg")
    return [(float(a), tuple(float(x) for x in s)) for a, s in zip(arm, start, strict=True)]


def condition_label(cond: tuple[float, tuple[float, ...]], vary_arm: bool, vary_start: bool) -> str:
    parts = []
    if vary_arm:
        parts.append(f"L={cond[0]:g}")
    if vary_start:
        parts.append(",".join(f"{x:g}" for x in np.round(cond[1], 1)))
    return "\n".join(parts)


@dataclass(frozen=True)
class BarStats:
    """One bar: mean and sample std over the runs of one condition (finite values only),
    how many runs, how many of them gave a value and how many left the envelope."""

    mean: float
    std: float
    n: int
    n_finite: int
    n_left: int


def bar_stats(
    summary: Mapping[str, Any], metric: str, cond: tuple[float, tuple[float, ...]], axis: int
) -> BarStats | None:
    """Statistics of one bar; None where the summary has no run of ``cond``."""
    idx = [i for i, c in enumerate(run_conditions(summary)) if c == cond]
    if not idx:
        return None
    v = run_metric(summary, metric)[idx, axis]
    left = run_metric(summary, "left_envelope").astype(bool)[idx]
    fin = v[np.isfinite(v)]
    mean = float(fin.mean()) if fin.size else float("nan")
    std = float(fin.std(ddof=1)) if fin.size > 1 else 0.0
    return BarStats(mean, std, len(idx), int(fin.size), int(left.sum()))


def plot_mae_bars(
    paths: Sequence[str | Path],
    out: str | Path,
    metric: str = "steady_state_mae_deg",
    labels: Mapping[str, str] | None = None,
    title: str | None = None,
) -> Path:
    """:func:`mae_figure` saved to the PNG ``out``; returns ``out``."""
    return save(mae_figure(paths, metric, labels, title), out)


def mae_figure(
    paths: Sequence[str | Path],
    metric: str = "steady_state_mae_deg",
    labels: Mapping[str, str] | None = None,
    title: str | None = None,
) -> Figure:
    """Per-axis bars of a metric, one colour per summary (controller).

    Runs of a summary that share an arm length and a start are repeats (the seeds of a
    seed-combined summary): a bar is their mean, its error bar +-1 sample std over them
    (drawn where there are two or more; the legend says over what). Runs of different arm
    lengths or starts are never pooled into one bar: with one condition the groups are the
    three axes; with several, one panel per axis and one group per condition. A bar whose
    runs all left the envelope (metric undefined) is hatched and labelled ``left``.

    Args:
        paths: ``summary.json`` files or their dirs.
        metric: a per-axis metric of ``summary.json``.
        labels: display names by controller label.
        title: figure title (default: the scenario names).
    """
    summaries = load_summaries(paths)
    if not summaries:
        raise ValueError("plot_mae_bars needs at least one summary")
    conds = list(dict.fromkeys(c for s in summaries for c in run_conditions(s)))
    vary_arm = len({c[0] for c in conds}) > 1
    vary_start = len({c[1] for c in conds}) > 1
    colours = colour_map([s["controller"] for s in summaries])
    width = 0.8 / len(summaries)
    single = len(conds) == 1
    panels = 1 if single else 3
    fig = new_figure(
        7.0 if single else max(7.0, 0.55 * len(conds) * len(summaries) + 2.0),
        4.0 if single else 2.6 * panels + 0.8,
    )
    axes = np.atleast_1d(fig.subplots(panels, 1, squeeze=False)[:, 0])
    repeats = "seeds" if any("seed" in r for s in summaries for r in s["runs"]) else "runs"
    n_max = 1
    for p, ax in enumerate(axes):
        groups = [(a, conds[0]) for a in range(3)] if single else [(p, c) for c in conds]
        x = np.arange(len(groups))
        for j, s in enumerate(summaries):
            stats = [bar_stats(s, metric, c, a) for a, c in groups]
            mean = np.array([b.mean if b and b.n_finite else 0.0 for b in stats])
            std = np.array([b.std if b else 0.0 for b in stats])
            n_max = max([n_max] + [b.n for b in stats if b])
            pos = x - 0.4 + width * (j + 0.5)
            has_err = any(b is not None and b.n_finite > 1 for b in stats)
            ax.bar(
                pos,
                mean,
                width,
                yerr=std if has_err else None,
                capsize=3,
                color=colours[s["controller"]],
                label=display_name(s, dict(labels or {})) if p == 0 else None,
            )
            for k, b in enumerate(stats):
                if b is not None and b.n_finite == 0:
                    ax.bar(pos[k], 0, width, fill=False, hatch="//")
                    word = "left" if b.n_left == b.n else "n/a"
                    ax.annotate(word, (pos[k], 0), ha="center", va="bottom", fontsize=7)
        if single:
            ax.set_xticks(x, [f"{a}" for a in AXES])
        else:
            ax.set_xticks(
                x, [condition_label(c, vary_arm, vary_start) for _, c in groups], fontsize=7
            )
            ax.set_title(AXES[p], fontsize=9, loc="left")
        ax.set_ylabel(METRIC_LABELS.get(metric, metric), fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    err_note = (
        f"bar: mean over {repeats}, error bar: +-1 sample std over {repeats}"
        if n_max > 1
        else "one run per bar (no error bar)"
    )
    axes[0].legend(fontsize=8, title=err_note, title_fontsize=7)
    head = title or ", ".join(dict.fromkeys(s["scenario"]["name"] for s in summaries))
    fig.suptitle(head)
    return fig


def plot_error_vs_arm_length(
    paths: Sequence[str | Path],
    out: str | Path,
    labels: Mapping[str, str] | None = None,
    title: str | None = None,
    logy: bool = False,
) -> Path:
    """Sum over the three axes of the IAE (deg s) against arm length (m), one line per
    summary (Fig. 11). Runs with the same arm length (several starts) are averaged; arm
    lengths where a run left the envelope are marked with an ``x`` at the top.

    Args:
        paths: ``summary.json`` files or their dirs.
        out: PNG path.
        labels: display names by controller label.
        title: figure title.
        logy: logarithmic y axis.

    Returns:
        ``out``.
    """
    summaries = load_summaries(paths)
    if not summaries:
        raise ValueError("plot_error_vs_arm_length needs at least one summary")
    colours = colour_map([s["controller"] for s in summaries])
    fig = new_figure(7.0, 4.0)
    ax = fig.subplots()
    top = blended_transform_factory(ax.transData, ax.transAxes)
    for s in summaries:
        arm = run_metric(s, "arm_length")
        total = run_metric(s, "iae_deg_s").sum(axis=1)
        xs = np.unique(arm)
        ys = np.array(
            [
                np.nanmean(total[arm == a]) if np.isfinite(total[arm == a]).any() else np.nan
                for a in xs
            ]
        )
        failed = np.array([bool(np.isnan(total[arm == a]).any()) for a in xs])
        c = colours[s["controller"]]
        ax.plot(xs, ys, "o-", color=c, label=display_name(s, dict(labels or {})))
        if failed.any():
            ax.plot(
                xs[failed], np.full(failed.sum(), 0.97), "x", color=c, ms=9, mew=2, transform=top
            )
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel("arm length L [m]")
    ax.set_ylabel("sum of |error| over axes, IAE [deg s]")
    ax.set_title(title or "error vs arm length (x: left the envelope)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, out)
