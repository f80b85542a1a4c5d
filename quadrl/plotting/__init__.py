"""Figures of Sec. IV from saved files only (``trajectories.npz``, ``summary.json``, training
CSV logs), never from a live env. matplotlib on Agg canvases; no torch import.

Command line: ``python -m quadrl.plotting --help``.
"""

from quadrl.plotting.bars import plot_error_vs_arm_length, plot_mae_bars
from quadrl.plotting.param_map import plot_param_map
from quadrl.plotting.responses import plot_attitude_responses
from quadrl.plotting.robustness import plot_robustness_map
from quadrl.plotting.training import (
    block_mean,
    group_runs_by_variant,
    plot_training_curves,
    read_scalars,
    seed_average,
)

__all__ = [
    "block_mean",
    "group_runs_by_variant",
    "plot_attitude_responses",
    "plot_error_vs_arm_length",
    "plot_mae_bars",
    "plot_param_map",
    "plot_robustness_map",
    "plot_training_curves",
    "read_scalars",
    "seed_average",
]
