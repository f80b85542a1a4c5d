"""Attitude responses (Figs. 8, 10, 12, 15, 19) from saved ``trajectories.npz`` files."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from numpy.typing import NDArray

from quadrl.plotting._common import AXIS_LABELS, colour_map, new_figure, save
from quadrl.results.io import TRAJECTORIES_FILE, Trajectories

ZOOM_FRACTION = 0.3
"""An inset zooms on the transient when it is over before this share of the run."""
RUN_CMAP = "viridis"


def _load(path: str | Path) -> Trajectories:
    p = Path(path)
    return Trajectories.load(p / TRAJECTORIES_FILE if p.is_dir() else p)


@dataclass
class Trace:
    """One drawn line of one axis: ``y`` (deg, NaN after an exit) against ``t`` (s)."""

    t: NDArray[np.float64]
    y: NDArray[np.float64]
    colour: str | tuple[float, ...]
    label: str | None
    exit_index: int | None = None
    band: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None


def masked_attitude(t: Trajectories, run: int, axis: int) -> NDArray[np.float64]:
    """``(T+1,)`` attitude (deg) of one run and axis, NaN once it has left the envelope."""
    return np.where(t.alive[run], t.attitude_deg[run, :, axis], np.nan)


def _exit_index(t: Trajectories, run: int) -> int | None:
    """Last sample inside the envelope of a run that left it, else None."""
    alive = t.alive[run]
    return None if alive[-1] else int(np.argmax(~alive)) - 1


def transient_end_s(trajs: Sequence[Trajectories], runs: Sequence[Sequence[int]]) -> float:
    """When the last drawn trace stops moving much: the latest time at which any axis'
    ``|error|`` still exceeds ``max(10 % of the largest initial error, 1 deg)``, or at which
    a run left the envelope (s)."""
    end = 0.0
    for t, idx in zip(trajs, runs, strict=True):
        if not idx:
            continue
        err = np.abs(t.error_deg[list(idx)])
        thresh = max(0.1 * float(np.nanmax(err[:, 0, :])), 1.0)
        alive = t.alive[list(idx)]
        big = (err > thresh).any(axis=-1) & alive
        for r in range(len(idx)):
            k = np.flatnonzero(big[r])
            last = int(k[-1]) + 1 if k.size else 0
            if not alive[r, -1]:
                last = max(last, int(np.argmax(~alive[r])))
            end = max(end, float(t.time[min(last, len(t.time) - 1)]))
    return end


def _runs_of(t: Trajectories, runs: Sequence[int] | None) -> list[int]:
    return list(range(t.num_runs)) if runs is None else [i for i in runs if i < t.num_runs]


def _run_colouring(t: Trajectories, idx: list[int]) -> tuple[NDArray[np.float64], str]:
    """What tells the runs of one file apart: the arm length if it varies, else the
    magnitude of the start (deg)."""
    arm = t.arm_length[idx]
    if np.ptp(arm) > 0:
        return arm, "arm length L [m]"
    return np.linalg.norm(t.initial_attitude_deg[idx], axis=1), "|initial attitude| [deg]"


def _draw(ax: Axes, traces: Sequence[Trace], lw: float) -> None:
    for tr in traces:
        if tr.band is not None:
            ax.fill_between(tr.t, tr.band[0], tr.band[1], color=tr.colour, alpha=0.2, lw=0)
        ax.plot(tr.t, tr.y, color=tr.colour, lw=lw, label=tr.label)
        if tr.exit_index is not None:
            k = tr.exit_index
            ax.plot(tr.t[k], tr.y[k], "x", color=tr.colour, ms=7, mew=1.5)


def _inset(ax: Axes, traces: Sequence[Trace], target: NDArray[np.float64], t_zoom: float) -> Axes:
    """An inset of the first ``t_zoom`` seconds (shaded in the panel), placed where the
    run has settled, away from the side the traces come from."""
    start = np.nanmean([tr.y[0] - target[0] for tr in traces]) if traces else 0.0
    box = (0.5, 0.08, 0.47, 0.42) if start < 0 else (0.5, 0.5, 0.47, 0.42)
    ins = ax.inset_axes(box)
    _draw(ins, traces, lw=1.0)
    ins.plot(traces[0].t if traces else [0.0], target, "k--", lw=0.7)
    ins.set_xlim(0.0, t_zoom)
    ins.set_title(f"first {t_zoom:.2g} s", fontsize=7, pad=2)
    ins.tick_params(labelsize=6)
    ins.grid(alpha=0.3)
    ax.axvspan(0.0, t_zoom, color="0.85", alpha=0.5, lw=0)  # the span the inset shows
    return ins


def plot_attitude_responses(
    paths: Sequence[str | Path],
    out: str | Path,
    runs: Sequence[int] | None = None,
    labels: Mapping[str, str] | None = None,
    title: str | None = None,
    inset: bool | None = None,
) -> Path:
    """:func:`responses_figure` saved to the PNG ``out``; returns ``out``."""
    return save(responses_figure(paths, runs, labels, title, inset), out)


def responses_figure(
    paths: Sequence[str | Path],
    runs: Sequence[int] | None = None,
    labels: Mapping[str, str] | None = None,
    title: str | None = None,
    inset: bool | None = None,
) -> Figure:
    """Per-axis attitude (deg) against time (s): one column per axis, rows by scenario.

    - Files of a scenario with one run each (Figs. 8, 15, 19): one row, one colour per
      controller; a controller given by several files (seeds) is drawn as the median
      over them with a min-max band (the legend, beside the row, says how many).
    - Files with several runs (arm lengths, starts: Figs. 10, 12): one row per controller
      (its first file), the runs coloured by arm length (or start magnitude) on a
      colour bar, so each run can be told apart.

    The target is dashed; a run that left the envelope ends at its exit, marked ``x``.
    When the transient is over early (before 30 % of the run), each panel gets an inset
    zoomed on it.

    Args:
        paths: ``trajectories.npz`` files or the dirs holding them.
        runs: run indices to draw (default all).
        labels: display names by controller label.
        title: figure title.
        inset: force the zoomed inset on (True) or off (False); None: automatic.
    """
    trajs = [_load(p) for p in paths]
    if not trajs:
        raise ValueError("plot_attitude_responses needs at least one trajectories file")
    names = dict(labels or {})
    colours = colour_map([t.controller for t in trajs])
    # rows: (scenario, controller or None for an overlay row, files)
    rows: list[tuple[str, str | None, list[Trajectories]]] = []
    for scen in dict.fromkeys(t.scenario for t in trajs):
        files = [t for t in trajs if t.scenario == scen]
        if max(len(_runs_of(t, runs)) for t in files) > 1:
            for c in dict.fromkeys(t.controller for t in files):
                rows.append((scen, c, [next(t for t in files if t.controller == c)]))
        else:
            rows.append((scen, None, files))
    fig = new_figure(12.0, 3.0 * len(rows) + 0.5)
    axes = np.atleast_2d(fig.subplots(len(rows), 3, squeeze=False))
    for row, (scen, ctrl, files) in enumerate(rows):
        idx = [_runs_of(t, runs) for t in files]
        duration = float(files[0].time[-1])
        t_end = transient_end_s(files, idx)
        zoom = inset if inset is not None else 0 < t_end <= ZOOM_FRACTION * duration
        t_zoom = min(duration, max(2.0 * t_end, 5 * files[0].dt))
        sm, what = None, ""
        if ctrl is not None:
            values, what = _run_colouring(files[0], idx[0])
            lo, hi = float(values.min()), float(values.max())
            norm = Normalize(lo, hi) if hi > lo else Normalize(lo - 1.0, hi + 1.0)
            sm = ScalarMappable(norm=norm, cmap=RUN_CMAP)
        for a in range(3):
            ax = axes[row, a]
            if sm is None:
                traces = _overlay_traces(files, idx, a, colours, names)
            else:
                traces = _run_traces(files[0], idx[0], a, values, sm)
            _draw(ax, traces, 1.5 if sm is None else 1.0)
            target = files[0].desired_deg[0, :, a]
            ax.plot(files[0].time, target, "k--", lw=0.8, label="target")
            if zoom and traces:
                _inset(ax, traces, target, t_zoom)
            who = "" if ctrl is None else f" ({names.get(ctrl, ctrl)})"
            ax.set_title(f"{scen}{who}: {AXIS_LABELS[a]}")
            ax.set_xlabel("time [s]")
            ax.set_ylabel("angle [deg]")
            ax.grid(alpha=0.3)
        if sm is None:
            # beside the row, where it hides no trace
            axes[row, 2].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
        else:
            fig.colorbar(sm, ax=list(axes[row]), label=what, shrink=0.9)
    if title:
        fig.suptitle(title)
    return fig


def _overlay_traces(
    files: Sequence[Trajectories],
    idx: Sequence[Sequence[int]],
    axis: int,
    colours: Mapping[str, str],
    names: Mapping[str, str],
) -> list[Trace]:
    """One trace per controller: its only file as is, or the median of its files (seeds)
    with a min-max band."""
    out = []
    for ctrl in dict.fromkeys(t.controller for t in files):
        mine = [(t, i) for t, i in zip(files, idx, strict=True) if t.controller == ctrl and i]
        if not mine:
            continue
        ys = np.stack([masked_attitude(t, i[0], axis) for t, i in mine])
        name = names.get(ctrl, ctrl)
        t0 = mine[0][0]
        if len(mine) == 1:
            out.append(Trace(t0.time, ys[0], colours[ctrl], name, _exit_index(t0, mine[0][1][0])))
            continue
        with np.errstate(all="ignore"):
            alive = np.isfinite(ys)
            med = np.where(alive.any(0), np.nanmedian(np.where(alive, ys, np.nan), axis=0), np.nan)
            lo = np.nanmin(np.where(alive, ys, np.inf), axis=0)
            hi = np.nanmax(np.where(alive, ys, -np.inf), axis=0)
        lo = np.where(alive.any(0), lo, np.nan)
        hi = np.where(alive.any(0), hi, np.nan)
        left = sum(_exit_index(t, i[0]) is not None for t, i in mine)
        note = f", {left} left the envelope" if left else ""
        label = f"{name} (median, min-max band of {len(mine)} seeds{note})"
        out.append(Trace(t0.time, med, colours[ctrl], label, None, (lo, hi)))
    return out


def _run_traces(
    t: Trajectories, idx: Sequence[int], axis: int, values: NDArray[np.float64], sm
) -> list[Trace]:
    return [
        Trace(t.time, masked_attitude(t, i, axis), sm.to_rgba(v), None, _exit_index(t, i))
        for i, v in zip(idx, values, strict=True)
    ]
