"""Attitude responses (Figs. 8, 10, 12, 15, 19) from saved ``trajectories.npz`` files."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from quadrl.evaluation.io import Trajectories
from quadrl.plotting._common import AXIS_LABELS, colour_map, new_figure, save


def _load(path: str | Path) -> Trajectories:
    p = Path(path)
    return Trajectories.load(p / "trajectories.npz" if p.is_dir() else p)


def plot_attitude_responses(
    paths: Sequence[str | Path],
    out: str | Path,
    runs: Sequence[int] | None = None,
    labels: Mapping[str, str] | None = None,
    title: str | None = None,
) -> Path:
    """Per-axis attitude (deg) against time (s), several controllers overlaid.

    One row per scenario found in the files (in order of appearance), one column per axis;
    one colour per controller. Every selected run of a file is drawn (Fig. 10/12 style for
    multi-run scenarios); the target is dashed; a run that left the envelope is drawn up to
    its exit, marked with an ``x``.

    Args:
        paths: ``trajectories.npz`` files or the dirs holding them.
        out: PNG path.
        runs: run indices to draw (default all).
        labels: display names by controller label.
        title: figure title.

    Returns:
        ``out``.
    """
    trajs = [_load(p) for p in paths]
    if not trajs:
        raise ValueError("plot_attitude_responses needs at least one trajectories file")
    scenarios = list(dict.fromkeys(t.scenario for t in trajs))
    colours = colour_map([t.controller for t in trajs])
    fig = new_figure(12.0, 3.0 * len(scenarios) + 0.4)
    axes = np.atleast_2d(fig.subplots(len(scenarios), 3, squeeze=False))
    seen: set[tuple[str, str]] = set()
    for t in trajs:
        row = scenarios.index(t.scenario)
        idx = range(t.num_runs) if runs is None else [i for i in runs if i < t.num_runs]
        many = len(idx) > 1
        for i in idx:
            alive = t.alive[i]
            for a in range(3):
                ax = axes[row, a]
                y = np.where(alive, t.attitude_deg[i, :, a], np.nan)
                key = (t.scenario, t.controller)
                name = (labels or {}).get(t.controller, t.controller)
                ax.plot(
                    t.time,
                    y,
                    color=colours[t.controller],
                    lw=0.9 if many else 1.5,
                    alpha=0.7 if many else 1.0,
                    label=name if a == 0 and key not in seen else None,
                )
                if not alive[-1]:
                    k = int(np.argmax(~alive)) - 1
                    ax.plot(t.time[k], t.attitude_deg[i, k, a], "x", color=colours[t.controller])
            seen.add((t.scenario, t.controller))
        for a in range(3):
            axes[row, a].plot(t.time, t.desired_deg[0, :, a], "k--", lw=0.8)
    for row, scen in enumerate(scenarios):
        for a in range(3):
            ax = axes[row, a]
            ax.set_title(f"{scen}: {AXIS_LABELS[a]}")
            ax.set_xlabel("time [s]")
            ax.set_ylabel("angle [deg]")
            ax.grid(alpha=0.3)
        axes[row, 0].legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title)
    return save(fig, out)
