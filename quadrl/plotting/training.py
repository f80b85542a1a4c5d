"""Training curves averaged over seeds with +-std bands (Figs. 6, 7, 13, 14, 17, 18), read
from the CSV scalars of training runs (``<run_dir>/logs/train/scalars/<name>.csv``, lines
``step,value`` with step = collected frames)."""

from __future__ import annotations

import csv
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from quadrl.plotting._common import colour_map, new_figure, save
from quadrl.rundir import RunDir

logger = logging.getLogger(__name__)

METRIC_LABELS = {
    "loss_critic": "average value loss",
    "return_mean": "average accumulated reward",
    "episode_length_mean": "episode length [steps]",
    "fps": "frames per second [1/s]",
}


def scalar_path(run_dir: str | Path, name: str) -> Path:
    """``<run_dir>/logs/train/scalars/<name>.csv``, else the first ``logs/*/scalars`` match."""
    run_dir = Path(run_dir)
    path = RunDir(run_dir).scalar_csv(name)
    if path.is_file():
        return path
    found = sorted(run_dir.glob(f"{RunDir.LOGS}/*/scalars/{name}.csv"))
    if not found:
        raise FileNotFoundError(f"no scalar {name!r} under {run_dir}/{RunDir.LOGS}/*/scalars/")
    return found[0]


def read_scalars(run_dir: str | Path, name: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(steps, values)`` of one scalar, sorted by step; for a step logged twice (a
    resumed run) the last value wins.

    Returns:
        two ``(n,)`` float64 arrays.
    """
    by_step: dict[float, float] = {}
    with scalar_path(run_dir, name).open() as f:
        for row in csv.reader(f):
            if len(row) >= 2:
                try:
                    by_step[float(row[0])] = float(row[1])
                except ValueError:  # a header line
                    continue
    steps = np.array(sorted(by_step), dtype=np.float64)
    return steps, np.array([by_step[s] for s in steps], dtype=np.float64)


def block_mean(
    steps: NDArray[np.float64], values: NDArray[np.float64], group: int = 50
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Means of consecutive blocks of ``group`` points (the paper's "average value of each
    50 groups of data"); a trailing partial block is kept. ``group=1`` leaves the data as
    is. The x of a block is the mean of its steps.

    Returns:
        ``(ceil(n / group),)`` steps and values.
    """
    if group < 1:
        raise ValueError(f"group must be >= 1, got {group!r}")
    n = len(values)
    idx = np.arange(n) // group
    count = np.bincount(idx)
    return np.bincount(idx, steps) / count, np.bincount(idx, values) / count


def trailing_mean(values: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    """Trailing moving average over ``window`` points (fewer at the start); ``window=1``
    leaves the data as is.

    Returns:
        ``(n,)``.
    """
    if window < 1:
        raise ValueError(f"smoothing window must be >= 1, got {window!r}")
    c = np.concatenate(([0.0], np.cumsum(values)))
    i = np.arange(1, len(values) + 1)
    lo = np.maximum(0, i - window)
    return (c[i] - c[lo]) / (i - lo)


@dataclass(frozen=True)
class Curve:
    """One variant's curve: ``mean``/``std`` over ``n_seeds`` runs at ``steps`` (frames)."""

    steps: NDArray[np.float64]
    mean: NDArray[np.float64]
    std: NDArray[np.float64]
    n_seeds: int


def seed_average(
    run_dirs: Sequence[str | Path], name: str, group: int = 1, smooth: int = 1
) -> Curve:
    """Mean and sample std across runs of one scalar, optionally in blocks of ``group``
    points and smoothed by a trailing mean over ``smooth`` points.

    Runs are first put on a common step grid: the union of their logged steps inside the
    range that every run covers, each run linearly interpolated onto it (exact for runs of
    one config that log at the same steps; needed for scalars such as ``return_mean`` that
    are logged only when episodes end). Then :func:`block_mean` of the grid and
    :func:`trailing_mean` of each run, then the statistics across runs. The std of a single
    run is 0.
    """
    series = [read_scalars(d, name) for d in run_dirs]
    if not series:
        raise ValueError(f"no runs given for scalar {name!r}")
    empty = [str(d) for d, (x, _) in zip(run_dirs, series, strict=True) if len(x) == 0]
    if empty:
        raise ValueError(f"scalar {name!r} is empty in {empty}")
    lo = max(x[0] for x, _ in series)
    hi = min(x[-1] for x, _ in series)
    if lo > hi:
        raise ValueError(f"the runs' {name!r} logs do not overlap in steps: {lo} > {hi}")
    grid = np.unique(np.concatenate([x[(x >= lo) & (x <= hi)] for x, _ in series]))
    ys = np.stack(
        [
            trailing_mean(block_mean(grid, np.interp(grid, x, y), group)[1], smooth)
            for x, y in series
        ]
    )
    steps = block_mean(grid, grid, group)[0]
    std = ys.std(axis=0, ddof=1) if len(ys) > 1 else np.zeros_like(steps)
    return Curve(steps, ys.mean(axis=0), std, len(ys))


def group_runs_by_variant(paths: Sequence[str | Path]) -> dict[str, list[Path]]:
    """Training run dirs grouped by their trained variant (e.g. ``ppo_dwc_pd-param_iii``).

    A path is a run dir (holding ``config.yaml``) or a sweep dir (its sub-dirs with a
    ``config.yaml`` are taken). The variant is read from ``config.yaml``
    (:attr:`quadrl.config.TrainConfig.variant`).
    """
    # imported here, not at module level: the config schema imports torch (through the
    # airframe defaults of quadrl.dynamics) and the plotting modules stay torch-free
    from quadrl.config import load_train_config

    out: dict[str, list[Path]] = {}
    for p in map(Path, paths):
        runs = (
            [p]
            if RunDir(p).config.is_file()
            else sorted(q.parent for q in p.glob(f"*/{RunDir.CONFIG}"))
        )
        if not runs:
            raise FileNotFoundError(f"{p} is neither a training run dir nor a sweep dir")
        for run in runs:
            cfg = load_train_config(run)
            out.setdefault(cfg.variant, []).append(run)
    return out


def plot_training_curves(
    runs: Mapping[str, Sequence[str | Path]],
    out: str | Path,
    metrics: Sequence[str] = ("loss_critic", "return_mean"),
    group: int = 1,
    title: str | None = None,
    smooth: int = 1,
) -> Path:
    """:func:`training_figure` saved to the PNG ``out``; returns ``out``."""
    return save(training_figure(runs, metrics, group, title, smooth), out)


def training_figure(
    runs: Mapping[str, Sequence[str | Path]],
    metrics: Sequence[str] = ("loss_critic", "return_mean"),
    group: int = 1,
    title: str | None = None,
    smooth: int = 1,
) -> Figure:
    """Mean +- std over seeds of training scalars against collected frames, one panel per
    metric and one line per variant (Figs. 6/7: ``loss_critic`` = the paper's value loss,
    ``return_mean`` = its accumulated reward).

    By default every logged point is drawn (markers on curves of up to 30 points, so that a
    short run still shows its points); ``smooth`` and ``group`` are optional.

    Args:
        runs: run dirs by variant name (see :func:`group_runs_by_variant`).
        metrics: scalar names.
        group: block size of :func:`block_mean` (1: every logged point; the paper: 50).
        title: figure title (the smoothing is always stated under it).
        smooth: window of :func:`trailing_mean` in points (1: none).
    """
    if not runs:
        raise ValueError("plot_training_curves needs at least one variant")
    colours = colour_map(list(runs))
    fig = new_figure(5.5 * len(metrics), 4.0)
    axes = np.atleast_1d(fig.subplots(1, len(metrics), squeeze=False)[0])
    for ax, name in zip(axes, metrics, strict=True):
        for variant, dirs in runs.items():
            c = seed_average(dirs, name, group, smooth)
            col = colours[variant]
            marker = "o" if len(c.steps) <= 30 else None
            ax.plot(
                c.steps, c.mean, color=col, marker=marker, ms=3, label=f"{variant} (n={c.n_seeds})"
            )
            ax.fill_between(c.steps, c.mean - c.std, c.mean + c.std, color=col, alpha=0.2)
        ax.set_xlabel("collected frames")
        ax.set_ylabel(METRIC_LABELS.get(name, name))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    how = ["every logged point" if group == 1 else f"means of blocks of {group} log points"]
    if smooth > 1:
        how.append(f"trailing mean over {smooth} points")
    note = f"line: mean over seeds, band: +-1 std; {', '.join(how)}"
    fig.suptitle(f"{title}\n{note}" if title else note)
    return fig
