"""The study's numbers, read back from its files: training curves, convergence, and the
per-run scores of every controller in every scenario. numpy only (no torch).

Scores of a run that left the flight envelope: its attitude error counts as the envelope
limit (45 deg) on every axis from the first sample outside on, so that a crash scores
worse than any run that stays in ("penalised" MAE and IAE,
:func:`quadrl.results.metrics.penalise_after_exit`, scored by the same
:func:`~quadrl.results.metrics.steady_state_mae` and :func:`~quadrl.results.metrics.iae`
as the evaluation); the evaluation's own metrics are undefined (NaN) there.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from quadrl.apps.reproduce import stats
from quadrl.apps.reproduce.evaluate import baseline_dir, policy_dir
from quadrl.apps.reproduce.spec import BASELINES, StudySpec
from quadrl.apps.reproduce.sweep import RunRecord
from quadrl.plotting.training import read_scalars
from quadrl.results import metrics
from quadrl.results.io import (
    SUMMARY_FILE,
    TRAJECTORIES_FILE,
    Trajectories,
    read_summary,
    run_metric,
)
from quadrl.rundir import RunDir

Curve = tuple[NDArray[np.float64], NDArray[np.float64]]


@dataclass
class RunData:
    """One finished training run: summary numbers and the curves the claims use."""

    variant: str
    seed: int
    path: Path
    frames: int
    wall_time_s: float
    fps: float
    returns: Curve
    value_loss: Curve
    fps_curve: Curve
    eval_return: Curve = (np.zeros(0), np.zeros(0))
    diagnostics: dict[str, Curve] = field(default_factory=dict)

    @property
    def convergence_curve(self) -> Curve:
        """What convergence is measured on: the deterministic ``eval_return`` when the run
        logged it, else the training ``return_mean``."""
        return self.eval_return if self.eval_return[0].size else self.returns

    def early_mean(self, name: str, fraction: float = 0.5) -> float:
        """Mean of a diagnostic over the first ``fraction`` of the run's frames (NaN when
        the run did not log it)."""
        steps, values = self.diagnostics.get(name, (np.zeros(0), np.zeros(0)))
        sel = steps <= fraction * self.frames
        return float(np.mean(values[sel])) if sel.any() else math.nan

    def mean_of(self, name: str) -> float:
        steps, values = self.diagnostics.get(name, (np.zeros(0), np.zeros(0)))
        return float(np.mean(values)) if values.size else math.nan

    def elapsed_at(self, step: float) -> float:
        """Training wall-clock (s) when ``step`` frames were reached (``step / fps``, the
        loop's running average, interpolated)."""
        s, f = self.fps_curve
        if s.size == 0:
            return self.wall_time_s * step / max(self.frames, 1)
        return float(step / np.interp(step, s, f))


@dataclass(frozen=True)
class Convergence:
    """When a run converged: frames and training seconds; ``censored`` = never (both
    then hold the run's budget)."""

    frames: float
    seconds: float
    censored: bool


@dataclass
class Scores:
    """One controller (one seed) in one scenario, one entry per run of the scenario.

    Attributes:
        mae: penalised steady-state MAE, mean over axes (deg).
        iae: penalised IAE, sum over axes (deg s).
        settled: every axis settled (finite settling time; inside the envelope).
        settled_axes: ``(R, 3)`` per axis.
        left: left the envelope.
        arm: arm length (m).
    """

    mae: NDArray[np.float64]
    iae: NDArray[np.float64]
    settled: NDArray[np.bool_]
    settled_axes: NDArray[np.bool_]
    left: NDArray[np.bool_]
    arm: NDArray[np.float64]


DIAGNOSTICS = (
    "zero_grad_fraction_joint",
    "clip_fraction",
    "kl_approx",
    "alpha_is",
    "J_IS",
    "grad_norm",
    "reused_batches",
)
"""Clip activity logged every iteration (``zero_grad_fraction_joint``: the samples whose
gradient PPO's joint clip zeroes, or would zero at DWC's eps; ``clip_fraction``: for DWC
the per-dimension clip fraction, for PPO TorchRL's out-of-band fraction)."""


def load_run(record: RunRecord) -> RunData:
    summary = json.loads(RunDir(record.path).train_summary.read_text())

    def curve(name: str) -> Curve:
        try:
            return read_scalars(record.path, name)
        except FileNotFoundError:
            return np.zeros(0), np.zeros(0)

    return RunData(
        variant=record.variant,
        seed=record.seed,
        path=record.path,
        frames=int(summary["frames"]),
        wall_time_s=float(summary["wall_time_s"]),
        fps=float(summary.get("fps") or math.nan),
        returns=curve("return_mean"),
        value_loss=curve("loss_critic"),
        fps_curve=curve("fps"),
        eval_return=curve("eval_return"),
        diagnostics={k: c for k in DIAGNOSTICS if (c := curve(k))[0].size},
    )


def penalised_scores(summary: dict, traj: Trajectories | None) -> Scores:
    """:class:`Scores` of a saved result (from its trajectories when there are any,
    else from the summary's metrics, NaN where a run left the envelope)."""
    settle = run_metric(summary, "settling_time_s")
    settled_axes = np.isfinite(settle)
    left = run_metric(summary, "left_envelope").astype(bool)
    window = float(summary.get("metric_options", {}).get("steady_state_window_s", 2.0))
    if traj is not None:
        err = metrics.penalise_after_exit(traj.error_deg, traj.alive, traj.angle_limit_deg)
        mae = metrics.steady_state_mae(err, traj.dt, window).mean(axis=1)
        iae = metrics.iae(err, traj.dt).sum(axis=1)
    else:
        mae = run_metric(summary, "steady_state_mae_deg").mean(axis=1)
        iae = run_metric(summary, "iae_deg_s").sum(axis=1)
    return Scores(
        mae=mae,
        iae=iae,
        settled=settled_axes.all(axis=1) & ~left,
        settled_axes=settled_axes & ~left[:, None],
        left=left,
        arm=run_metric(summary, "arm_length"),
    )


def load_scores(result_dir: Path) -> Scores | None:
    summary_path = result_dir / SUMMARY_FILE
    if not summary_path.is_file():
        return None
    npz = result_dir / TRAJECTORIES_FILE
    traj = Trajectories.load(npz) if npz.is_file() else None
    return penalised_scores(read_summary(summary_path), traj)


@dataclass
class StudyData:
    """Everything the claims, tables and report need.

    Attributes:
        runs: finished runs by variant.
        failed: runs that did not finish.
        scores: ``scores[scenario][label][seed]``; a baseline's seed is ``-1``.
        convergence: per variant and seed, at the rule's default fraction.
        threshold: ``(T, R_lo, R_hi)`` of that fraction.
        final_return, final_value_loss: per variant and seed (``final_return`` of the
            convergence curve, see :attr:`RunData.convergence_curve`).
        auc: per variant and seed, the mean of the convergence curve over the run's frames
            (area under the curve / frames; higher is better).
    """

    spec: StudySpec
    runs: dict[str, list[RunData]]
    failed: list[RunRecord]
    scores: dict[str, dict[str, dict[int, Scores]]]
    convergence: dict[str, dict[int, Convergence]] = field(default_factory=dict)
    threshold: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    final_return: dict[str, dict[int, float]] = field(default_factory=dict)
    final_value_loss: dict[str, dict[int, float]] = field(default_factory=dict)
    auc: dict[str, dict[int, float]] = field(default_factory=dict)

    def binding_fraction(self, variant: str = "ppo", fraction: float = 0.5) -> list[float]:
        """Per seed, the mean ``zero_grad_fraction_joint`` of ``variant`` over the first
        ``fraction`` of the frames (the verdict rule's measure); runs without it left out."""
        vals = [
            r.early_mean("zero_grad_fraction_joint", fraction) for r in self.runs.get(variant, [])
        ]
        return [v for v in vals if math.isfinite(v)]

    def convergence_at(
        self, fraction: float
    ) -> tuple[dict[str, dict[int, Convergence]], tuple[float, float, float]]:
        """Convergence of every run for a threshold ``fraction`` (see ConvergenceRule)."""
        rule = self.spec.convergence
        smoothed = {
            v: [smooth_returns(r, rule.smooth_fraction) for r in runs]
            for v, runs in self.runs.items()
        }
        finals = {v: list(self.final_return.get(v, {}).values()) for v in self.runs}
        thr = stats.common_threshold(smoothed, finals, fraction)
        out: dict[str, dict[int, Convergence]] = {}
        for v, runs in self.runs.items():
            out[v] = {}
            for run, (steps, y) in zip(runs, smoothed[v], strict=True):
                hit = stats.first_sustained(steps, y, thr[0]) if math.isfinite(thr[0]) else None
                if hit is None:
                    out[v][run.seed] = Convergence(run.frames, run.wall_time_s, True)
                else:
                    out[v][run.seed] = Convergence(hit, run.elapsed_at(hit), False)
        return out, thr


def smooth_returns(run: RunData, smooth_fraction: float) -> Curve:
    steps, values = run.convergence_curve
    return steps, stats.trailing_mean(steps, values, smooth_fraction * run.frames)


def area_under_curve(run: RunData) -> float:
    """Trapezoid area under the convergence curve over ``[first logged frame, last]``,
    divided by that span (a mean level; with one point, that point)."""
    steps, values = run.convergence_curve
    if steps.size == 0:
        return math.nan
    if steps.size == 1:
        return float(values[0])
    area = float(np.sum(np.diff(steps) * (values[1:] + values[:-1]) / 2.0))
    return area / float(steps[-1] - steps[0])


def load_study(spec: StudySpec, records: list[RunRecord]) -> StudyData:
    """Read every finished run and every saved evaluation of the study."""
    runs: dict[str, list[RunData]] = {}
    for r in records:
        if r.ok:
            runs.setdefault(r.variant, []).append(load_run(r))
    for variant_runs in runs.values():
        variant_runs.sort(key=lambda r: r.seed)
    scores: dict[str, dict[str, dict[int, Scores]]] = {}
    for name in spec.scenarios:
        per: dict[str, dict[int, Scores]] = {}
        for variant, vruns in runs.items():
            for run in vruns:
                s = load_scores(policy_dir(spec.eval_dir, variant, run.seed) / name)
                if s is not None:
                    per.setdefault(variant, {})[run.seed] = s
        for label in BASELINES:
            s = load_scores(baseline_dir(spec.eval_dir, label) / name)
            if s is not None:
                per[label] = {-1: s}
        scores[name] = per
    data = StudyData(spec, runs, [r for r in records if not r.ok], scores)
    rule = spec.convergence
    for v, vruns in runs.items():
        data.final_return[v] = {
            r.seed: stats.final_mean(*r.convergence_curve, r.frames, rule.final_fraction)
            for r in vruns
        }
        data.auc[v] = {r.seed: area_under_curve(r) for r in vruns}
        data.final_value_loss[v] = {
            r.seed: stats.final_mean(*r.value_loss, r.frames, rule.final_fraction) for r in vruns
        }
    data.convergence, data.threshold = data.convergence_at(rule.fraction)
    return data
