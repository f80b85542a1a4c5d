"""Robustness map: start x arm length cells, colour = settling time."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from numpy.typing import NDArray

from quadrl.plotting._common import display_name, load_summaries, new_figure, save
from quadrl.results.io import run_metric

CMAP = "viridis"
NEVER_COLOUR = "0.8"
MAX_ANNOTATED_CELLS = 60


def start_label(start: Sequence[float]) -> str:
    """``[-15, -10, -10]`` deg as ``-15,-10,-10``."""
    return ",".join(f"{x:g}" for x in np.round(np.asarray(start, dtype=float), 1))


@dataclass(frozen=True)
class MapGrid:
    """One controller's runs on the (start, arm length) grid.

    Attributes:
        arms: ``(A,)`` arm lengths (m), ascending.
        starts: ``(S, 3)`` starts (deg), by magnitude.
        settle: ``(S, A)`` settling time of the slowest axis (s); ``inf`` = never settled
            within the run, NaN = no run at that cell.
        left: ``(S, A)`` the run left the envelope.
    """

    arms: NDArray[np.float64]
    starts: NDArray[np.float64]
    settle: NDArray[np.float64]
    left: NDArray[np.bool_]


def map_grid(
    summary: Mapping[str, Any], arms: NDArray[np.float64], starts: NDArray[np.float64]
) -> MapGrid:
    """The runs of a summary placed on the given grid (the worst run where a cell holds
    several, e.g. several seeds)."""
    arm = run_metric(summary, "arm_length")
    start = run_metric(summary, "initial_attitude_deg")
    settle = run_metric(summary, "settling_time_s").max(axis=1)  # NaN (left) -> NaN
    left = run_metric(summary, "left_envelope").astype(bool)
    settle = np.where(left | np.isnan(settle), np.inf, settle)
    grid = np.full((len(starts), len(arms)), np.nan)
    gleft = np.zeros(grid.shape, dtype=bool)
    for a, s, t, lft in zip(arm, start, settle, left, strict=True):
        j = int(np.argmin(np.abs(arms - a)))
        i = int(np.argmin(np.abs(starts - s).sum(axis=1)))
        grid[i, j] = t if np.isnan(grid[i, j]) else max(grid[i, j], t)
        gleft[i, j] |= bool(lft)
    return MapGrid(arms, starts, grid, gleft)


def _axes_of(summaries: Sequence[Mapping[str, Any]]) -> tuple[NDArray, NDArray]:
    arms = np.unique(np.concatenate([run_metric(s, "arm_length") for s in summaries]))
    starts = np.unique(
        np.concatenate([run_metric(s, "initial_attitude_deg") for s in summaries]), axis=0
    )
    order = np.lexsort((*starts.T[::-1], np.linalg.norm(starts, axis=1)))
    return arms, starts[order]


def plot_robustness_map(
    paths: Sequence[str | Path],
    out: str | Path,
    labels: Mapping[str, str] | None = None,
    title: str | None = None,
) -> Path:
    """:func:`robustness_figure` saved to the PNG ``out``; returns ``out``."""
    return save(robustness_figure(paths, labels, title), out)


def robustness_figure(
    paths: Sequence[str | Path],
    labels: Mapping[str, str] | None = None,
    title: str | None = None,
) -> Figure:
    """One panel per summary (controller): a cell per (start, arm length), coloured by the
    settling time of the slowest axis on a fixed scale from 0 to the run's duration (the
    range a settling time can take), and written in the cell where there is room. Grey:
    did not settle within the run; grey with a red ``x``: left the envelope; blank: no run.

    Use a scenario with a grid of starts and arm lengths, e.g. ``robustness_grid``; one
    start (``robustness_size``) gives one row, one arm length one column.

    Args:
        paths: ``summary.json`` files or their dirs.
        labels: display names by controller label.
        title: figure title.
    """
    summaries = load_summaries(paths)
    if not summaries:
        raise ValueError("plot_robustness_map needs at least one summary")
    arms, starts = _axes_of(summaries)
    duration = max(float(s["duration_s"]) for s in summaries)
    norm = Normalize(0.0, duration)
    cmap = colormaps[CMAP].with_extremes(bad=NEVER_COLOUR)
    width = max(4.5, 0.45 * len(arms) + 1.6)
    height = max(2.6, 0.32 * len(starts) + 1.8)
    fig = new_figure(width * len(summaries) + 1.2, height)
    axes = np.atleast_1d(fig.subplots(1, len(summaries), squeeze=False)[0])
    annotate = len(arms) * len(starts) <= MAX_ANNOTATED_CELLS
    image = None
    for ax, s in zip(axes, summaries, strict=True):
        g = map_grid(s, arms, starts)
        shown = np.ma.masked_invalid(g.settle)
        image = ax.imshow(shown, cmap=cmap, norm=norm, origin="lower", aspect="auto")
        empty = np.isnan(g.settle)
        if empty.any():  # no run there: blank, not "did not settle"
            ax.imshow(
                np.ma.masked_where(~empty, np.ones_like(g.settle)),
                cmap=ListedColormap(["white"]),
                origin="lower",
                aspect="auto",
            )
        li, lj = np.nonzero(g.left)
        ax.plot(lj, li, "x", color="red", ms=8, mew=2, ls="none")
        if annotate:
            for i, j in zip(*np.nonzero(np.isfinite(g.settle)), strict=True):
                v = g.settle[i, j]
                ink = "white" if norm(v) < 0.5 else "black"
                ax.text(j, i, f"{v:.1f}", ha="center", va="center", fontsize=7, color=ink)
        ax.set_xticks(range(len(arms)), [f"{a:g}" for a in arms], fontsize=7)
        ax.set_yticks(range(len(starts)), [start_label(x) for x in starts], fontsize=7)
        ax.set_xlabel("arm length L [m]")
        ax.set_ylabel("start [roll, pitch, yaw] [deg]")
        ax.set_title(display_name(s, dict(labels or {})))
    assert image is not None
    fig.colorbar(image, ax=list(axes), label="settling time [s]")
    handles = [
        Patch(facecolor=NEVER_COLOUR, edgecolor="0.5", label="did not settle within the run"),
        Line2D([], [], color="red", marker="x", ls="none", mew=2, label="left the envelope"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=8)
    band = summaries[0].get("metric_options", {}).get("band_deg", 1.0)
    note = f"settled: every axis within +-{band:g} deg from then to the end of the run"
    fig.suptitle(f"{title or 'robustness map'}\n{note}", fontsize=10)
    return fig
