"""What the reproduction study trains, evaluates and compares: training regimes,
variants, baselines, scenarios, budgets, the convergence rule, the verdict rule and the
paper's numbers (Sec. IV).

Everything here is a plain value; :mod:`quadrl.apps.reproduce.study` runs it. A study holds one
sub-study per training regime (``conf/regime/``), each with every variant (a "cell" is a
regime and a variant); ``docs/reproduction.md`` gives the budgets and their measurements.
"""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from quadrl.evaluation.scenarios import ScenarioConfig, get_scenario


@dataclass(frozen=True)
class Variant:
    """A trained variant.

    Attributes:
        key: :attr:`quadrl.config.TrainConfig.variant` of its runs (``ppo_pd-param_i``).
        display: name in figures and tables.
        overrides: the ``scripts/train.py`` overrides that select it.
    """

    key: str
    display: str
    overrides: tuple[str, ...]


_ON_POLICY = "algo.dwc.reuse=false"
VARIANTS: tuple[Variant, ...] = (
    Variant("ppo", "PPO", ("algo=ppo",)),
    Variant("ppo_dwc", "PPO-DWC", ("algo=ppo_dwc", _ON_POLICY)),
    Variant(
        "ppo_dwc_nojis", "PPO-DWC (no J_IS)", ("algo=ppo_dwc", "algo.dwc.is_loss=false", _ON_POLICY)
    ),
    Variant("ppo_dwc_reuse", "PPO-DWC + reuse", ("algo=ppo_dwc", "algo.dwc.reuse=true")),
    Variant("ppo_pd-param_i", "PPO-PD (I)", ("algo=ppo_pd", "sas=param_i")),
    Variant("ppo_pd-param_ii", "PPO-PD (II)", ("algo=ppo_pd", "sas=param_ii")),
    Variant("ppo_pd-param_iii", "PPO-PD (III)", ("algo=ppo_pd", "sas=param_iii")),
    Variant("ppo_dwc_pd-param_iii", "PPO-DWC-PD", ("algo=ppo_dwc_pd", _ON_POLICY)),
)
"""Every cell of a regime. PPO-DWC + reuse is DISC as published (Algorithm 1 line 9: the
last 64 batches reused while near-on-policy); the other DWC variants are on-policy. Each
variant is its own Hydra multirun over the seeds (a sweep is a Cartesian product)."""


@dataclass(frozen=True)
class RegimeBudget:
    """A regime's iteration size and default budget in the study.

    Attributes:
        name: the ``conf/regime/`` option.
        frames_per_batch: frames per iteration (what the regime sets).
        iterations: default iterations per run.
        convergence_every: iterations between convergence evaluations.
    """

    name: str
    frames_per_batch: int
    iterations: int
    convergence_every: int


REGIMES: dict[str, RegimeBudget] = {
    "paper": RegimeBudget("paper", 2048, 40, 2),
    "disc": RegimeBudget("disc", 2048, 40, 2),
    "default": RegimeBudget("default", 32_768, 100, 4),
}
"""Study budgets per regime (docs/reproduction.md gives the cost measurements)."""

BINDING_CUT = 0.05
"""The verdict rule: a claim about DWC is tested in a regime only if PPO's binding clip
fraction (``zero_grad_fraction_joint``, mean over the first half of the iterations and
over seeds) is at least this; elsewhere PPO's clip hardly acts, DWC and PPO optimise
nearly the same objective, and the claim is "not tested"."""

BASELINES: dict[str, str] = {
    "pd-param_i": "PD I alone",
    "pd-param_ii": "PD II alone",
    "pd-param_iii": "PD III alone",
    "pid": "PID",
}
"""Controller label -> display name of the baselines (``quadrl.evaluation.controllers``)."""

DISPLAY: dict[str, str] = {v.key: v.display for v in VARIANTS} | BASELINES

SCENARIO_NAMES = (
    "tracking",
    "robustness_size",
    "robustness_init",
    "stability",
    "worst_case",
    "robustness_grid",
)
NO_TRAJECTORIES = frozenset({"robustness_grid"})
"""Scenarios whose ``trajectories.npz`` is not kept (120 runs each; only the summary is
used)."""

TRAIN_OVERRIDES: tuple[str, ...] = (
    "logger=csv",
    "progress=false",
    "eval.enabled=false",
    "env.stagger_start=true",
)
QUICK_TRAIN_OVERRIDES: tuple[str, ...] = (
    "env.num_envs=128",
    "collector.frames_per_batch=4096",
    "env.episode_length_s=1.0",
)
FULL_FRAMES_PER_BATCH = 32_768  # conf/config.yaml
QUICK_FRAMES_PER_BATCH = 4096

FULL_FRAMES = 100 * FULL_FRAMES_PER_BATCH
"""3,276,800 frames (100 iterations): the default regime's budget per run."""
QUICK_FRAMES = 10 * QUICK_FRAMES_PER_BATCH
QUICK_REGIMES = ("default",)
QUICK_VARIANTS = (
    "ppo",
    "ppo_dwc",
    "ppo_pd-param_i",
    "ppo_pd-param_ii",
    "ppo_pd-param_iii",
    "ppo_dwc_pd-param_iii",
)
"""``--quick`` trains the six variants every figure and claim needs (reuse and J_IS-less DWC
are left to tests/training/test_regimes.py: the smoke test stays inside the suite's time)."""

LARGE_ARM_M = 0.9
"""Claim 3 compares on arm lengths >= this (m): where this repo's PID oscillates
(``docs/pid_tuning.md``: it settles at 0.8 m and oscillates from 0.9 m)."""


@dataclass(frozen=True)
class ConvergenceRule:
    """Operational definition of "converged" (claims 1, 4, 6, 8).

    A run has converged at the first logged frame from which its smoothed ``eval_return``
    (the deterministic evaluation from fixed starts, :mod:`quadrl.training.convergence`;
    ``return_mean`` for runs without it) stays at or above a threshold common to all
    variants of a regime (they share one reward):
    ``T = R_lo + fraction * (R_hi - R_lo)``, with ``R_lo`` the lowest smoothed value of
    any run and ``R_hi`` the lowest across variants of the seed-mean final return (mean
    of the points in the last ``final_fraction`` of the frames). Smoothing: trailing mean
    over ``smooth_fraction`` of the run's frames. A run that never stays above ``T`` is
    censored at its budget.

    Attributes:
        fraction: how far from the worst to the common final level ``T`` lies.
        final_fraction: share of the frames whose points make the final return.
        smooth_fraction: width of the trailing mean, share of the frames.
        sensitivity: other fractions reported next to the verdicts.
    """

    fraction: float = 0.9
    final_fraction: float = 0.1
    smooth_fraction: float = 0.05
    sensitivity: tuple[float, ...] = (0.8, 0.95)

    def __post_init__(self) -> None:
        for name in ("fraction", "final_fraction", "smooth_fraction"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 < v <= 1):
                raise ValueError(f"convergence.{name}={v!r} is invalid: expected 0 < x <= 1")


@dataclass(frozen=True)
class Paper:
    """Numbers the paper states (Sec. IV); iterations are the paper's."""

    seeds: int = 10
    iterations: int = 6000
    total_time_s: float = 1932.4
    dwc_iterations: int = 500
    dwc_time_s: float = 152.6
    ppo_iterations: int = 1500
    ppo_time_s: float = 482.4
    pd_iterations: int = 350
    pd_time_s: float = 105.0
    gpu: str = "NVIDIA GeForce GTX 1650 Ti laptop GPU, no parallel simulation"


PAPER = Paper()


def _quick_scenarios() -> dict[str, ScenarioConfig]:
    """Shorter scenarios for ``--quick`` (the same starts, fewer runs, 4 s)."""
    out = {}
    for name in SCENARIO_NAMES:
        sc = replace(get_scenario(name), duration_s=4.0)
        if name == "robustness_size":
            sc = replace(sc, arm_length=[0.1, 0.31, 0.6, 0.9, 1.2])
        elif name == "robustness_init":
            sc = replace(sc, random_starts=6)
        elif name == "robustness_grid":
            sc = replace(
                sc,
                arm_length=[0.2, 0.5, 0.8, 1.1, 1.4],
                initial_attitude_deg=[[-10.0 * k] * 3 for k in range(1, 5)],
            )
        out[name] = sc
    return out


@dataclass(frozen=True)
class StudySpec:
    """One study: where it lives, its budget and its scenarios.

    Attributes:
        name: study name; the study dir is ``out / name``.
        out: parent dir of studies (``reports/``).
        seeds: seeds per variant (0 .. seeds - 1).
        frames: frames per run (rounded up to whole iterations: :attr:`run_frames`).
        jobs: parallel jobs (training and evaluation), one torch thread each.
        quick: the small smoke-test budget.
        frames_per_batch: frames per iteration (must match the training overrides).
        train_overrides: ``scripts/train.py`` overrides common to every run.
        scenarios: evaluation scenarios by name.
        convergence: the convergence rule.
        level: confidence level of every interval.
        regimes: the regimes of the study (top level), or the one regime of a sub-study.
        regime: the sub-study's regime (``None`` for the top level).
        variants: the variant keys trained in every regime.
    """

    name: str
    out: Path
    seeds: int
    frames: int | None
    jobs: int = 2
    quick: bool = False
    frames_per_batch: int = FULL_FRAMES_PER_BATCH
    train_overrides: tuple[str, ...] = TRAIN_OVERRIDES
    scenarios: dict[str, ScenarioConfig] = field(
        default_factory=lambda: {n: get_scenario(n) for n in SCENARIO_NAMES}
    )
    convergence: ConvergenceRule = field(default_factory=ConvergenceRule)
    level: float = 0.95
    regimes: tuple[str, ...] = ("paper", "disc", "default")
    regime: str | None = None
    variants: tuple[str, ...] = tuple(v.key for v in VARIANTS)

    def __post_init__(self) -> None:
        bad = [r for r in self.regimes if r not in REGIMES]
        if bad or not self.regimes:
            raise ValueError(
                f"--regimes={','.join(self.regimes)!r} is invalid: expected some of {list(REGIMES)}"
            )
        known = {v.key for v in VARIANTS}
        if not self.variants or any(v not in known for v in self.variants):
            raise ValueError(f"variants={self.variants!r} is invalid: expected some of {known}")
        if not self.name or "/" in self.name or self.name in (".", ".."):
            raise ValueError(f"--name={self.name!r} is invalid: expected a plain dir name")
        if self.seeds < 1:
            raise ValueError(f"--seeds={self.seeds!r} is invalid: expected >= 1")
        if self.jobs < 1:
            raise ValueError(f"--jobs={self.jobs!r} is invalid: expected >= 1")
        for regime in self.regimes:
            fpb = self.regime_frames_per_batch(regime)
            if self.frames is not None and self.frames < fpb:
                raise ValueError(
                    f"--frames={self.frames!r} is invalid: expected >= one iteration "
                    f"({fpb} frames in regime {regime})"
                )

    @property
    def iterations(self) -> int:
        """Iterations per run (a sub-study; the top level has one count per regime)."""
        if self.frames is None:
            return REGIMES[self.regimes[0]].iterations
        return math.ceil(self.frames / self.frames_per_batch)

    @property
    def run_frames(self) -> int:
        """Frames a run actually trains (whole iterations)."""
        return self.iterations * self.frames_per_batch

    @property
    def study_dir(self) -> Path:
        return self.out / self.name

    @property
    def runs_dir(self) -> Path:
        return self.study_dir / "runs"

    @property
    def eval_dir(self) -> Path:
        return self.study_dir / "eval"

    @property
    def figures_dir(self) -> Path:
        return self.study_dir / "figures"

    def regime_frames_per_batch(self, regime: str) -> int:
        return self.frames_per_batch if self.quick else REGIMES[regime].frames_per_batch

    def for_regime(self, regime: str) -> StudySpec:
        """The sub-study of one regime, in ``<study>/<regime>/``: the regime's iteration
        size, ``frames`` per run (the regime's default budget when ``frames`` is None) and
        ``regime=<name>`` first among the overrides."""
        budget = REGIMES[regime]
        fpb = self.regime_frames_per_batch(regime)
        frames = self.frames if self.frames is not None else budget.iterations * fpb
        every = 1 if self.quick else budget.convergence_every
        return replace(
            self,
            name=regime,
            out=self.study_dir,
            frames=frames,
            frames_per_batch=fpb,
            train_overrides=(f"regime={regime}",)
            + self.train_overrides
            + (f"eval.convergence_every={every}",),
            regimes=(regime,),
            regime=regime,
        )

    def sub_specs(self) -> list[StudySpec]:
        return [self.for_regime(r) for r in self.regimes]


QUICK_OUT = Path("outputs") / "reproduce"
"""Default parent dir of ``--quick`` studies: under ``outputs/``, which git ignores, so a
smoke test never writes into the tracked checkout."""


def quick_name(out: Path, now: dt.datetime | None = None) -> str:
    """A fresh study name ``quick-YYYY-mm-dd_HH-MM-SS`` (``-2``, ``-3``... if taken), so
    that ``--quick`` reruns without colliding with the runs of an earlier one."""
    base = f"quick-{(now or dt.datetime.now()).strftime('%Y-%m-%d_%H-%M-%S')}"
    name, k = base, 1
    while (out / name).exists():
        k += 1
        name = f"{base}-{k}"
    return name


def make_spec(
    name: str | None = None,
    out: str | Path | None = None,
    seeds: int | None = None,
    frames: int | None = None,
    jobs: int = 2,
    quick: bool = False,
    regimes: tuple[str, ...] | None = None,
) -> StudySpec:
    """The default (paper) study, or with ``quick`` the smoke-test one; ``None`` = the
    preset's value (``frames``: each regime's own budget, :data:`REGIMES`; ``out``:
    ``reports``; quick: ``outputs/reproduce/quick-<time>``)."""
    if quick:
        out = Path(out) if out is not None else QUICK_OUT
        return StudySpec(
            name=quick_name(out) if name is None else name,
            out=out,
            seeds=seeds if seeds is not None else 2,
            frames=frames if frames is not None else QUICK_FRAMES,
            jobs=jobs,
            quick=True,
            frames_per_batch=QUICK_FRAMES_PER_BATCH,
            train_overrides=TRAIN_OVERRIDES + QUICK_TRAIN_OVERRIDES,
            scenarios=_quick_scenarios(),
            regimes=QUICK_REGIMES if regimes is None else regimes,
            variants=QUICK_VARIANTS,
        )
    return StudySpec(
        name="paper" if name is None else name,
        out=Path(out) if out is not None else Path("reports"),
        seeds=seeds if seeds is not None else 10,
        frames=frames,
        jobs=jobs,
        regimes=tuple(REGIMES) if regimes is None else regimes,
    )
