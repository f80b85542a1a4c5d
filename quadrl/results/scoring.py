"""Metrics of a batch of trajectories, per-run records, aggregates and the saved outputs.

numpy only (no torch), like :mod:`quadrl.results.io`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from quadrl.results import metrics as m
from quadrl.results.io import (
    FORMAT,
    METRICS_FILE,
    PER_AXIS_METRICS,
    PER_RUN_METRICS,
    SUMMARY_FILE,
    TRAJECTORIES_FILE,
    Trajectories,
    write_json,
    write_metrics_csv,
)
from quadrl.results.stats import aggregate


@dataclass(frozen=True)
class MetricOptions:
    """Settings of the metrics.

    Attributes:
        band_deg: settling band half-width (deg); also the smallest initial error for
            which overshoot and rise time are defined.
        settling_hold_s: a run counts as settled only if it then stays in the band for at
            least this long before the end (s).
        steady_state_window_s: steady-state MAE window at the end of the run (s).
        rise_low: lower fraction of the rise time.
        rise_high: upper fraction of the rise time.
    """

    band_deg: float = 1.0
    settling_hold_s: float = 1.0
    steady_state_window_s: float = 2.0
    rise_low: float = 0.1
    rise_high: float = 0.9

    def __post_init__(self) -> None:
        if not self.band_deg > 0:
            raise ValueError(f"metrics.band_deg={self.band_deg!r} is invalid: expected > 0")
        if not self.settling_hold_s >= 0:
            raise ValueError(
                f"metrics.settling_hold_s={self.settling_hold_s!r} is invalid: expected >= 0 (s)"
            )
        if not self.steady_state_window_s > 0:
            raise ValueError(
                f"metrics.steady_state_window_s={self.steady_state_window_s!r} is invalid: "
                "expected > 0 (s)"
            )
        if not 0 <= self.rise_low < self.rise_high <= 1:
            raise ValueError(
                f"metrics.rise_low/high=({self.rise_low!r}, {self.rise_high!r}) are invalid: "
                "expected 0 <= low < high <= 1"
            )


def compute_metrics(
    traj: Trajectories, options: MetricOptions | None = None
) -> dict[str, NDArray[np.float64]]:
    """Every metric of every run: ``(R, 3)`` for :data:`PER_AXIS_METRICS`, ``(R,)`` for
    :data:`PER_RUN_METRICS` and ``"left_envelope"``.

    Errors after the first sample outside the envelope are masked (see
    :mod:`quadrl.results.metrics` for what a masked sample does to each metric).
    """
    o = options or MetricOptions()
    dt = traj.dt
    err = m.mask_after_exit(traj.error_deg, traj.alive)
    return {
        "steady_state_mae_deg": m.steady_state_mae(err, dt, o.steady_state_window_s),
        "settling_time_s": m.settling_time(err, dt, o.band_deg, o.settling_hold_s),
        "overshoot_pct": m.overshoot(err, o.band_deg),
        "rise_time_s": m.rise_time(err, dt, o.rise_low, o.rise_high, o.band_deg),
        "iae_deg_s": m.iae(err, dt),
        "peak_rate_deg_s": m.peak_rate(traj.rates_deg, traj.alive),
        "control_effort": m.control_effort(traj.applied_action, traj.hover_throttle, traj.alive),
        "saturation_fraction": m.saturation_fraction(traj.applied_action, traj.alive),
        "settled": m.settled(err, dt, o.band_deg, o.steady_state_window_s),
        "action_smoothness": m.action_smoothness(traj.commanded, traj.alive),
        "mean_motor_output": m.mean_motor_output(traj.applied_action, traj.alive),
        "time_left_envelope_s": traj.time_left_envelope_s,
        "left_envelope": traj.left_envelope.astype(np.float64),
    }


@dataclass
class EvalResult:
    """One controller in one scenario: trajectories, metrics and the settings used.

    Attributes:
        trajectories: the R runs.
        metrics: from :func:`compute_metrics`.
        scenario: the scenario config as a dict.
        options: metric settings.
        airframe: the simulated airframe (``EnvConfig.params`` as a dict; the scenario's
            arm lengths replace ``arm_length``) and the simulation dtype.
    """

    trajectories: Trajectories
    metrics: dict[str, NDArray[np.float64]]
    scenario: dict[str, Any] = field(default_factory=dict)
    options: MetricOptions = field(default_factory=MetricOptions)
    airframe: dict[str, Any] = field(default_factory=dict)

    @property
    def controller(self) -> str:
        return self.trajectories.controller

    @property
    def scenario_name(self) -> str:
        return self.trajectories.scenario

    def records(self) -> list[dict[str, Any]]:
        """One dict per run (the ``"runs"`` of ``summary.json``)."""
        t = self.trajectories
        out = []
        for i in range(t.num_runs):
            metrics: dict[str, Any] = {k: self.metrics[k][i].tolist() for k in PER_AXIS_METRICS}
            metrics.update({k: float(self.metrics[k][i]) for k in PER_RUN_METRICS})
            out.append(
                {
                    "run": i,
                    "controller": t.controller,
                    "scenario": t.scenario,
                    "initial_attitude_deg": t.initial_attitude_deg[i].tolist(),
                    "desired_attitude_deg": t.desired_deg[i, 0].tolist(),
                    "arm_length": float(t.arm_length[i]),
                    "left_envelope": bool(t.left_envelope[i]),
                    "params": {k: float(v[i]) for k, v in t.params.items()},
                    "metrics": metrics,
                }
            )
        return out

    def aggregates(self, level: float = 0.95) -> dict[str, dict[str, Any]]:
        """Mean, std and Student-t CI over the runs of every metric (finite values only)."""
        names = PER_AXIS_METRICS + PER_RUN_METRICS + ("left_envelope",)
        return {k: aggregate(self.metrics[k], level) for k in names}

    def summary(self) -> dict[str, Any]:
        """The content of ``summary.json`` (see :mod:`quadrl.results.io`)."""
        t = self.trajectories
        return {
            "format": FORMAT,
            "controller": t.controller,
            "scenario": dict(self.scenario, name=t.scenario),
            "dt": t.dt,
            "duration_s": float(t.time[-1]),
            "num_runs": t.num_runs,
            "metric_options": asdict(self.options),
            "airframe": self.airframe,
            "runs": self.records(),
            "aggregate": self.aggregates(),
        }

    def save(self, out_dir: str | Path) -> dict[str, Path]:
        """Write ``summary.json``, ``metrics.csv`` and ``trajectories.npz`` into ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        return {
            "summary": write_json(out / SUMMARY_FILE, self.summary()),
            "csv": write_metrics_csv(out / METRICS_FILE, self.records()),
            "trajectories": self.trajectories.save(out / TRAJECTORIES_FILE),
        }
