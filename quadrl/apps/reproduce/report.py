"""``REPORT.md`` (and ``claims.json``) of a study: set-up, budget, claims, tables, figures."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from quadrl.apps.reproduce import stats
from quadrl.apps.reproduce.claims import (
    Claim,
    convergence_sensitivity,
    fmt,
    fmt_ci,
    ppo_binding,
    primary_dwc,
)
from quadrl.apps.reproduce.data import StudyData
from quadrl.apps.reproduce.figures import Figure
from quadrl.apps.reproduce.spec import (
    BASELINES,
    BINDING_CUT,
    DISPLAY,
    LARGE_ARM_M,
    PAPER,
    VARIANTS,
    StudySpec,
)
from quadrl.apps.reproduce.sweep import portable
from quadrl.evaluation.scenarios import ScenarioConfig
from quadrl.results.io import write_json
from quadrl.results.tables import key_value_table, md_table

RULE_TEXT = (
    'For a claim "A is better than B" the per-seed differences d are oriented so that '
    "d > 0 supports the claim and paired by seed (a deterministic baseline is one number "
    "for every seed). With n >= 2 seeds the {level:.0%} Student-t interval of the mean "
    "difference decides: **holds** if it lies above 0, **does not hold** if it lies below 0 "
    "(the opposite is supported), **inconclusive** if it contains 0 or n < 2. A run that "
    "never converged is counted at its budget (a lower bound); such a run on the "
    "claimed-better side rules out *holds*, on the other side *does not hold*. A claim made "
    "of several primary findings holds only if all hold and does not hold if any does not. "
    "The PD laws alone are deterministic: one simulation, no interval. **Verdict rule:** a "
    "finding about DWC's effect (PPO-DWC or PPO-DWC-PD against a variant without DWC) is "
    "**not tested** in a regime where PPO's binding clip fraction (the share of samples "
    "whose gradient the joint clip zeroes, mean over the first half of training and over "
    "seeds) is below {cut:.0%}: there PPO's clip hardly acts and DWC changes almost nothing. "
    "Seconds (claim 8) are **not measured** unless one training job ran at a time."
)


def phase_table(meta: dict[str, Any]) -> str:
    """Wall time per phase of the study (``meta["phases"]``)."""
    phases = meta.get("phases", {})
    return key_value_table(
        {k: fmt(v, "s") if isinstance(v, float | int) else v for k, v in phases.items()},
        ("phase", "wall time"),
    )


QUICK_CAVEAT = (
    "Quick mode: a smoke-test budget and shortened scenarios. These verdicts exercise the "
    "pipeline and say nothing about the paper."
)


def claims_text_table(claims: Sequence[Claim], quick: bool = False) -> str:
    """The claims table as plain text (printed at the end of a study); with ``quick`` the
    smoke-test caveat above and below it."""
    rows = []
    for c in claims:
        head = next((f for f in c.findings if f.primary), None)
        diff = ""
        if head is not None:
            what = f"d = {head.diff}" if head.comparison is not None else head.a
            diff = f"{head.key} {head.name}: {what}"
        rows.append((c.id, c.verdict, c.title, diff))
    w = [max(len(str(r[i])) for r in rows + [("#", "verdict", "claim", "")]) for i in range(3)]
    lines = [f"{'#':<{w[0]}}  {'verdict':<{w[1]}}  {'claim':<{w[2]}}  first primary finding"]
    lines += [f"{r[0]:<{w[0]}}  {r[1]:<{w[1]}}  {r[2]:<{w[2]}}  {r[3]}" for r in rows]
    if quick:
        lines = [f"SMOKE TEST. {QUICK_CAVEAT}", *lines, f"SMOKE TEST. {QUICK_CAVEAT}"]
    return "\n".join(lines)


def _trained(data: StudyData) -> list:
    return [v for v in VARIANTS if v.key in data.spec.variants]


def clip_rows(data: StudyData) -> list[list[str]]:
    """Clip activity per cell: mean over seeds [t-interval] of each run's mean over the
    first half of training (binding fraction) or over the whole run (the others)."""
    rows = []
    for v in _trained(data):
        runs = data.runs.get(v.key, [])
        if not runs:
            continue

        def ci(name: str, early: bool = False, runs: list = runs) -> str:
            vals = [r.early_mean(name) if early else r.mean_of(name) for r in runs]
            vals = [x for x in vals if math.isfinite(x)]
            return fmt_ci(stats.t_interval(vals, data.spec.level)) if vals else "n/a"

        rows.append(
            [
                DISPLAY[v.key],
                str(len(runs)),
                ci("zero_grad_fraction_joint", early=True),
                ci("zero_grad_fraction_joint"),
                ci("clip_fraction") if v.key.startswith("ppo_dwc") else "n/a (joint clip)",
                ci("kl_approx"),
                ci("alpha_is"),
                ci("J_IS"),
                ci("grad_norm"),
                ci("reused_batches"),
            ]
        )
    return rows


CLIP_HEADERS = [
    "variant",
    "runs",
    "binding fraction, first half",
    "binding fraction, whole run",
    "DWC per-dim clip fraction",
    "approx. KL",
    "alpha_IS",
    "J_IS",
    "grad norm (before clipping)",
    "reused batches",
]


def _variant_rows(data: StudyData) -> list[list[str]]:
    rows = []
    for v in _trained(data):
        runs = data.runs.get(v.key, [])
        failed = sum(1 for r in data.failed if r.variant == v.key)
        if not runs:
            rows.append([v.display, f"0 ({failed} failed)"] + ["n/a"] * 7)
            continue
        conv = data.convergence.get(v.key, {})
        cens = sum(c.censored for c in conv.values())
        rows.append(
            [
                v.display,
                f"{len(runs)}" + (f" ({failed} failed)" if failed else ""),
                fmt(float(np.mean([r.wall_time_s for r in runs])), "s"),
                f"{np.mean([r.fps for r in runs]) / 1e3:.1f}k",
                fmt_ci(stats.t_interval(list(data.final_return[v.key].values()))),
                fmt_ci(stats.t_interval(list(data.final_value_loss[v.key].values()))),
                fmt_ci(stats.t_interval([c.frames for c in conv.values()]), "frames"),
                fmt_ci(stats.t_interval(list(data.auc.get(v.key, {}).values()))),
                f"{cens}/{len(conv)}",
            ]
        )
    return rows


def _wallclock_rows(data: StudyData) -> list[list[str]]:
    paper = {
        "ppo": (PAPER.ppo_iterations, PAPER.ppo_time_s),
        "ppo_dwc": (PAPER.dwc_iterations, PAPER.dwc_time_s),
        "ppo_pd-param_i": (PAPER.pd_iterations, PAPER.pd_time_s),
        "ppo_pd-param_ii": (PAPER.pd_iterations, PAPER.pd_time_s),
        "ppo_pd-param_iii": (PAPER.pd_iterations, PAPER.pd_time_s),
    }
    fpb = data.spec.frames_per_batch
    rows = []
    for v in _trained(data):
        conv = data.convergence.get(v.key, {})
        it = stats.t_interval([c.frames / fpb for c in conv.values()])
        sec = stats.t_interval([c.seconds for c in conv.values()])
        runs = data.runs.get(v.key, [])
        wall = fmt(float(np.mean([r.wall_time_s for r in runs])), "s") if runs else "n/a"
        p_it, p_s = paper.get(v.key, (None, None))
        rows.append(
            [
                v.display,
                fmt_ci(it),
                fmt_ci(sec, "s"),
                wall,
                f"~{p_it}" if p_it else "fastest (no number)",
                f"~{p_s:g} s" if p_s else "n/a",
            ]
        )
    return rows


def _scenario_text(sc: ScenarioConfig) -> str:
    starts = [] if sc.initial_attitude_deg is None else [str(sc.initial_attitude_deg)]
    if sc.random_starts:
        starts.append(f"{sc.random_starts} random in +-{sc.random_range_deg:g} deg")
    arms = "nominal" if sc.arm_length is None else str(sc.arm_length)
    return f"{sc.duration_s:g} s; starts (deg): {' + '.join(starts)}; arm lengths (m): {arms}."


def _scenario_rows(data: StudyData, scenario: str) -> list[list[str]]:
    per = data.scores.get(scenario, {})
    rows = []
    for label in [v.key for v in _trained(data)] + list(BASELINES):
        if label not in per:
            continue
        seeds = per[label]
        mae = stats.t_interval([float(np.mean(s.mae)) for s in seeds.values()])
        iae = stats.t_interval([float(np.mean(s.iae)) for s in seeds.values()])
        settled = sum(int(s.settled.sum()) for s in seeds.values())
        left = sum(int(s.left.sum()) for s in seeds.values())
        total = sum(s.settled.size for s in seeds.values())
        n = "1 (deterministic)" if label in BASELINES else str(len(seeds))
        rows.append(
            [
                DISPLAY[label],
                n,
                fmt_ci(mae, "deg"),
                fmt_ci(iae, "deg s"),
                f"{settled}/{total}",
                f"{left}/{total}",
            ]
        )
    return rows


def _pct(x: float) -> str:
    return f"{x:.2%}" if math.isfinite(x) else "n/a"


def write_report(
    data: StudyData,
    claims: Sequence[Claim],
    figures: Sequence[Figure],
    meta: dict[str, Any],
) -> Path:
    """Write ``REPORT.md`` and ``claims.json`` into the study dir; returns the report path.

    ``meta`` holds ``command``, ``sweep_commands``, ``phases`` (name -> seconds or text),
    ``machine``, ``eval_errors``, ``started``, ``skip_train``.
    """
    spec = data.spec
    out = spec.study_dir / "REPORT.md"
    n_runs = sum(len(r) for r in data.runs.values())
    counts = {v: sum(c.verdict == v for c in claims) for v in stats.VERDICTS}
    lines = [
        f"# Reproduction study `{spec.out.name}/{spec.name}`: regime `{spec.regime}`"
        + (" (quick mode)" if spec.quick else ""),
        "",
        f"Paper: *Improved Reinforcement Learning Using Stability Augmentation With Application "
        f"to Quadrotor Attitude Control*, Sec. IV. Generated by `scripts/reproduce.py` on "
        f"{meta.get('started', '?')}.",
        "",
        f"**Claims:** {counts[stats.HOLDS]} hold, {counts[stats.FAILS]} do not hold, "
        f"{counts[stats.INCONCLUSIVE]} inconclusive, {counts[stats.NOT_TESTED]} not tested, "
        f"{counts[stats.NOT_MEASURED]} not measured (of {len(claims)}). "
        f"{n_runs} finished runs, {len(data.failed)} failed. PPO's binding clip fraction "
        f"over the first half of training: {_pct(ppo_binding(data))} (verdict rule cut "
        f"{BINDING_CUT:.0%}); PPO-DWC in claims 1-3 and 6: {DISPLAY[primary_dwc(data)]}.",
    ]
    if spec.quick:
        lines += ["", f"> {QUICK_CAVEAT}"]
    lines += ["", "## Set-up", ""]
    machine = meta.get("machine", {})
    lines += [key_value_table(machine), ""]
    lines += ["Commands:", "", "```bash", meta.get("command", ""), "# training sweeps it ran:"]
    lines += list(meta.get("sweep_commands", [])) + ["```", ""]
    fpb = spec.frames_per_batch
    mean_fps = (
        float(np.mean([r.fps for rs in data.runs.values() for r in rs])) if n_runs else math.nan
    )
    all_fps = [r.fps for rs in data.runs.values() for r in rs] or [math.nan]
    min_fps, max_fps = min(all_fps), max(all_fps)
    mean_wall = (
        float(np.mean([r.wall_time_s for rs in data.runs.values() for r in rs]))
        if n_runs
        else math.nan
    )
    paper_frames = 4 * 128 * PAPER.iterations
    lines += [
        "### Budget",
        "",
        f"- {len(_trained(data))} variants x up to {spec.seeds} seeds, {spec.jobs} parallel "
        "jobs with one "
        f"torch thread each; {spec.run_frames:,} frames per run = {spec.iterations} iterations "
        f"of {fpb:,} frames (training overrides: `{' '.join(spec.train_overrides)}`).",
        f"- Measured: {mean_fps / 1e3:.1f}k frames/s per run (mean over runs; range "
        f"{min_fps / 1e3:.1f}k-{max_fps / 1e3:.1f}k; {spec.jobs} jobs side by side), "
        f"{fmt(mean_wall, 's')} per run. Load average (1 min) at the start: "
        f"{meta.get('load_start', 'n/a')}, after training: {meta.get('load_after_train', 'n/a')} "
        f"(other processes slow the runs down and make seconds noisier than frames).",
        f"- The paper: {PAPER.iterations} iterations in {PAPER.total_time_s} s on a {PAPER.gpu}, "
        f"{PAPER.seeds} runs per variant. It does not say how many transitions an iteration "
        f"holds (Table 1: 4 actors, batch M = 128). Read as 4 x 128 transitions, its "
        f"{PAPER.iterations} iterations are {paper_frames:,} transitions "
        f"(ours: {spec.run_frames:,} per run, {spec.run_frames / paper_frames:.2f}x); "
        f"read as M = 128, {128 * PAPER.iterations:,}. Our iterations are {fpb:,} frames "
        f"each, so iteration counts are not comparable: compare frames and seconds.",
        "",
        "### Wall time per phase",
        "",
        phase_table(meta),
        "",
        "## Statistical rule",
        "",
        RULE_TEXT.format(level=spec.level, cut=BINDING_CUT),
        "",
        "### Convergence",
        "",
    ]
    rule = spec.convergence
    T, r_lo, r_hi = data.threshold
    lines += [
        "Convergence is measured on `eval_return`: every few iterations the training "
        "callback flies the policy's mean from a fixed set of 64 start attitudes (the same "
        "in every run) for one episode and logs the mean return (quadrl.training.convergence); "
        "runs without it fall back to the training `return_mean`. The first episodes of the "
        "training envs start at random step counts (`env.stagger_start`), so episode ends "
        "are spread over time. "
        f"A run has converged at the first logged frame from which that curve "
        f"(trailing mean over {rule.smooth_fraction:.0%} of the run's frames) stays >= T to "
        f"the end. T is common to all variants of the regime (one reward): T = R_lo + "
        f"{rule.fraction:g} (R_hi - R_lo), R_lo = {fmt(r_lo)} the lowest smoothed return of "
        f"any run, R_hi = {fmt(r_hi)} the lowest across variants of the seed-mean final return "
        f"(mean over the last {rule.final_fraction:.0%} of the frames): **T = {fmt(T)}**. A run "
        f"that never stays above T is censored at its budget. Seconds to convergence are the "
        "training loop's wall-clock at that frame. The area under the curve (AUC) is the "
        "curve's trapezoid area over the run divided by its frames (a mean level, higher is "
        "better), paired by seed like every other comparison.",
        "",
    ]
    thresholds, sens = convergence_sensitivity(data)
    fr = sorted(thresholds)
    lines += [
        "Sensitivity of the convergence verdicts to the threshold fraction:",
        "",
        md_table(
            ["comparison"] + [f"fraction {f:g} (T = {fmt(thresholds[f])})" for f in fr],
            [[name] + [row[f] for f in fr] for name, row in sens],
        ),
        "",
        "## Claims",
        "",
        *([f"> {QUICK_CAVEAT}", ""] if spec.quick else []),
        md_table(
            ["#", "claim", "the paper", "our test", "verdict"],
            [[c.id, c.title, c.paper, c.test, f"**{c.verdict}**"] for c in claims],
        ),
        "",
        "Findings (A = the side the claim says is better; d > 0 supports the claim; "
        f"mean [{spec.level:.0%} t-interval] (n seeds); primary findings decide the claim):",
        "",
        md_table(
            ["finding", "comparison", "measure", "A", "B", "difference d", "verdict", "notes"],
            [
                [
                    f.key + ("" if f.primary else " (secondary)"),
                    f.name,
                    f.measure,
                    f.a,
                    f.b,
                    f.diff,
                    f.verdict,
                    "; ".join(f.notes),
                ]
                for c in claims
                for f in c.findings
            ],
        ),
        "",
        "## Clip activity",
        "",
        "Per cell: mean over seeds [t-interval] of each run's mean over the first half of "
        "training (binding) or over the whole run. Binding fraction: samples whose gradient "
        "PPO's joint clip zeroes (for DWC: would zero at DWC's eps). DWC per-dim clip "
        "fraction: clipped (sample, dimension) pairs.",
        "",
        md_table(CLIP_HEADERS, clip_rows(data)),
        "",
        "## Training",
        "",
        md_table(
            [
                "variant",
                "runs",
                "wall per run",
                "frames/s",
                "final return",
                "final value loss",
                "frames to convergence",
                "AUC (eval return)",
                "censored",
            ],
            _variant_rows(data),
        ),
        "",
        "Wall-clock to convergence next to the paper's (claim 8):",
        "",
        md_table(
            [
                "variant",
                f"our iterations ({fpb:,} frames)",
                "our seconds",
                "our s per run",
                "paper iterations",
                "paper seconds",
            ],
            _wallclock_rows(data),
        ),
        "",
        f"The paper's whole run: {PAPER.iterations} iterations in {PAPER.total_time_s} s.",
        "",
        "## Evaluation",
        "",
        "Per controller: mean over seeds [95 % t-interval] of the per-seed mean over the "
        "scenario's runs. MAE = steady-state MAE (last 2 s) averaged over axes, IAE summed "
        "over axes; a run that left the envelope counts its error as 45 deg from then on. "
        "settled: every axis within 1 deg for the last >= 1 s.",
        "",
    ]
    for name, sc in spec.scenarios.items():
        lines += [
            f"### {name}",
            "",
            _scenario_text(sc),
            "",
            md_table(
                ["controller", "seeds", "MAE", "IAE", "settled runs", "left envelope"],
                _scenario_rows(data, name),
            ),
            "",
        ]
    lines += ["## Figures", ""]
    for f in figures:
        if f.error:
            lines += [f"- **{f.file} not drawn**: {f.error}", ""]
        else:
            lines += [f"**{f.caption}**", "", f"![{f.file}](figures/{f.file})", ""]
    problems = [f"run {r.path.name}: {r.reason}" for r in data.failed]
    problems += [
        f"evaluation of {e['label']} (seed {e['seed']}): {e['error']}"
        for e in meta.get("eval_errors", [])
    ]
    problems += [f"figure {f.file}: {f.error}" for f in figures if f.error]
    lines += ["## Problems", ""]
    lines += [f"- {p}" for p in problems] if problems else ["None."]
    lines += [
        "",
        "## Notes",
        "",
        f"- Claim 3 uses L >= {LARGE_ARM_M:g} m, where this repository's PID oscillates "
        "(docs/pid_tuning.md); claim 5's MAE is the stability test's (the set-up of Fig. 16).",
        "- Every decision taken where the paper is silent or wrong: docs/deviations.md. "
        "How each claim is tested: docs/reproduction.md.",
        "",
    ]
    out.write_text(portable("\n".join(lines), spec.study_dir))
    write_json(
        spec.study_dir / "claims.json",
        {
            "caveat": QUICK_CAVEAT if spec.quick else None,
            "threshold": {"T": T, "R_lo": r_lo, "R_hi": r_hi, "rule": asdict(rule)},
            "claims": [
                {
                    "id": c.id,
                    "title": c.title,
                    "verdict": c.verdict,
                    "findings": [
                        {
                            "key": f.key,
                            "name": f.name,
                            "measure": f.measure,
                            "primary": f.primary,
                            "verdict": f.verdict,
                            "a": f.a,
                            "b": f.b,
                            "diff": f.diff,
                            "notes": f.notes,
                            "diff_interval": asdict(f.comparison.diff) if f.comparison else None,
                        }
                        for f in c.findings
                    ],
                }
                for c in claims
            ],
        },
    )
    return out


def _n_seeds(data: StudyData) -> str:
    ns = sorted({len(data.runs.get(v.key, [])) for v in _trained(data)})
    return f"n = {ns[0]}" if len(ns) == 1 else f"n = {ns[0]}-{ns[-1]}"


def write_summary(
    spec: StudySpec, results: Sequence[tuple[StudyData, Sequence[Claim]]], meta: dict[str, Any]
) -> Path:
    """``<study>/REPORT.md`` and ``claims.json``: every claim's verdict per regime, the clip
    activity of every cell, the budgets and the wall time; the per-regime reports
    (``<study>/<regime>/REPORT.md``) hold the findings, tables and figures."""
    out = spec.study_dir / "REPORT.md"
    regimes = [d.spec.regime for d, _ in results]
    lines = [
        f"# Reproduction study `{spec.name}`" + (" (quick mode)" if spec.quick else ""),
        "",
        "Paper: *Improved Reinforcement Learning Using Stability Augmentation With Application "
        f"to Quadrotor Attitude Control*, Sec. IV. Generated by `scripts/reproduce.py` on "
        f"{meta.get('started', '?')}. One sub-study per training regime (`conf/regime/`): "
        + ", ".join(f"[`{r}`]({r}/REPORT.md)" for r in regimes)
        + ".",
        "",
    ]
    if spec.quick:
        lines += [
            "> Quick mode: a smoke-test budget. The numbers say nothing about the paper.",
            "",
        ]
    header = ["#", "claim"] + [f"`{d.spec.regime}` ({_n_seeds(d)})" for d, _ in results]
    by_id: dict[str, list[str]] = {}
    titles: dict[str, str] = {}
    for _, claims in results:
        for c in claims:
            titles[c.id] = c.title
            by_id.setdefault(c.id, []).append(f"**{c.verdict}**")
    lines += [
        "## Verdicts per regime",
        "",
        md_table(header, [[i, titles[i], *by_id[i]] for i in titles]),
        "",
        RULE_TEXT.format(level=spec.level, cut=BINDING_CUT),
        "",
        "PPO's binding clip fraction over the first half of training (the verdict rule's "
        "measure, mean over seeds): "
        + "; ".join(f"`{d.spec.regime}` {_pct(ppo_binding(d))}" for d, _ in results)
        + ".",
        "",
        "## Clip activity per cell",
        "",
        md_table(
            ["regime", *CLIP_HEADERS],
            [[d.spec.regime, *row] for d, _ in results for row in clip_rows(d)],
        ),
        "",
        "## First primary finding of each claim",
        "",
    ]
    rows = []
    for d, claims in results:
        for c in claims:
            f = next((f for f in c.findings if f.primary), None)
            if f is None:
                continue
            rows.append([d.spec.regime, f.key, f.name, f.measure, f.a, f.b, f.diff, f.verdict])
    lines += [
        md_table(["regime", "finding", "comparison", "measure", "A", "B", "d", "verdict"], rows),
        "",
        "## Budget and wall time",
        "",
    ]
    budget_rows = []
    for d, _ in results:
        s = d.spec
        runs = [r for rs in d.runs.values() for r in rs]
        wall = float(np.mean([r.wall_time_s for r in runs])) if runs else math.nan
        budget_rows.append(
            [
                s.regime,
                f"{s.run_frames:,}",
                f"{s.iterations} x {s.frames_per_batch:,}",
                str(len(runs)),
                str(len(d.failed)),
                fmt(wall, "s"),
                " ".join(s.train_overrides),
            ]
        )
    lines += [
        md_table(
            [
                "regime",
                "frames per run",
                "iterations x frames",
                "finished runs",
                "failed",
                "wall per run",
                "overrides",
            ],
            budget_rows,
        ),
        "",
        f"- Seeds asked for: {spec.seeds} per cell; {spec.jobs} training jobs at a time, one "
        "torch thread each"
        + (
            f"; no run started after {meta['max_train_s']:.0f} s of training"
            f" ({meta['runs_not_started']} runs not started)"
            if meta.get("max_train_s")
            else ""
        )
        + ".",
        f"- Load average (1 min) at the start: {meta.get('load_start', 'n/a')}, after "
        f"training: {meta.get('load_after_train', 'n/a')}.",
        "",
        "```bash",
        meta.get("command", ""),
        "```",
        "",
        phase_table(meta),
        "",
        key_value_table(meta.get("machine", {})),
        "",
    ]
    out.write_text(portable("\n".join(lines), spec.study_dir))
    write_json(
        spec.study_dir / "claims.json",
        {
            "regimes": {
                d.spec.regime: {
                    "ppo_binding_fraction_first_half": ppo_binding(d),
                    "seeds": {k: len(v) for k, v in d.runs.items()},
                    "claims": [
                        {"id": c.id, "title": c.title, "verdict": c.verdict} for c in claims
                    ],
                }
                for d, claims in results
            }
        },
    )
    return out
