"""What the robustness study trains and evaluates."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadrl.config import EnvConfig, ParamsConfig, register_configs, to_train_config
from quadrl.dynamics.randomization import draw, parse_distribution
from quadrl.evaluation.scenarios import ScenarioConfig, get_scenario, initial_attitudes

VARIANTS: dict[str, list[str]] = {
    "ppo-nominal": ["env=default", "algo=ppo"],
    "ppo-robust": ["env=robust", "regime=robust", "algo=ppo"],
    "ppo_dwc_pd-robust": ["env=robust", "regime=robust", "algo=ppo_dwc_pd"],
}
"""Study label -> the ``scripts/train.py`` overrides of the variant."""

BASELINES = ("pd-param_iii", "pid")
PAPER_ARMS = [round(0.1 * k, 1) for k in range(1, 13)]
LAGS = (0.0, 0.02, 0.05)
MAP_ARMS = [0.1, 0.3, 0.5, 0.7, 0.9, 1.1, 1.3]
MAP_TAUS = [0.0, 0.02, 0.04, 0.06, 0.08]
MAP_DELAYS = [0, 1, 2]
HELDOUT_AIRFRAMES = 16
HELDOUT_STARTS = 5


@dataclass
class RobustSpec:
    """Settings of one study.

    Attributes:
        out: report dir (``reports/robust``).
        seeds: training seeds of every variant.
        frames: training frames per run, by variant (default: ``default_frames``).
        default_frames: frames of a variant without an entry in ``frames``; None (the
            default) trains each variant for its config's ``collector.total_frames``
            (``regime=robust``: 9.8 M; the defaults: 3.3 M).
        variants: study labels to train (keys of :data:`VARIANTS`).
        quick: smoke-test sizes (tiny budgets, short scenarios).
        extra: overrides appended to every training command.
    """

    out: Path
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2, 3, 4])
    frames: dict[str, int] = field(default_factory=dict)
    default_frames: int | None = None
    variants: list[str] = field(default_factory=lambda: list(VARIANTS))
    quick: bool = False
    extra: list[str] = field(default_factory=list)

    def frames_of(self, variant: str) -> int | None:
        return self.frames.get(variant, self.default_frames)

    @property
    def runs_dir(self) -> Path:
        return self.out / "runs"

    @property
    def eval_dir(self) -> Path:
        return self.out / "eval"


def robust_env() -> EnvConfig:
    """The ``env=robust`` preset as a typed config (composed from ``conf/``)."""
    from hydra import compose, initialize_config_dir

    register_configs()
    conf = Path(__file__).resolve().parents[3] / "conf"
    with initialize_config_dir(str(conf), version_base="1.3"):
        cfg = compose("config", overrides=["env=robust"])
    return to_train_config(cfg).env


def _sensors(p: ParamsConfig) -> dict[str, Any]:
    keys = ("noise_attitude_deg", "noise_rates_deg", "bias_attitude_deg", "bias_rates_deg")
    return {k: getattr(p, k) for k in keys}


def scenarios(spec: RobustSpec) -> dict[str, tuple[ScenarioConfig, EnvConfig]]:
    """Scenario name -> (scenario, airframe and models it runs on)."""
    robust = robust_env()
    nominal = EnvConfig()
    duration = 4.0 if spec.quick else 10.0
    init = get_scenario("robustness_init")
    if spec.quick:
        init = dataclasses.replace(init, random_starts=4)
    init = dataclasses.replace(init, duration_s=duration)
    out: dict[str, tuple[ScenarioConfig, EnvConfig]] = {}
    arms = [0.1, 0.6, 1.2] if spec.quick else PAPER_ARMS
    # the paper's robustness protocol: case II's starts on every arm length of case I
    # the nominal airframe (tracking IAE against PD-III)
    out["nominal"] = (dataclasses.replace(init, name="nominal"), nominal)
    out["paper_arms"] = (dataclasses.replace(init, name="paper_arms", arm_length=arms), nominal)
    out["worst_case"] = (
        dataclasses.replace(get_scenario("worst_case"), duration_s=duration),
        nominal,
    )
    # rotor lag with the preset's sensor noise and bias on the nominal airframe
    for tau in LAGS:
        params = dataclasses.replace(
            ParamsConfig(), motor_tau_rise=tau, motor_tau_fall=tau, **_sensors(robust.params)
        )
        name = f"lag{tau:g}_noise"
        out[name] = (dataclasses.replace(init, name=name), EnvConfig(params=params))
    out["heldout"] = (_heldout(robust, init, spec.quick), nominal)
    starts = initial_attitudes(init)[:HELDOUT_STARTS]
    m_arms = [0.1, 0.7, 1.3] if spec.quick else MAP_ARMS
    out["map_tau"] = (
        ScenarioConfig(
            name="map_tau",
            initial_attitude_deg=starts.tolist(),
            arm_length=m_arms,
            params={"motor_tau_rise": MAP_TAUS, "motor_tau_fall": MAP_TAUS},
            params_zip=True,
            duration_s=duration,
        ),
        nominal,
    )
    out["map_delay"] = (
        ScenarioConfig(
            name="map_delay",
            initial_attitude_deg=starts.tolist(),
            arm_length=m_arms,
            params={"command_delay": MAP_DELAYS},
            duration_s=duration,
        ),
        nominal,
    )
    return out


def _heldout(robust: EnvConfig, init: ScenarioConfig, quick: bool) -> ScenarioConfig:
    """``HELDOUT_AIRFRAMES`` airframes drawn (seed 0) from the preset's held-out
    distribution, each flown from the first ``HELDOUT_STARTS`` starts (one zipped list)."""
    import torch

    dist = parse_distribution(robust.distributions["heldout"])
    n = 4 if quick else HELDOUT_AIRFRAMES
    g = torch.Generator().manual_seed(0)
    values = {k: draw(k, r, n, g, "cpu").numpy() for k, r in dist.items()}
    starts = initial_attitudes(init)[: 2 if quick else HELDOUT_STARTS]
    s_idx, a_idx = np.divmod(np.arange(len(starts) * n), n)
    return ScenarioConfig(
        name="heldout",
        initial_attitude_deg=starts[s_idx].tolist(),
        arm_length=values.pop("arm_length")[a_idx].tolist(),
        params={k: v[a_idx].tolist() for k, v in values.items()},
        combine="zip",
        duration_s=init.duration_s,
    )
