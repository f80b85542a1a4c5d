"""Robustness map over two swept fields (e.g. arm length x rotor time constant): the
fraction of starts that settle in each cell."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize

from quadrl.plotting._common import display_name, load_summaries, new_figure, save
from quadrl.results.io import run_metric

AXIS_NAMES = {
    "arm_length": "arm length L [m]",
    "param_motor_tau_rise": "rotor time constant (rise) [s]",
    "param_motor_tau_fall": "rotor time constant (fall) [s]",
    "param_inertia_x": "inertia I_x [kg m^2]",
    "param_noise_attitude_deg": "attitude noise [deg]",
}


def plot_param_map(
    paths: Sequence[str | Path],
    out: str | Path,
    x: str = "arm_length",
    y: str = "param_motor_tau_rise",
    labels: Mapping[str, str] | None = None,
    title: str | None = None,
    titles: Sequence[str] | None = None,
) -> Path:
    """One panel per summary (controller): a cell per ``(x, y)`` value pair, coloured and
    labelled by the fraction of its runs (starts) that end settled (every axis within the
    band over the final window, never leaving the envelope; the ``settled`` metric).

    Args:
        paths: ``summary.json`` files or their dirs, from a scenario that sweeps ``x`` and
            ``y`` (``arm_length`` or ``param_<field>`` of ``scenario.params``).
        out: PNG path.
        x: run field on the horizontal axis. y: on the vertical axis.
        labels: display names by controller label.
        title: figure title.
        titles: panel titles, one per path (instead of the controller labels).

    Returns:
        ``out``.
    """
    summaries = load_summaries(paths)
    if not summaries:
        raise ValueError("plot_param_map needs at least one summary")
    norm = Normalize(0.0, 1.0)
    cmap = "RdYlGn"
    fig = new_figure(4.2 * len(summaries) + 1.2, 3.8)
    axes = np.atleast_1d(fig.subplots(1, len(summaries), squeeze=False)[0])
    names = (
        list(titles)
        if titles is not None
        else [display_name(s, dict(labels or {})) for s in summaries]
    )
    if len(names) != len(summaries):
        raise ValueError(f"titles: expected {len(summaries)}, got {len(names)}")
    for ax, s, name in zip(axes, summaries, names, strict=True):
        try:
            xs, ys = run_metric(s, x), run_metric(s, y)
        except KeyError as err:
            raise ValueError(f"{s['controller']}: the scenario did not sweep {err}") from None
        ok = run_metric(s, "settled")
        ux, uy = np.unique(xs), np.unique(ys)
        grid = np.full((len(uy), len(ux)), np.nan)
        for i, yv in enumerate(uy):
            for j, xv in enumerate(ux):
                cell = (xs == xv) & (ys == yv)
                if cell.any():
                    grid[i, j] = ok[cell].mean()
        ax.imshow(grid, origin="lower", cmap=cmap, norm=norm, aspect="auto")
        for i in range(len(uy)):
            for j in range(len(ux)):
                if np.isfinite(grid[i, j]):
                    ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(ux)), [f"{v:g}" for v in ux], rotation=90, fontsize=7)
        ax.set_yticks(range(len(uy)), [f"{v:g}" for v in uy], fontsize=7)
        ax.set_xlabel(AXIS_NAMES.get(x, x))
        ax.set_ylabel(AXIS_NAMES.get(y, y))
        ax.set_title(name)
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=list(axes), label="fraction settled")
    fig.suptitle(title or "robustness map: fraction of starts that settle")
    return save(fig, out)
