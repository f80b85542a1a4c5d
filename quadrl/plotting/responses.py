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
MAX_AIRFRAME_ROWS = 16
"""Runs on up to this many airframes get a row each (small multiples); more are pooled
into one row of medians with min-max bands."""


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


def airframe_label(t: Trajectories, run: int, fields: Sequence[str] | None = None) -> str:
    """What sets a run's airframe apart: its arm length and swept ``scenario.params``
    (``fields``: those of them to name; default all)."""
    names = ["arm_length", *t.params] if fields is None else list(fields)
    parts = [f"L = {float(t.arm_length[run]):g} m"] if "arm_length" in names else []
    parts += [f"{k} = {float(v[run]):g}" for k, v in t.params.items() if k in names]
    return ", ".join(parts)


def _airframes(
    files: Sequence[Trajectories], idx: Sequence[Sequence[int]]
) -> dict[str, list[tuple[Trajectories, int]]]:
    """``{airframe label: [(file, run), ...]}`` in order of first appearance; the label
    names the fields that vary over the runs."""
    values: dict[str, set[float]] = {}
    for t, runs in zip(files, idx, strict=True):
        columns = {"arm_length": t.arm_length, **t.params}
        for k, v in columns.items():
            values.setdefault(k, set()).update(float(v[i]) for i in runs)
    varying = [k for k, v in values.items() if len(v) > 1]
    out: dict[str, list[tuple[Trajectories, int]]] = {}
    for t, runs in zip(files, idx, strict=True):
        for i in runs:
            out.setdefault(airframe_label(t, i, varying), []).append((t, i))
    return out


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
    - Files with several runs on several airframes (arm lengths, swept
      ``scenario.params``: Fig. 10): small multiples, one row per airframe with every
      controller in its colour; a controller with several runs there (starts, seeds) is
      drawn as their median with a min-max band. Beyond :data:`MAX_AIRFRAME_ROWS`
      airframes, one row pools them all the same way. Overlaying every airframe's trace
      in one panel hid them in one solid band.
    - Files with several runs on one airframe (starts: Fig. 12): one row per controller
      (its first file), the runs coloured by start magnitude on a colour bar, so each
      run can be told apart.

    The target is dashed; a run that left the envelope ends at its exit, marked ``x``.
    When the transient is over early (before 30 % of the run), each panel but the small
    multiples gets an inset zoomed on it.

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
    rows: list[_Row] = []
    for scen in dict.fromkeys(t.scenario for t in trajs):
        files = [t for t in trajs if t.scenario == scen]
        idx = [_runs_of(t, runs) for t in files]
        if max(len(i) for i in idx) <= 1:  # one run per file: one overlay row
            members = [(t, i[0]) for t, i in zip(files, idx, strict=True) if i]
            rows.append(_Row(scen, None, None, members, "seeds"))
            continue
        groups = _airframes(files, idx)
        if len(groups) == 1:  # starts on one airframe: a row per controller, runs coloured
            for c in dict.fromkeys(t.controller for t in files):
                first = next(t for t in files if t.controller == c)
                rows.append(_Row(scen, c, None, [(first, i) for i in _runs_of(first, runs)]))
        elif len(groups) <= MAX_AIRFRAME_ROWS:  # small multiples: a row per airframe
            rows += [_Row(scen, None, label, m, "runs") for label, m in groups.items()]
        else:
            members = [m for ms in groups.values() for m in ms]
            rows.append(_Row(scen, None, f"all {len(groups)} airframes", members, "runs"))
    rows = [r for r in rows if r.members]
    if not rows:
        raise ValueError("plot_attitude_responses: no run to draw (check runs=)")
    small = [r.airframe is not None for r in rows]
    fig = new_figure(12.0, sum(2.0 if a else 3.0 for a in small) + 0.5)
    axes = np.atleast_2d(fig.subplots(len(rows), 3, squeeze=False))
    previous_legend: list[str] = []
    for row, r in enumerate(rows):
        files = []
        for t, _ in r.members:  # the row's files in order (Trajectories are not hashable)
            if not any(t is u for u in files):
                files.append(t)
        idx = [[i for u, i in r.members if u is t] for t in files]
        duration = float(files[0].time[-1])
        t_end = transient_end_s(files, idx)
        auto = r.airframe is None and 0 < t_end <= ZOOM_FRACTION * duration
        zoom = inset if inset is not None else auto
        t_zoom = min(duration, max(2.0 * t_end, 5 * files[0].dt))
        sm, what = None, ""
        if r.controller is not None:
            values, what = _run_colouring(files[0], idx[0])
            lo, hi = float(values.min()), float(values.max())
            norm = Normalize(lo, hi) if hi > lo else Normalize(lo - 1.0, hi + 1.0)
            sm = ScalarMappable(norm=norm, cmap=RUN_CMAP)
        for a in range(3):
            ax = axes[row, a]
            if sm is None:
                traces = _overlay_traces(r.members, a, colours, names, r.unit)
            else:
                traces = _run_traces(files[0], idx[0], a, values, sm)
            _draw(ax, traces, 1.5 if sm is None and r.airframe is None else 1.0)
            target = files[0].desired_deg[0, :, a]
            ax.plot(files[0].time, target, "k--", lw=0.8, label="target")
            if zoom and traces:
                _inset(ax, traces, target, t_zoom)
            if r.airframe is not None:
                ax.set_title(f"{r.scenario}, {r.airframe}: {AXIS_LABELS[a]}", fontsize=7)
            else:
                who = "" if r.controller is None else f" ({names.get(r.controller, r.controller)})"
                ax.set_title(f"{r.scenario}{who}: {AXIS_LABELS[a]}")
            ax.set_xlabel("time [s]")
            ax.set_ylabel("angle [deg]")
            ax.grid(alpha=0.3)
        if sm is None:
            # beside the row, where it hides no trace; once for rows that repeat it
            legend = list(axes[row, 2].get_legend_handles_labels()[1])
            if legend != previous_legend or r.airframe is None:
                axes[row, 2].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
            previous_legend = legend
        else:
            fig.colorbar(sm, ax=list(axes[row]), label=what, shrink=0.9)
            previous_legend = []
    if title:
        fig.suptitle(title)
    return fig


@dataclass
class _Row:
    """One row of :func:`responses_figure`: the runs drawn in its three panels."""

    scenario: str
    controller: str | None  # the controller of a row of runs coloured on a colour bar
    airframe: str | None  # the airframe of a small-multiples row (or the pooled ones)
    members: list[tuple[Trajectories, int]]  # (file, run) pairs
    unit: str = "runs"  # what a median row pools: "seeds" (files) or "runs"


def _overlay_traces(
    members: Sequence[tuple[Trajectories, int]],
    axis: int,
    colours: Mapping[str, str],
    names: Mapping[str, str],
    unit: str = "seeds",
) -> list[Trace]:
    """One trace per controller: its only run as is, or the median of its runs (seeds, or
    starts and seeds on one airframe) with a min-max band."""
    out = []
    for ctrl in dict.fromkeys(t.controller for t, _ in members):
        mine = [(t, i) for t, i in members if t.controller == ctrl]
        ys = np.stack([masked_attitude(t, i, axis) for t, i in mine])
        name = names.get(ctrl, ctrl)
        t0 = mine[0][0]
        if len(mine) == 1:
            out.append(Trace(t0.time, ys[0], colours[ctrl], name, _exit_index(t0, mine[0][1])))
            continue
        with np.errstate(all="ignore"):
            alive = np.isfinite(ys)
            med = np.where(alive.any(0), np.nanmedian(np.where(alive, ys, np.nan), axis=0), np.nan)
            lo = np.nanmin(np.where(alive, ys, np.inf), axis=0)
            hi = np.nanmax(np.where(alive, ys, -np.inf), axis=0)
        lo = np.where(alive.any(0), lo, np.nan)
        hi = np.where(alive.any(0), hi, np.nan)
        left = sum(_exit_index(t, i) is not None for t, i in mine)
        note = f", {left} left the envelope" if left else ""
        label = f"{name} (median, min-max band of {len(mine)} {unit}{note})"
        out.append(Trace(t0.time, med, colours[ctrl], label, None, (lo, hi)))
    return out


def _run_traces(
    t: Trajectories, idx: Sequence[int], axis: int, values: NDArray[np.float64], sm
) -> list[Trace]:
    return [
        Trace(t.time, masked_attitude(t, i, axis), sm.to_rgba(v), None, _exit_index(t, i))
        for i, v in zip(idx, values, strict=True)
    ]
