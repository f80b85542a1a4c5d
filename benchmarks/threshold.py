"""The control-quality threshold of the training benchmark, scored by quadrl's evaluation.

Threshold (all variants), on the training airframe: the tracking test (start
[-30, -20, -10] deg, target 0, 10 s) has a steady-state MAE (last 2 s) < 1 deg on every
axis, and all of 20 seeded random starts (uniform in +-40 deg) settle: within 1 deg of the
target on every axis over the last 2 s of 10 s, never leaving the envelope. SAS variants
must also beat PD-III alone, which meets the first part: tracking IAE (sum over axes, deg
s) below PD-III's. Four more runs (arm lengths 0.7-1.0 m, start [-15, -10, -10] deg) are
reported for information only.

All 25 runs are one :class:`~quadrl.evaluation.scenarios.ScenarioConfig` (explicit starts
and arm lengths, zipped) flown by :func:`quadrl.evaluation.rollout.evaluate` (no resets;
float32, the training numerics) and scored by :mod:`quadrl.results.metrics`, the same code
that scores every evaluation and report.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase

from quadrl.config import EnvConfig, SasConfig, TrainConfig
from quadrl.controllers.laws import get_preset
from quadrl.envs.factory import make_env
from quadrl.evaluation.controllers import EvalController, PDBaseline
from quadrl.evaluation.rollout import evaluate
from quadrl.evaluation.scenarios import ScenarioConfig
from quadrl.results import metrics
from quadrl.results.scoring import MetricOptions

TRACK_START_DEG = (-30.0, -20.0, -10.0)
N_RANDOM, RANDOM_RANGE_DEG, EVAL_SEED = 20, 40.0, 2024
HORIZON_S, WINDOW_S, BAND_DEG = 10.0, 2.0, 1.0
ARM_LENGTHS, ARM_START_DEG = (0.7, 0.8, 0.9, 1.0), (-15.0, -10.0, -10.0)  # robustness I
OPTIONS = MetricOptions(band_deg=BAND_DEG, steady_state_window_s=WINDOW_S)


def threshold_scenario(env_cfg: EnvConfig) -> ScenarioConfig:
    """Run 0: the tracking test; runs 1..20: the seeded random starts (torch generator
    seeded with ``EVAL_SEED``); runs 21..24: the arm lengths. Target and nominal arm length
    from ``env_cfg``."""
    g = torch.Generator().manual_seed(EVAL_SEED)
    rand = (2 * torch.rand(N_RANDOM, 3, generator=g) - 1) * RANDOM_RANGE_DEG
    starts = [list(TRACK_START_DEG), *rand.tolist(), *[list(ARM_START_DEG)] * len(ARM_LENGTHS)]
    arms = [env_cfg.params.arm_length] * (1 + N_RANDOM) + list(ARM_LENGTHS)
    return ScenarioConfig(
        name="bench_threshold",
        initial_attitude_deg=starts,
        arm_length=arms,
        combine="zip",
        duration_s=HORIZON_S,
        desired_attitude_deg=list(env_cfg.desired_attitude_deg),
    )


@dataclass
class LivePolicy:
    """An :class:`~quadrl.evaluation.controllers.EvalController` for a policy that is still
    training: it acts as it is (no copy), on an env with the run's SAS.

    Args:
        policy: writes ``"action"`` from the env's tensordict.
        sas: the SAS config the policy trains with.
        label: name in messages.
    """

    policy: TensorDictModuleBase
    sas: SasConfig
    label: str = "policy"

    def make_env(
        self, env_cfg: EnvConfig, num_envs: int, device: str | torch.device, **kwargs: Any
    ) -> EnvBase:
        return make_env(env_cfg, self.sas, device, num_envs=num_envs, track_returns=False, **kwargs)

    def make_policy(self, env: EnvBase) -> TensorDictModuleBase:
        return self.policy


class Evaluator:
    """Deterministic batched evaluation of the threshold scenario on the run's airframe and
    device; ``__call__(policy)`` scores a policy trained with ``cfg.sas`` (or ``sas_cfg``)."""

    def __init__(self, cfg: TrainConfig, sas_cfg: SasConfig | None = None) -> None:
        self.env_cfg, self.device = cfg.env, cfg.device
        self.sas = cfg.sas if sas_cfg is None else sas_cfg
        self.scenario = threshold_scenario(cfg.env)

    def __call__(self, policy: TensorDictModuleBase) -> dict[str, Any]:
        return self.score(LivePolicy(policy, self.sas))

    def score(self, controller: EvalController) -> dict[str, Any]:
        """The threshold's numbers for any evaluation controller."""
        res = evaluate(
            controller, self.scenario, self.env_cfg, self.device, OPTIONS, dtype=torch.float32
        )
        t = res.trajectories
        # a run that left the envelope counts at the limit (as in the reports)
        err = metrics.penalise_after_exit(t.error_deg, t.alive, t.angle_limit_deg)
        mae = metrics.steady_state_mae(err, t.dt, WINDOW_S)  # (R, 3) deg
        settled = res.metrics["settled"].astype(bool)  # every axis in band, never left
        left = t.left_envelope
        track_iae = float(res.metrics["iae_deg_s"][0].sum())  # NaN if it left
        arm = slice(1 + N_RANDOM, None)
        return {
            "track_mae": mae[0].tolist(),
            "track_ok": bool(~left[0] & (mae[0] < BAND_DEG).all()),
            "track_iae": track_iae if not left[0] else float("inf"),
            "settled": int(settled[1 : 1 + N_RANDOM].sum()),
            "arm_settled": int(settled[arm].sum()),
            "arm_mae_max": float(mae[arm].max()),
        }


def base_pass(m: dict[str, Any]) -> bool:
    """The threshold without the SAS variants' extra condition."""
    return m["track_ok"] and m["settled"] == N_RANDOM


def pd_reference(cfg: TrainConfig) -> dict[str, Any]:
    """PD-III alone on the bare env (the baseline that the SAS criterion must beat)."""
    return Evaluator(cfg).score(PDBaseline(get_preset("param_iii"), "param_iii"))


def passes_for(variant: str, pd: dict[str, Any]) -> Callable[[dict[str, Any]], bool]:
    """The threshold of ``variant``: SAS variants (``*_pd``) must also beat PD-III's
    tracking IAE ``pd["track_iae"]``."""
    if variant.endswith("_pd"):
        return lambda m: base_pass(m) and m["track_iae"] < pd["track_iae"]
    return base_pass


def describe(m: dict[str, Any]) -> str:
    mae = "/".join(f"{x:.2f}" for x in m["track_mae"])
    return (
        f"MAE {mae} deg, IAE {m['track_iae']:.1f} deg s, settled {m['settled']}/{N_RANDOM}"
        f", arm 0.7-1.0 m settled {m['arm_settled']}/{len(ARM_LENGTHS)} "
        f"(max MAE {m['arm_mae_max']:.2f} deg)"
    )
