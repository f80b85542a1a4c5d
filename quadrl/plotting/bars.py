"""Per-axis MAE bars (Figs. 9, 16) and summed error against arm length (Fig. 11), from
saved ``summary.json`` files."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.transforms import blended_transform_factory

from quadrl.evaluation.io import AXES, run_metric
from quadrl.plotting._common import colour_map, display_name, load_summaries, new_figure, save


def plot_mae_bars(
    paths: Sequence[str | Path],
    out: str | Path,
    metric: str = "steady_state_mae_deg",
    labels: Mapping[str, str] | None = None,
    title: str | None = None,
) -> Path:
    """Grouped bars: one group per axis, one bar per summary (controller), height = mean
    over the runs, error bar = std over the runs (R > 1). A summary whose runs all left the
    envelope (metric undefined) gets a hatched empty bar labelled ``left``.

    Args:
        paths: ``summary.json`` files or their dirs.
        out: PNG path.
        metric: a per-axis metric of ``summary.json``.
        labels: display names by controller label.
        title: figure title (default: the scenario names).

    Returns:
        ``out``.
    """
    summaries = load_summaries(paths)
    if not summaries:
        raise ValueError("plot_mae_bars needs at least one summary")
    colours = colour_map([s["controller"] for s in summaries])
    fig = new_figure(7.0, 4.0)
    ax = fig.subplots()
    width = 0.8 / len(summaries)
    x = np.arange(3)
    for j, s in enumerate(summaries):
        v = run_metric(s, metric)
        finite = np.isfinite(v)
        n = finite.sum(axis=0)
        mean = np.where(n > 0, np.where(finite, v, 0).sum(axis=0) / np.maximum(n, 1), 0.0)
        std = np.array([v[finite[:, a], a].std(ddof=1) if n[a] > 1 else 0.0 for a in range(3)])
        pos = x - 0.4 + width * (j + 0.5)
        name = display_name(s, dict(labels or {}))
        ax.bar(
            pos,
            mean,
            width,
            yerr=std if len(v) > 1 else None,
            capsize=3,
            color=colours[s["controller"]],
            label=name,
        )
        for a in np.flatnonzero(n == 0):
            ax.bar(pos[a], 0, width, fill=False, hatch="//")
            ax.annotate("left", (pos[a], 0), ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, [f"{a}" for a in AXES])
    unit = "deg" if metric.endswith("_deg") else metric.rsplit("_", 1)[-1]
    ax.set_ylabel(f"{metric.replace('_', ' ')} [{unit}]")
    ax.set_title(title or ", ".join(dict.fromkeys(s["scenario"]["name"] for s in summaries)))
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, out)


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
