"""Numbers, goal verdicts and ``REPORT.md`` of the robustness study.

Scores come from :func:`quadrl.apps.reproduce.data.load_scores` (a run that leaves the envelope
scores the envelope's 45 deg from then on, so leaving never lowers an IAE). A run
*settles* when every axis stays within 1 deg over the last 2 s and it never left the
envelope (the ``settled`` metric). Policies: one number per seed, then the mean and the
95 % Student-t interval over seeds; baselines are deterministic (one number).
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from quadrl.apps.reproduce.data import load_scores
from quadrl.apps.robust.spec import BASELINES, LAGS, PAPER_ARMS, RobustSpec
from quadrl.apps.robust.spec import scenarios as scenario_specs
from quadrl.apps.robust.study import Run
from quadrl.results.io import SUMMARY_FILE, read_summary, run_metric
from quadrl.results.machine import machine_info
from quadrl.results.stats import t_interval

LARGE_ARM = 0.9  # the paper's claim 3: RL beats the PID at L >= 0.9 m


def _per_seed(spec: RobustSpec, label: str) -> list[tuple[str, Path]]:
    root = spec.eval_dir / label
    return sorted((p.name, p) for p in root.iterdir() if p.is_dir()) if root.is_dir() else []


def _numbers(result_dir: Path, scenario: str) -> dict[str, float]:
    """The study's numbers of one controller (one seed) on one scenario."""
    scores = load_scores(result_dir / scenario)
    if scores is None:
        return {}
    summary = read_summary(result_dir / scenario / SUMMARY_FILE)
    ok = run_metric(summary, "settled").astype(bool)
    out = {
        "settled": float(ok.mean()),
        "iae_mean": float(np.mean(scores.iae)),
        "iae_sum": float(np.sum(scores.iae)),
        "mae_mean": float(np.mean(scores.mae)),
        "left": float(np.mean(scores.left)),
        "smoothness": float(np.nanmean(run_metric(summary, "action_smoothness"))),
        "motor_output": float(np.nanmean(run_metric(summary, "mean_motor_output"))),
    }
    if scenario == "paper_arms":
        arm = scores.arm
        big = arm >= LARGE_ARM - 1e-9
        out["iae_sum_large"] = float(np.sum(scores.iae[big]))
        for a in np.unique(arm):
            out[f"settled_L{a:g}"] = float(ok[np.isclose(arm, a)].mean())
    return out


def collect(spec: RobustSpec, scenario_names: list[str]) -> dict[str, dict[str, Any]]:
    """``label -> scenario -> key -> [one value per seed]`` for every evaluated label."""
    out: dict[str, dict[str, Any]] = {}
    labels = sorted(p.name for p in spec.eval_dir.iterdir()) if spec.eval_dir.is_dir() else []
    for label in labels:
        table: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
        for _tag, path in _per_seed(spec, label):
            for sc in scenario_names:
                for k, v in _numbers(path, sc).items():
                    table[sc][k].append(v)
        out[label] = {sc: dict(v) for sc, v in table.items()}
    return out


def fmt(values: list[float] | None, digits: int = 1, pct: bool = False) -> str:
    """``mean [low, high] (n)`` over seeds, or the single value."""
    if not values:
        return "n/a"
    scale = 100.0 if pct else 1.0
    unit = " %" if pct else ""
    ci = t_interval(values)
    if ci.n == 1:
        return f"{ci.mean * scale:.{digits}f}{unit}"
    return (
        f"{ci.mean * scale:.{digits}f}{unit} [{ci.low * scale:.{digits}f}, "
        f"{ci.high * scale:.{digits}f}] (n={ci.n})"
    )


def goals(data: dict[str, dict[str, Any]], label: str) -> list[tuple[str, str, str]]:
    """``(goal, verdict, numbers)`` of the issue's goals for one policy variant; a goal is
    met only if every seed meets it."""
    rows: list[tuple[str, str, str]] = []
    d = data.get(label, {})
    pid = data.get("pid", {})
    pd = data.get("pd-param_iii", {})

    def met(flags: list[bool]) -> str:
        if not flags:
            return "not measured"
        return "met" if all(flags) else f"missed ({sum(flags)} of {len(flags)} seeds meet it)"

    arms = d.get("paper_arms", {})
    s = arms.get("settled", [])
    rows.append(
        (
            "settles from every robustness-II start on every arm length 0.1-1.2 m",
            met([v >= 1.0 for v in s]),
            f"fraction settled {fmt(s, 1, pct=True)}",
        )
    )
    big = arms.get("iae_sum_large", [])
    pid_big = pid.get("paper_arms", {}).get("iae_sum_large", [math.nan])[0]
    rows.append(
        (
            f"summed IAE at L >= {LARGE_ARM} m below the PID's",
            met([v < pid_big for v in big]),
            f"{fmt(big, 0)} deg s vs PID {pid_big:.0f} deg s",
        )
    )
    nom = d.get("nominal", {}).get("iae_mean", [])
    pd_nom = pd.get("nominal", {}).get("iae_mean", [math.nan])[0]
    ratios = [v / pd_nom for v in nom]
    rows.append(
        (
            "tracking IAE on the nominal airframe within 1.1x PD-III's",
            met([r <= 1.1 for r in ratios]),
            f"ratio {fmt(ratios, 2)} (PD-III {pd_nom:.1f} deg s per run)",
        )
    )
    lag = d.get(f"lag{max(LAGS):g}_noise", {}).get("settled", [])
    rows.append(
        (
            f"settles on the nominal airframe with rotor lag {max(LAGS):g} s and the preset's "
            "sensor noise and bias",
            met([v >= 1.0 for v in lag]),
            f"fraction settled {fmt(lag, 1, pct=True)}",
        )
    )
    return rows


def training_table(runs: list[Run]) -> list[str]:
    by: dict[str, list[Run]] = defaultdict(list)
    for r in runs:
        by[r.variant].append(r)
    lines = [
        "| variant | seeds | frames per run | wall time per run (s) | 1-min load during the runs |",
        "|---|---|---|---|---|",
    ]
    for v, rs in sorted(by.items()):
        walls = [r.info.get("wall_s", math.nan) for r in rs]
        loads = [r.info.get("load_start", math.nan) for r in rs]
        loads += [r.info.get("load_end", math.nan) for r in rs]
        lines.append(
            f"| {v} | {', '.join(str(r.seed) for r in rs)} | {rs[0].info.get('frames')} | "
            f"{min(walls):.0f}-{max(walls):.0f} | {min(loads):.1f}-{max(loads):.1f} |"
        )
    return lines


def scenario_table(
    data: dict[str, dict[str, Any]], scenarios: list[str], key: str, digits: int | None = None
) -> list[str]:
    labels = [lab for lab in data if lab not in BASELINES] + [b for b in BASELINES if b in data]
    lines = ["| controller | " + " | ".join(scenarios) + " |", "|---" * (len(scenarios) + 1) + "|"]
    for lab in labels:
        pct = key == "settled"
        d = digits if digits is not None else (1 if pct else 0)
        cells = [fmt(data[lab].get(sc, {}).get(key), d, pct=pct) for sc in scenarios]
        lines.append(f"| {lab} | " + " | ".join(cells) + " |")
    return lines


def arm_table(data: dict[str, dict[str, Any]]) -> list[str]:
    labels = [lab for lab in data if lab not in BASELINES] + [b for b in BASELINES if b in data]
    arms = [
        a
        for a in PAPER_ARMS
        if any(f"settled_L{a:g}" in data[lab].get("paper_arms", {}) for lab in labels)
    ]
    lines = ["| controller | " + " | ".join(f"{a:g}" for a in arms) + " |"]
    lines.append("|---" * (len(arms) + 1) + "|")
    for lab in labels:
        d = data[lab].get("paper_arms", {})
        cells = []
        for a in arms:
            v = d.get(f"settled_L{a:g}")
            cells.append("n/a" if not v else f"{100 * float(np.mean(v)):.0f}")
        lines.append(f"| {lab} | " + " | ".join(cells) + " |")
    return lines


def environment_line() -> str:
    info = machine_info(packages=())
    return (
        f"{info['cpu']}, {info['cores']} cores, load average {info['load average']} when the "
        "report was written"
    )


def figures(spec: RobustSpec) -> list[Path]:
    """Robustness maps (arm length x rotor time constant, arm length x command delay) and
    the fraction settled against arm length; policies at their first seed."""
    from quadrl.plotting import plot_param_map  # optional: matplotlib on demand

    fig_dir = spec.out / "figures"
    labels = sorted(p.name for p in spec.eval_dir.iterdir()) if spec.eval_dir.is_dir() else []
    first = {lab: _per_seed(spec, lab)[0][1] for lab in labels if _per_seed(spec, lab)}
    out = []
    for name, y in (("map_tau", "param_motor_tau_rise"), ("map_delay", "param_command_delay")):
        have = {lab: p / name for lab, p in first.items() if (p / name / SUMMARY_FILE).is_file()}
        if have:
            png = fig_dir / f"{name}.png"
            out.append(plot_param_map(list(have.values()), png, y=y, titles=list(have)))
    return out


def write_report(spec: RobustSpec, runs: list[Run], outcomes: list[dict[str, Any]]) -> Path:
    """``REPORT.md`` with the tables, the goals and what the study did not do."""
    names = list(scenario_specs(spec))
    data = collect(spec, names)
    figs = figures(spec)
    seeds = sorted({r.seed for r in runs})
    lines = [
        "# Robustness study (issue 9)",
        "",
        "Generated by `python scripts/robust_study.py"
        + (" --quick" if spec.quick else "")
        + f" --seeds {' '.join(map(str, seeds))}` on {environment_line()}.",
        "Variants: `ppo` trained on the paper's airframe (`env=default`), `ppo` and "
        "`ppo_dwc_pd` trained with `env=robust` (docs/robust.md), PD-III alone and the PID. "
        "Policy numbers: mean [95 % t-interval] over the seeds listed; a single number where "
        "one seed (or a deterministic baseline) was run.",
        "",
    ]
    if spec.quick:
        lines += ["> Quick mode: smoke-test budgets and short scenarios; not results.", ""]
    lines += ["## Training", "", *training_table(runs), ""]
    for label in data:
        if label in BASELINES or "robust" not in label:
            continue
        lines += [f"## Goals: {label}", "", "| goal | verdict | numbers |", "|---|---|---|"]
        lines += [f"| {g} | {v} | {n} |" for g, v, n in goals(data, label)]
        lines.append("")
    lines += [
        "## Fraction of starts that settle, per arm length (paper protocol, %)",
        "",
        "20 robustness-II starts (+-30 deg, seed 0) on each arm length, 10 s, the paper's "
        "ideal model.",
        "",
        *arm_table(data),
        "",
        "## Fraction settled per scenario",
        "",
        "`nominal`: L = 0.31 m, 20 starts; `paper_arms`: the table above; `worst_case`: "
        "L = 1.5 m from [-40, -40, -40] deg; `lag<tau>_noise`: L = 0.31 m with rise and fall "
        "time constants tau and the preset's sensor noise and bias; `heldout`: 16 airframes "
        "drawn from the preset's held-out distribution x 5 starts; `map_*`: the maps below.",
        "",
        *scenario_table(data, names, "settled"),
        "",
        "## Mean IAE per run (deg s, summed over axes; exits scored at 45 deg)",
        "",
        *scenario_table(data, names, "iae_mean"),
        "",
        "## Action smoothness (mean |delta u| per rotor and step of the commanded throttle), "
        "then mean motor output (throttle)",
        "",
        *scenario_table(data, ["nominal", "lag0.05_noise"], "smoothness", 3),
        "",
        *scenario_table(data, ["nominal", "lag0.05_noise"], "motor_output", 3),
        "",
    ]
    if figs:
        lines += ["## Robustness maps", ""]
        lines += [f"![{f.stem}](figures/{f.name})" for f in figs]
        lines.append("")
    errors = [o for o in outcomes if o.get("error")]
    failed = [r for r in runs if not r.ok]
    if errors or failed:
        lines += ["## Failures", ""]
        lines += [f"- training {r.variant} seed {r.seed}: see {r.path}/stdout.log" for r in failed]
        lines += [f"- {o['label']} {o['tag']} {o['scenario']}: {o['error']}" for o in errors]
        lines.append("")
    path = spec.out / "REPORT.md"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    import json

    (spec.out / "study.json").write_text(json.dumps(data, indent=1, default=float) + "\n")
    return path
