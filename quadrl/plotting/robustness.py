"""Robustness map: arm length x initial-attitude magnitude, colour = settling time."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize

from quadrl.evaluation.io import run_metric
from quadrl.plotting._common import display_name, load_summaries, new_figure, save


def plot_robustness_map(
    paths: Sequence[str | Path],
    out: str | Path,
    labels: Mapping[str, str] | None = None,
    title: str | None = None,
) -> Path:
    """One panel per summary (controller): each run a square at (arm length in m,
    ``|initial attitude|`` = Euclidean norm of the start in deg), coloured by its settling
    time (the slowest axis, s; shared colour scale). Runs that never settle are grey;
    runs that left the envelope are grey with a red ``x``.

    Use a scenario with a grid of starts and arm lengths, e.g. ``robustness_grid``.

    Args:
        paths: ``summary.json`` files or their dirs.
        out: PNG path.
        labels: display names by controller label.
        title: figure title.

    Returns:
        ``out``.
    """
    summaries = load_summaries(paths)
    if not summaries:
        raise ValueError("plot_robustness_map needs at least one summary")
    data = []
    for s in summaries:
        arm = run_metric(s, "arm_length")
        mag = np.linalg.norm(run_metric(s, "initial_attitude_deg"), axis=1)
        settle = run_metric(s, "settling_time_s").max(axis=1)
        left = run_metric(s, "left_envelope").astype(bool)
        data.append((arm, mag, settle, left))
    finite = np.concatenate([d[2][np.isfinite(d[2])] for d in data] + [np.zeros(1)])
    norm = Normalize(0.0, max(float(finite.max()), 1e-3))
    cmap = "viridis"
    fig = new_figure(4.5 * len(summaries) + 1.0, 4.0)
    axes = np.atleast_1d(fig.subplots(1, len(summaries), squeeze=False)[0])
    for ax, s, (arm, mag, settle, left) in zip(axes, summaries, data, strict=True):
        ok = np.isfinite(settle)
        ax.scatter(arm[ok], mag[ok], c=settle[ok], cmap=cmap, norm=norm, marker="s", s=90)
        ax.scatter(arm[~ok], mag[~ok], color="0.6", marker="s", s=90)
        ax.scatter(arm[left], mag[left], color="red", marker="x", s=50)
        ax.set_xlabel("arm length L [m]")
        ax.set_ylabel("|initial attitude| [deg]")
        ax.set_title(display_name(s, dict(labels or {})))
        ax.grid(alpha=0.3)
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=list(axes), label="settling time [s]")
    fig.suptitle(title or "robustness map (grey: never settles, x: left the envelope)")
    return save(fig, out)
