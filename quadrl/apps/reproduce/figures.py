"""The study's figures (paper Figs. 6-19 and robustness maps), drawn with
:mod:`quadrl.plotting` from the saved files only."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from quadrl import plotting
from quadrl.apps.reproduce.data import StudyData
from quadrl.apps.reproduce.evaluate import baseline_dir, policy_dir, seeds_dir
from quadrl.apps.reproduce.spec import BASELINES, DISPLAY, VARIANTS
from quadrl.results.io import SUMMARY_FILE

log = logging.getLogger(__name__)

PD_VARIANTS = ("ppo_pd-param_i", "ppo_pd-param_ii", "ppo_pd-param_iii")


@dataclass
class Figure:
    """A figure of the report: file name, caption, and the error if it could not be drawn."""

    file: str
    caption: str
    error: str | None = None


def _training(data: StudyData, variants: tuple[str, ...], out: Path, title: str) -> Path:
    runs = {DISPLAY[v]: [r.path for r in data.runs[v]] for v in variants if v in data.runs}
    if not runs:
        raise ValueError(f"no finished runs of {variants}")
    return plotting.plot_training_curves(runs, out, ("return_mean", "loss_critic"), 1, title)


def _result_dirs(data: StudyData, label: str, scenario: str, seeds: str = "all") -> list[Path]:
    """Result dirs of a controller: a baseline's one, or a policy's per seed (``all``,
    ``first``) or its seed-combined one (``combined``)."""
    ev = data.spec.eval_dir
    if label in BASELINES:
        d = baseline_dir(ev, label) / scenario
        return [d] if (d / SUMMARY_FILE).is_file() else []
    if seeds == "combined":
        d = seeds_dir(ev, label) / scenario
        return [d] if (d / SUMMARY_FILE).is_file() else []
    dirs = [policy_dir(ev, label, r.seed) / scenario for r in data.runs.get(label, [])]
    dirs = [d for d in dirs if (d / SUMMARY_FILE).is_file()]
    return dirs[:1] if seeds == "first" else dirs


def _collect(data: StudyData, labels: tuple[str, ...], scenario: str, seeds: str) -> list[Path]:
    dirs = [d for lab in labels for d in _result_dirs(data, lab, scenario, seeds)]
    if not dirs:
        raise ValueError(f"no {scenario} results of {labels}")
    return dirs


def _responses(data: StudyData, labels: tuple[str, ...], scenario: str, seeds: str):
    def draw(out: Path) -> Path:
        paths = _collect(data, labels, scenario, seeds)
        return plotting.plot_attitude_responses(paths, out, labels=DISPLAY)

    return draw


def figure_plan(data: StudyData) -> list[tuple[Figure, Callable[[Path], Path]]]:
    """Every figure: its file, caption and how to draw it."""
    n = data.spec.seeds
    all_variants = tuple(v.key for v in VARIANTS if v.key in data.runs)  # the trained ones
    plan: list[tuple[Figure, Callable[[Path], Path]]] = [
        (
            Figure(
                "fig06_07_training_ppo_vs_dwc.png",
                f"Figs. 6/7: return and value loss, PPO vs PPO-DWC, mean +- std over {n} seeds",
            ),
            lambda o: _training(data, ("ppo", "ppo_dwc"), o, "Figs. 6/7: PPO vs PPO-DWC"),
        ),
        (
            Figure(
                "fig13_14_training_ppo_pd.png",
                "Figs. 13/14: return and value loss, PPO vs PPO-PD (I, II, III)",
            ),
            lambda o: _training(data, ("ppo", *PD_VARIANTS), o, "Figs. 13/14: PPO vs PPO-PD"),
        ),
        (
            Figure(
                "fig17_18_training_ppo_dwc_pd.png",
                "Figs. 17/18: return and value loss, PPO-DWC-PD vs PPO-PD (III) vs PPO-DWC",
            ),
            lambda o: _training(
                data,
                ("ppo_dwc_pd-param_iii", "ppo_pd-param_iii", "ppo_dwc"),
                o,
                "Figs. 17/18: PPO-DWC-PD vs PPO-PD vs PPO-DWC",
            ),
        ),
        (
            Figure("training_all_variants.png", "All variants: return and value loss"),
            lambda o: _training(data, all_variants, o, "all variants"),
        ),
        (
            Figure(
                "fig08_tracking.png",
                f"Fig. 8: tracking from [-30, -20, -10] deg, PPO vs PPO-DWC, all {n} seeds",
            ),
            _responses(data, ("ppo", "ppo_dwc"), "tracking", "all"),
        ),
        (
            Figure(
                "fig09_tracking_mae.png",
                "Fig. 9: steady-state MAE per axis on the tracking test, mean +- std over seeds",
            ),
            lambda o: plotting.plot_mae_bars(
                _collect(data, ("ppo", "ppo_dwc"), "tracking", "combined"),
                o,
                labels=DISPLAY,
                title="Fig. 9: tracking, steady-state MAE (mean +- std over seeds)",
            ),
        ),
        (
            Figure(
                "fig10_robustness_size.png",
                "Fig. 10: arm lengths 0.1-1.2 m from [-15, -10, -10] deg, PID vs PPO vs "
                "PPO-DWC (first seed)",
            ),
            _responses(data, ("pid", "ppo", "ppo_dwc"), "robustness_size", "first"),
        ),
        (
            Figure(
                "fig11_error_vs_arm_length.png",
                "Fig. 11: IAE summed over axes against arm length (policies: mean over seeds)",
            ),
            lambda o: plotting.plot_error_vs_arm_length(
                _collect(
                    data, ("pid", "pd-param_iii", "ppo", "ppo_dwc"), "robustness_size", "combined"
                ),
                o,
                labels=DISPLAY,
                logy=True,
            ),
        ),
        (
            Figure("fig12_robustness_init.png", "Fig. 12: PPO-DWC from random starts (first seed)"),
            _responses(data, ("ppo_dwc",), "robustness_init", "first"),
        ),
        (
            Figure(
                "fig15_stability.png",
                "Fig. 15: stability test from [-30, -30, -30] deg: PD alone, PPO, PPO-PD "
                f"(all {n} seeds)",
            ),
            _responses(
                data,
                ("pd-param_i", "pd-param_ii", "pd-param_iii", "ppo", *PD_VARIANTS),
                "stability",
                "all",
            ),
        ),
        (
            Figure(
                "fig16_stability_mae.png",
                "Fig. 16: steady-state MAE per axis on the stability test, mean +- std over seeds",
            ),
            lambda o: plotting.plot_mae_bars(
                _collect(data, ("ppo", *PD_VARIANTS), "stability", "combined"),
                o,
                labels=DISPLAY,
                title="Fig. 16: stability test, steady-state MAE",
            ),
        ),
        (
            Figure(
                "fig19_worst_case.png",
                "Fig. 19: worst case L = 1.5 m from [-40, -40, -40] deg, PPO-DWC-PD vs "
                f"PPO-PD (III) vs PPO-DWC (all {n} seeds)",
            ),
            _responses(
                data, ("ppo_dwc_pd-param_iii", "ppo_pd-param_iii", "ppo_dwc"), "worst_case", "all"
            ),
        ),
    ]
    for label in (*all_variants, *BASELINES):
        seed_note = "" if label in BASELINES else " (first seed)"
        plan.append(
            (
                Figure(
                    f"robustness_map_{label}.png",
                    f"Robustness map, {DISPLAY[label]}{seed_note}: settling time over arm "
                    "length x start magnitude",
                ),
                _map(data, label),
            )
        )
    return plan


def _map(data: StudyData, label: str) -> Callable[[Path], Path]:
    def draw(out: Path) -> Path:
        return plotting.plot_robustness_map(
            _collect(data, (label,), "robustness_grid", "first"),
            out,
            labels=DISPLAY,
            title=f"robustness map: {DISPLAY[label]}",
        )

    return draw


def make_figures(data: StudyData) -> list[Figure]:
    """Draw every figure into ``<study>/figures/``; a figure that cannot be drawn (missing
    results) is recorded with its error instead of stopping the report."""
    out_dir = data.spec.figures_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = []
    for fig, draw in figure_plan(data):
        try:
            draw(out_dir / fig.file)
        except (ValueError, FileNotFoundError, KeyError) as err:
            fig.error = f"{type(err).__name__}: {err}"
            log.error("figure %s not drawn: %s", fig.file, fig.error)
        figures.append(fig)
    return figures
