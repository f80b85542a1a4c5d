"""Shared figure helpers: Agg canvases (no pyplot state), colours, loading."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from quadrl.results.io import SUMMARY_FILE, read_summary

AXIS_LABELS = ("roll $\\phi$", "pitch $\\theta$", "yaw $\\psi$")
PALETTE = (
    "#1f77b4",
    "#d62728",
    "#2ca02c",
    "#ff7f0e",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#17becf",
    "#7f7f7f",
    "#bcbd22",
)


def new_figure(width: float, height: float) -> Figure:
    """A figure on an Agg canvas (never the interactive backend)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, out: str | Path, dpi: int = 120) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out


def colour_map(labels: Sequence[str]) -> dict[str, str]:
    """One colour per distinct label, in order of first appearance."""
    out: dict[str, str] = {}
    for label in labels:
        if label not in out:
            out[label] = PALETTE[len(out) % len(PALETTE)]
    return out


def load_summaries(paths: Sequence[str | Path]) -> list[dict[str, Any]]:
    """``summary.json`` files (or the dirs holding them)."""
    out = []
    for p in paths:
        p = Path(p)
        out.append(read_summary(p / SUMMARY_FILE if p.is_dir() else p))
    return out


def display_name(summary_or_label: dict[str, Any] | str, labels: dict[str, str] | None) -> str:
    label = (
        summary_or_label if isinstance(summary_or_label, str) else summary_or_label["controller"]
    )
    return (labels or {}).get(label, label)
