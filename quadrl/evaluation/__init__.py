"""Evaluation of controllers on the scenarios of Sec. IV: batched rollouts, metrics, files.

- :mod:`~quadrl.results.metrics`: step-response metrics and statistics (numpy).
- :mod:`~quadrl.evaluation.scenarios`: scenario configs and their expansion into runs.
- :mod:`~quadrl.evaluation.controllers`: PD, PID and trained-policy controllers.
- :mod:`~quadrl.evaluation.rollout`: :func:`evaluate`, one batched rollout per scenario.
- :mod:`~quadrl.results.scoring` (the results core, re-exported here): the metrics of a
  batch and its saved outputs in the formats of :mod:`quadrl.results.io`
  (``summary.json``, ``metrics.csv``, ``trajectories.npz``).
- :mod:`~quadrl.evaluation.api`: :func:`end_of_training`, :func:`run_eval`.

Names are imported lazily, so that reading result files (``results``) does not import
torch. (The function ``rollout`` lives in :mod:`quadrl.evaluation.rollout`; it is not
re-exported, since the submodule of the same name would shadow it.)
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from quadrl.evaluation.api import end_of_training, run_eval, write_outputs
    from quadrl.evaluation.controllers import PDBaseline, PIDBaseline, PolicyController
    from quadrl.evaluation.report import format_table
    from quadrl.evaluation.rollout import evaluate
    from quadrl.evaluation.scenarios import SCENARIOS, ScenarioConfig, get_scenario
    from quadrl.results.io import Trajectories, read_summary
    from quadrl.results.scoring import EvalResult, MetricOptions, compute_metrics

_EXPORTS = {
    "end_of_training": "api",
    "run_eval": "api",
    "write_outputs": "api",
    "PDBaseline": "controllers",
    "PIDBaseline": "controllers",
    "PolicyController": "controllers",
    "Trajectories": "quadrl.results.io",
    "read_summary": "quadrl.results.io",
    "format_table": "report",
    "EvalResult": "quadrl.results.scoring",
    "MetricOptions": "quadrl.results.scoring",
    "compute_metrics": "quadrl.results.scoring",
    "evaluate": "rollout",
    "SCENARIOS": "scenarios",
    "ScenarioConfig": "scenarios",
    "get_scenario": "scenarios",
}

__all__ = [
    "SCENARIOS",
    "EvalResult",
    "MetricOptions",
    "PDBaseline",
    "PIDBaseline",
    "PolicyController",
    "ScenarioConfig",
    "Trajectories",
    "compute_metrics",
    "end_of_training",
    "evaluate",
    "format_table",
    "get_scenario",
    "read_summary",
    "run_eval",
    "write_outputs",
]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        where = _EXPORTS[name]
        module = importlib.import_module(where if "." in where else f"quadrl.evaluation.{where}")
        return getattr(module, name)
    raise AttributeError(f"module 'quadrl.evaluation' has no attribute {name!r}")
