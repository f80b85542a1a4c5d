"""A synthetic study on disk: run dirs with CSV curves and evaluation results of made-up
trajectories, laid out as ``scripts/reproduce.py`` writes them, so that the claims, the
figures and the report can be tested without training.

The numbers are designed so that each claim's verdict is known (see ``EXPECTED``).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from quadrl.apps.reproduce.evaluate import baseline_dir, combine_seeds, policy_dir
from quadrl.apps.reproduce.spec import NO_TRAJECTORIES, VARIANTS, StudySpec, make_spec
from quadrl.apps.reproduce.sweep import discover_runs
from quadrl.config import AlgoConfig, DwcConfig, SasConfig, TrainConfig
from quadrl.controllers.laws import get_preset
from quadrl.evaluation.scenarios import expand
from quadrl.results.io import Trajectories, write_json, write_metrics_csv
from quadrl.results.scoring import EvalResult, compute_metrics

FPB, ITERS, SEEDS = 32_768, 100, 3

# variant -> (time constant of the return curve in iterations, final return, final value loss)
CURVES = {
    "ppo": (25.0, -35.0, 40.0),
    "ppo_dwc": (8.0, -35.0, 30.0),
    "ppo_dwc_nojis": (10.0, -35.0, 30.0),
    "ppo_dwc_reuse": (6.0, -35.0, 30.0),
    "ppo_pd-param_i": (1.0, -30.0, 20.0),
    "ppo_pd-param_ii": (1.0, -15.0, 10.0),  # better than III: claim 5 must not hold
    "ppo_pd-param_iii": (1.0, -20.0, 5.0),
    "ppo_dwc_pd-param_iii": (1.0, -15.0, 4.0),
}
# label -> (decay time constant s, steady-state error deg, oscillation amplitude deg (axes))
RESPONSES = {
    "ppo": (0.5, 1.0, 0.0),
    "ppo_dwc": (0.3, 0.2, 0.0),
    "ppo_dwc_nojis": (0.3, 0.3, 0.0),
    "ppo_dwc_reuse": (0.3, 0.2, 0.0),
    "ppo_pd-param_i": (0.2, 0.3, 0.0),
    "ppo_pd-param_ii": (0.2, 0.2, 0.0),
    "ppo_pd-param_iii": (0.2, 0.1, 0.0),
    "ppo_dwc_pd-param_iii": (0.2, 0.05, 0.0),
    "pd-param_i": (0.2, 0.0, 15.0),
    "pd-param_ii": (0.2, 0.0, 0.0),
    "pd-param_iii": (0.15, 0.0, 0.0),
    "pid": (0.15, 0.0, 0.0),
}
EXPECTED = {
    "1": "holds",
    "2": "holds",
    "3": "holds",
    "4": "holds",
    "5": "does not hold",
    "6": "inconclusive",  # the SAS variants all converge at their first logged point
    "7": "does not hold",  # PD II settles yaw too
    "8": "holds",
}


PPO_BINDING = 0.1
"""PPO's binding clip fraction in the synthetic logs: above the verdict rule's cut."""


def _config(variant: str, seed: int) -> TrainConfig:
    base, _, sas = variant.partition("-")
    loss = "dwc" if base.startswith("ppo_dwc") else "clip"
    sas_cfg = SasConfig()
    if sas:
        g = get_preset(sas)
        sas_cfg = SasConfig(name=sas, k_p=list(g.k_p), k_d=list(g.k_d))
    dwc = DwcConfig(is_loss="nojis" not in base, reuse="reuse" in base)
    cfg = TrainConfig(seed=seed, algo=AlgoConfig(name=base, loss=loss, dwc=dwc), sas=sas_cfg)
    assert cfg.variant == variant
    return cfg


def _write_csv(path: Path, steps: np.ndarray, values: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{int(s)},{float(v)!r}\n" for s, v in zip(steps, values, strict=True)))


def write_run(
    runs_dir: Path, variant: str, seed: int, failed: bool = False, binding: float = PPO_BINDING
) -> Path:
    """A finished run dir (config.yaml, train_summary.json, an empty checkpoint.pt and the
    scalars the study reads), or with ``failed`` one that holds ``FAILED``."""
    run = runs_dir / "sweep_x" / f"{variant}_seed{seed}"
    run.mkdir(parents=True)
    cfg = _config(variant, seed)
    (run / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.structured(cfg)))
    if failed:
        (run / "FAILED").write_text("Traceback ...\nRuntimeError: boom\n")
        return run
    rng = np.random.default_rng(100 * seed + len(variant))
    tau, final, loss_final = CURVES[variant]
    k = np.arange(1, ITERS + 1)
    steps = k * FPB
    tau = tau * (1.0 + 0.1 * seed)
    returns = final - (final + 480.0) * np.exp(-(k - 1) / tau) + rng.normal(0, 0.3, ITERS)
    loss = loss_final + 500.0 * np.exp(-(k - 1) / tau) + rng.normal(0, 0.3, ITERS)
    fps = 40_000.0 + rng.normal(0, 200.0, ITERS)
    scalars = run / "logs" / "train" / "scalars"
    _write_csv(scalars / "return_mean.csv", steps, returns)
    # the deterministic evaluation every 2 iterations: the same curve, less noise
    _write_csv(scalars / "eval_return.csv", steps[::2], returns[::2])
    zero = binding if variant == "ppo" else 0.02
    _write_csv(scalars / "zero_grad_fraction_joint.csv", steps, np.full(ITERS, zero))
    _write_csv(scalars / "kl_approx.csv", steps, np.full(ITERS, 0.01))
    _write_csv(scalars / "loss_critic.csv", steps, loss)
    _write_csv(scalars / "fps.csv", steps, fps)
    frames = int(steps[-1])
    summary = {
        "variant": variant,
        "seed": seed,
        "frames": frames,
        "wall_time_s": frames / fps[-1],
        "fps": float(fps[-1]),
    }
    (run / "train_summary.json").write_text(json.dumps(summary))
    (run / "checkpoint.pt").write_bytes(b"")
    return run


def synthetic_result(label: str, scenario, seed: int) -> EvalResult:
    """An EvalResult of made-up responses: exponential decay to a steady-state error, an
    oscillation (PD I alone), PID oscillating from 0.9 m on."""
    runs = expand(scenario, 0.02, 0.31)
    t = np.arange(runs.num_steps + 1) * 0.02
    tau, ss, osc = RESPONSES[label]
    rng = np.random.default_rng(seed + 7)
    ss = ss * (1.0 + 0.1 * rng.standard_normal()) if ss else 0.0
    start = runs.initial_attitude_deg[:, None, :]
    att = start * np.exp(-t[None, :, None] / tau) + ss * (1 - np.exp(-t[None, :, None] / tau))
    amp = np.full((runs.num_runs, 1, 1), osc)
    if label == "pid":
        amp = np.where(runs.arm_length[:, None, None] >= 0.9, 3.0, 0.0)
    elif label in ("ppo", "ppo_dwc", "ppo_dwc_nojis", "ppo_dwc_reuse") and (
        scenario.name == "robustness_size"
    ):
        amp = np.where(runs.arm_length[:, None, None] >= 0.9, 0.5 + 0.1 * seed, 0.0)
    att = att + amp * np.sin(2 * np.pi * 2.0 * t)[None, :, None]
    n, steps = runs.num_runs, runs.num_steps
    traj = Trajectories(
        controller=label,
        scenario=scenario.name,
        dt=0.02,
        angle_limit_deg=45.0,
        time=t,
        attitude_deg=att,
        desired_deg=np.zeros_like(att),
        rates_deg=np.gradient(att, 0.02, axis=1),
        applied_action=np.full((n, steps, 4), 0.5),
        alive=np.ones((n, steps + 1), dtype=bool),
        arm_length=runs.arm_length.copy(),
        initial_attitude_deg=runs.initial_attitude_deg.copy(),
        hover_throttle=np.full(n, 0.5),
    )
    return EvalResult(traj, compute_metrics(traj), scenario.to_dict())


def _save(result: EvalResult, out: Path, name: str) -> None:
    if name in NO_TRAJECTORIES:
        write_json(out / "summary.json", result.summary())
        write_metrics_csv(out / "metrics.csv", result.records())
    else:
        result.save(out)


def build_study(
    root: Path, failed_seed: bool = False, binding: float = PPO_BINDING, regime: str = "default"
) -> StudySpec:
    """The synthetic sub-study of ``regime`` under ``root``; with ``failed_seed`` one more
    PPO run that failed; ``binding``: PPO's logged binding clip fraction."""
    spec = replace(
        make_spec("synthetic", root, quick=True, regimes=(regime,)).for_regime(regime),
        seeds=SEEDS,
        frames=FPB * ITERS,
        frames_per_batch=FPB,
    )
    for v in VARIANTS:
        for seed in range(SEEDS):
            write_run(spec.runs_dir, v.key, seed, binding=binding)
            for name, sc in spec.scenarios.items():
                out = policy_dir(spec.eval_dir, v.key, seed) / name
                _save(synthetic_result(v.key, sc, seed), out, name)
    if failed_seed:
        write_run(spec.runs_dir, "ppo", SEEDS, failed=True)
    for label in ("pd-param_i", "pd-param_ii", "pd-param_iii", "pid"):
        for name, sc in spec.scenarios.items():
            _save(synthetic_result(label, sc, 0), baseline_dir(spec.eval_dir, label) / name, name)
    combine_seeds(spec, discover_runs(spec.runs_dir))
    return spec


@pytest.fixture(scope="module")
def synthetic_study(tmp_path_factory) -> StudySpec:
    return build_study(tmp_path_factory.mktemp("study"), failed_seed=True)


@pytest.fixture
def expected_verdicts() -> dict[str, str]:
    """The verdict each claim must get on the synthetic study."""
    return dict(EXPECTED)


@pytest.fixture(scope="module")
def study_builder():
    """:func:`build_study`, for tests that need a synthetic study with other settings."""
    return build_study
