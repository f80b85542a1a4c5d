"""Evaluation file formats: ``trajectories.npz``, ``summary.json``, ``metrics.csv``.

numpy and the standard library only, so that :mod:`quadrl.plotting` reads results without
importing torch. Layouts (R runs, T control steps, T + 1 samples ``t_k = k dt``):

``trajectories.npz`` (``numpy.load`` without pickles)
    ``controller``, ``scenario`` (0-d str), ``dt`` (s), ``angle_limit_deg``,
    ``time`` ``(T+1,)`` s, ``attitude_deg`` / ``desired_deg`` / ``rates_deg``
    ``(R, T+1, 3)`` deg and deg/s, ``applied_action`` ``(R, T, 4)`` throttle applied over
    ``[t_k, t_{k+1})``, ``alive`` ``(R, T+1)`` bool (False from the first sample outside the
    envelope on), ``arm_length`` ``(R,)`` m, ``initial_attitude_deg`` ``(R, 3)``,
    ``hover_throttle`` ``(R,)``; where the scenario swept them, ``commanded_action``
    ``(R, T, 4)`` (the command before delay and lag) and ``param_<field>`` ``(R,)`` per
    swept ``scenario.params`` field.

``summary.json``
    ``{"format", "controller", "scenario": {...config...}, "dt", "duration_s",
    "num_runs", "metric_options": {...}, "airframe": {...env.params, "dtype"},
    "runs": [record, ...], "aggregate": {...}}``; a
    record is ``{"run", "controller", "scenario", "initial_attitude_deg": [3],
    "desired_attitude_deg": [3], "arm_length", "left_envelope", "params": {swept field:
    value}, "metrics": {name: [roll,
    pitch, yaw] or number}}``; ``aggregate[name]`` is ``{"mean", "std", "ci_low",
    "ci_high", "n"}`` over runs (finite values only). Non-finite numbers are written as the
    strings ``"inf"``, ``"-inf"``, ``"nan"`` (strict JSON); :func:`read_summary` turns them
    back into floats.

``metrics.csv``
    one row per run: run, controller, scenario, init_{roll,pitch,yaw}_deg, arm_length_m,
    left_envelope, ``param_<field>`` per swept field, then ``<metric>_{roll,pitch,yaw}``
    and the per-run metrics.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from dataclasses import field as dataclass_field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

FORMAT = "quadrl.eval/1"

SUMMARY_FILE = "summary.json"
METRICS_FILE = "metrics.csv"
TRAJECTORIES_FILE = "trajectories.npz"
RESULT_FILES = (SUMMARY_FILE, METRICS_FILE, TRAJECTORIES_FILE)
"""An eval result dir's files: one controller in one scenario (formats above)."""
AXES = ("roll", "pitch", "yaw")

PER_AXIS_METRICS = (
    "steady_state_mae_deg",
    "settling_time_s",
    "overshoot_pct",
    "rise_time_s",
    "iae_deg_s",
    "peak_rate_deg_s",
)
"""Metrics with one value per run and axis, ``(R, 3)``."""

PER_RUN_METRICS = (
    "control_effort",
    "saturation_fraction",
    "settled",
    "action_smoothness",
    "mean_motor_output",
    "time_left_envelope_s",
)
"""Metrics with one value per run, ``(R,)``."""


@dataclass
class Trajectories:
    """R runs of one controller in one scenario, as numpy arrays (see the module docstring).

    Attributes:
        controller: controller label, e.g. ``pd-param_iii`` or ``ppo_dwc_pd-param_iii``.
        scenario: scenario name.
        dt: control step (s).
        angle_limit_deg: half-width of the flight envelope (deg).
        time: ``(T+1,)`` s.
        attitude_deg: ``(R, T+1, 3)`` Euler angles (deg).
        desired_deg: ``(R, T+1, 3)`` target angles (deg).
        rates_deg: ``(R, T+1, 3)`` angular rates (deg/s).
        applied_action: ``(R, T, 4)`` applied rotor throttles in [0, 1].
        alive: ``(R, T+1)`` bool, True while inside the envelope.
        arm_length: ``(R,)`` m.
        initial_attitude_deg: ``(R, 3)`` deg.
        hover_throttle: ``(R,)`` per-rotor hover throttle ``total_lift / 4``.
        commanded_action: ``(R, T, 4)`` commanded throttles where they differ from the
            applied ones (delay or lag on), else None.
        params: ``{field: (R,)}`` values of the swept ``scenario.params`` fields.
    """

    controller: str
    scenario: str
    dt: float
    angle_limit_deg: float
    time: NDArray[np.float64]
    attitude_deg: NDArray[np.float64]
    desired_deg: NDArray[np.float64]
    rates_deg: NDArray[np.float64]
    applied_action: NDArray[np.float64]
    alive: NDArray[np.bool_]
    arm_length: NDArray[np.float64]
    initial_attitude_deg: NDArray[np.float64]
    hover_throttle: NDArray[np.float64]
    commanded_action: NDArray[np.float64] | None = None
    params: dict[str, NDArray[np.float64]] = dataclass_field(default_factory=dict)

    @property
    def commanded(self) -> NDArray[np.float64]:
        """``(R, T, 4)`` the commanded throttles (the applied ones without delay or lag)."""
        return self.applied_action if self.commanded_action is None else self.commanded_action

    @property
    def num_runs(self) -> int:
        return int(self.attitude_deg.shape[0])

    @property
    def error_deg(self) -> NDArray[np.float64]:
        """``(R, T+1, 3)`` attitude minus desired attitude (deg), not masked."""
        return self.attitude_deg - self.desired_deg

    @property
    def left_envelope(self) -> NDArray[np.bool_]:
        """``(R,)`` True where the run left the envelope within the horizon."""
        return ~self.alive[:, -1]

    @property
    def time_left_envelope_s(self) -> NDArray[np.float64]:
        """``(R,)`` time of the first sample outside the envelope (s); NaN if none."""
        first = np.argmax(~self.alive, axis=1)
        return np.where(self.left_envelope, self.time[first], np.nan)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {f.name: np.asarray(getattr(self, f.name)) for f in fields(self)[:_REQUIRED]}
        if self.commanded_action is not None:
            arrays["commanded_action"] = np.asarray(self.commanded_action)
        arrays.update({f"param_{k}": np.asarray(v) for k, v in self.params.items()})
        np.savez_compressed(path, **arrays)  # type: ignore[arg-type]
        return path

    @classmethod
    def load(cls, path: str | Path) -> Trajectories:
        with np.load(Path(path), allow_pickle=False) as data:
            required = fields(cls)[:_REQUIRED]
            missing = [f.name for f in required if f.name not in data.files]
            if missing:
                raise ValueError(f"{path} is not a quadrl trajectories file (missing {missing})")
            values: dict[str, Any] = {f.name: data[f.name] for f in required}
            if "commanded_action" in data.files:
                values["commanded_action"] = data["commanded_action"]
            values["params"] = {
                k.removeprefix("param_"): data[k] for k in data.files if k.startswith("param_")
            }
        for name in ("controller", "scenario"):
            values[name] = str(values[name])
        for name in ("dt", "angle_limit_deg"):
            values[name] = float(values[name])
        return cls(**values)


_REQUIRED = 13  # fields every trajectories file has; the optional ones follow


def to_jsonable(value: Any) -> Any:
    """Nested numpy values as plain JSON types; non-finite floats as strings."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        x = float(value)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return x
    return value


def _from_jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _from_jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_from_jsonable(v) for v in value]
    if value in ("nan", "inf", "-inf"):
        return float(value)
    return value


def write_json(path: str | Path, data: Mapping[str, Any]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(to_jsonable(data), indent=2, allow_nan=False) + "\n")
    return path


def read_summary(path: str | Path) -> dict[str, Any]:
    """A ``summary.json`` (or ``eval.json``) with ``"inf"``/``"nan"`` strings as floats."""
    data = json.loads(Path(path).read_text())
    if not isinstance(data, dict):
        raise ValueError(f"{path} does not hold a JSON object")
    return _from_jsonable(data)


def run_metric(summary: Mapping[str, Any], name: str) -> NDArray[np.float64]:
    """One metric of every run of a summary: ``(R, 3)`` or ``(R,)`` float64."""
    runs = summary["runs"]
    if name == "arm_length":
        return np.array([r["arm_length"] for r in runs], dtype=np.float64)
    if name == "left_envelope":
        return np.array([r["left_envelope"] for r in runs], dtype=bool).astype(np.float64)
    if name == "initial_attitude_deg":
        return np.array([r["initial_attitude_deg"] for r in runs], dtype=np.float64)
    if name.startswith("param_"):  # a swept scenario.params field
        key = name.removeprefix("param_")
        return np.array([r.get("params", {})[key] for r in runs], dtype=np.float64)
    return np.array([r["metrics"][name] for r in runs], dtype=np.float64)


def write_metrics_csv(path: str | Path, records: list[dict[str, Any]]) -> Path:
    """One row per run (see the module docstring)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ["run", "controller", "scenario"]
    swept = sorted(records[0].get("params", {})) if records else []
    header += [f"init_{a}_deg" for a in AXES] + ["arm_length_m", "left_envelope"]
    header += [f"param_{k}" for k in swept]
    header += [f"{m}_{a}" for m in PER_AXIS_METRICS for a in AXES] + list(PER_RUN_METRICS)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for r in records:
            m = r["metrics"]
            row = [r["run"], r["controller"], r["scenario"], *r["initial_attitude_deg"]]
            row += [r["arm_length"], int(bool(r["left_envelope"]))]
            row += [r["params"][k] for k in swept]
            row += [v for name in PER_AXIS_METRICS for v in m[name]]
            row += [m[name] for name in PER_RUN_METRICS]
            writer.writerow([_csv_cell(v) for v in row])
    return path


def _csv_cell(v: Any) -> Any:
    if isinstance(v, float | np.floating):
        return repr(float(v))
    return v
