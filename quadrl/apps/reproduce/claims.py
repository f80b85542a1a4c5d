"""The paper's claims (Sec. IV) as tests on the study's numbers.

Each claim is made of findings; a finding is a paired comparison across seeds
(:func:`quadrl.apps.reproduce.stats.compare`) or, for the PD laws alone, a deterministic
check. A claim's verdict combines its primary findings
(:func:`quadrl.apps.reproduce.stats.combine`); secondary findings are shown, not counted.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from quadrl.apps.reproduce import stats
from quadrl.apps.reproduce.data import Convergence, Scores, StudyData
from quadrl.apps.reproduce.spec import BINDING_CUT, DISPLAY, LARGE_ARM_M, PAPER

PPO, DWC, DWC_PD = "ppo", "ppo_dwc", "ppo_dwc_pd-param_iii"
DWC_REUSE, DWC_NOJIS = "ppo_dwc_reuse", "ppo_dwc_nojis"
DWC_FORMS = (DWC_REUSE, DWC, DWC_NOJIS)
"""PPO-DWC as published (Algorithm 1 with reuse) first: the primary form when trained."""
PD_VARIANTS = ("ppo_pd-param_i", "ppo_pd-param_ii", "ppo_pd-param_iii")
ROMAN = {"ppo_pd-param_i": "I", "ppo_pd-param_ii": "II", "ppo_pd-param_iii": "III"}


@dataclass
class Finding:
    """One tested statement: the two sides' numbers, their difference and the verdict.

    Attributes:
        key: e.g. ``"4b"``.
        name: e.g. ``"PPO-PD (II) vs PPO"``.
        measure: what is compared, with its unit and direction.
        a, b: the claimed-better side and the other, as text (mean [95 % CI] over seeds).
        diff: the oriented difference (``> 0`` supports the claim) as text.
        verdict: holds / does not hold / inconclusive.
        primary: counts for the claim's verdict.
        notes: censoring and other remarks.
        comparison: the numbers behind it (None for a deterministic check).
    """

    key: str
    name: str
    measure: str
    a: str
    b: str
    diff: str
    verdict: str
    primary: bool = True
    notes: list[str] = field(default_factory=list)
    comparison: stats.Comparison | None = None


@dataclass
class Claim:
    id: str
    title: str
    paper: str
    test: str
    findings: list[Finding]
    verdict: str = stats.INCONCLUSIVE

    def __post_init__(self) -> None:
        self.verdict = stats.combine(f.verdict for f in self.findings if f.primary)


# ----------------------------------------------------------------------------- format
def fmt(x: float, unit: str = "") -> str:
    """A number for the tables: frames as ``1.23M``/``456k``, others to 3 significant
    digits; NaN as ``n/a``."""
    if not math.isfinite(x):
        return "n/a"
    if unit == "frames":
        return f"{x / 1e6:.3g}M" if abs(x) >= 1e6 else f"{x / 1e3:.3g}k"
    text = f"{x:.3g}"
    return f"{text} {unit}".strip()


def fmt_ci(ci: stats.Interval, unit: str = "", signed: bool = False) -> str:
    mean = fmt(ci.mean, unit)
    if signed and math.isfinite(ci.mean) and ci.mean > 0:
        mean = "+" + mean
    if ci.n < 2:
        return f"{mean} (n={ci.n})"
    return f"{mean} [{fmt(ci.low, unit)}, {fmt(ci.high, unit)}] (n={ci.n})"


def finding(
    key: str,
    name: str,
    measure: str,
    comp: stats.Comparison,
    unit: str = "",
    primary: bool = True,
    notes: list[str] | None = None,
) -> Finding:
    b = (
        fmt_ci(comp.b_ci, unit)
        if isinstance(comp.b, dict)
        else f"{fmt(comp.b, unit)} (deterministic)"
    )
    return Finding(
        key,
        name,
        measure,
        fmt_ci(comp.a_ci, unit),
        b,
        fmt_ci(comp.diff, unit, signed=True),
        comp.verdict,
        primary,
        list(comp.notes) + list(notes or []),
        comp,
    )


def missing(key: str, name: str, measure: str, why: str, primary: bool = True) -> Finding:
    return Finding(key, name, measure, "n/a", "n/a", "n/a", stats.INCONCLUSIVE, primary, [why])


# ----------------------------------------------------------------------------- pieces
def _conv(
    conv: dict[str, dict[int, Convergence]], variant: str, what: str = "frames"
) -> tuple[dict[int, float], set[int]]:
    runs = conv.get(variant, {})
    vals = {s: (c.frames if what == "frames" else c.seconds) for s, c in runs.items()}
    return vals, {s for s, c in runs.items() if c.censored}


def _faster(
    data: StudyData,
    conv: dict[str, dict[int, Convergence]],
    key: str,
    a: str,
    b: str,
    what: str = "frames",
) -> Finding:
    """Finding "variant a converges faster than b" (frames or training seconds)."""
    unit = "frames" if what == "frames" else "s"
    measure = f"{'frames' if what == 'frames' else 'wall-clock s'} to convergence (lower)"
    name = f"{DISPLAY[a]} vs {DISPLAY[b]}"
    if a not in conv or b not in conv:
        return missing(key, name, measure, "no finished runs of one side")
    va, ca = _conv(conv, a, what)
    vb, cb = _conv(conv, b, what)
    comp = stats.compare(va, vb, False, data.spec.level, ca, cb)
    notes = []
    if ca or cb:
        notes.append(
            f"never converged (censored at budget): {len(ca)} {DISPLAY[a]}, {len(cb)} {DISPLAY[b]}"
        )
    ratio = comp.b_ci.mean / comp.a_ci.mean if comp.a_ci.mean > 0 else math.nan
    if math.isfinite(ratio):
        notes.append(f"ratio of means {DISPLAY[b]}/{DISPLAY[a]} = {ratio:.2f}x")
    return finding(key, name, measure, comp, unit, notes=notes)


def _per_seed(
    data: StudyData, scenario: str, label: str, reduce: Callable[[Scores], float]
) -> dict[int, float] | None:
    per = data.scores.get(scenario, {}).get(label)
    if not per:
        return None
    return {seed: float(reduce(s)) for seed, s in per.items()}


def _better_score(
    data: StudyData,
    key: str,
    scenario: str,
    a: str,
    b: str,
    measure: str,
    reduce: Callable[[Scores], float],
    unit: str,
    primary: bool = True,
) -> Finding:
    """Finding "controller a scores lower than b" on a scenario (b may be a baseline)."""
    name = f"{DISPLAY[a]} vs {DISPLAY[b]}"
    va, vb = _per_seed(data, scenario, a, reduce), _per_seed(data, scenario, b, reduce)
    if va is None or vb is None:
        return missing(key, name, measure, f"no {scenario} results of one side", primary)
    b_val: dict[int, float] | float = vb[-1] if list(vb) == [-1] else vb
    comp = stats.compare(va, b_val, False, data.spec.level)
    return finding(key, name, measure, comp, unit, primary)


def _mean_mae(s: Scores) -> float:
    return float(np.mean(s.mae))


def _sum_iae(s: Scores) -> float:
    return float(np.sum(s.iae))


def _large_arm_iae(s: Scores) -> float:
    sel = s.arm >= LARGE_ARM_M - 1e-9
    return float(np.sum(s.iae[sel])) if sel.any() else math.nan


def _final(data: StudyData, key: str, a: str, b: str, which: str) -> Finding:
    table = data.final_return if which == "return" else data.final_value_loss
    higher = which == "return"
    measure = "final return (higher)" if higher else "final value loss (lower)"
    name = f"{DISPLAY[a]} vs {DISPLAY[b]}"
    if a not in table or b not in table:
        return missing(key, name, measure, "no finished runs of one side")
    return finding(key, name, measure, stats.compare(table[a], table[b], higher, data.spec.level))


def _higher_auc(data: StudyData, key: str, a: str, b: str, primary: bool = False) -> Finding:
    """Finding "a's convergence curve has the larger area" (mean level over the run)."""
    measure = "area under the convergence curve / frames (higher)"
    name = f"{DISPLAY[a]} vs {DISPLAY[b]}"
    if a not in data.auc or b not in data.auc:
        return missing(key, name, measure, "no finished runs of one side", primary)
    comp = stats.compare(data.auc[a], data.auc[b], True, data.spec.level)
    return finding(key, name, measure, comp, primary=primary)


def primary_dwc(data: StudyData) -> str:
    """The PPO-DWC that stands for the paper's: with reuse (Algorithm 1) when trained."""
    return next((v for v in DWC_FORMS if v in data.runs), DWC)


def ppo_binding(data: StudyData) -> float:
    """The verdict rule's measure: PPO's binding clip fraction over the first half of
    training, mean over seeds (NaN without PPO runs that logged it)."""
    vals = data.binding_fraction(PPO)
    return float(np.mean(vals)) if vals else math.nan


def gate_dwc(findings: list[Finding], binding: float) -> list[Finding]:
    """The verdict rule: where PPO's clip hardly binds (``binding < BINDING_CUT``, or not
    logged) a finding about DWC's effect is "not tested" in that regime."""
    if math.isfinite(binding) and binding >= BINDING_CUT:
        return findings
    why = (
        f"PPO's binding clip fraction {binding:.2%} < {BINDING_CUT:.0%} over the first half "
        "of training: the clip DWC changes hardly acts here"
        if math.isfinite(binding)
        else "PPO's binding clip fraction was not logged"
    )
    for f in findings:
        f.verdict = stats.NOT_TESTED
        f.notes.append(why)
    return findings


# ----------------------------------------------------------------------------- claims
def evaluate_claims(data: StudyData, jobs: int = 1) -> list[Claim]:
    """Every claim of Sec. IV that the study tests in one regime (docs/reproduction.md).

    Args:
        data: the regime's runs and evaluations.
        jobs: training jobs that ran side by side; seconds (claim 8) count only with 1.
    """
    conv = data.convergence
    T = data.threshold[0]
    binding = ppo_binding(data)
    dwc = primary_dwc(data)
    conv_test = (
        f"frames until the seed's smoothed convergence curve (eval_return, or return_mean) "
        f"first reaches and stays >= T = {T:.4g} (common to the regime's variants; see "
        "'Convergence'); paired by seed; area under the curve secondary"
    )
    others = [v for v in DWC_FORMS if v != dwc and v in data.runs]
    c1 = [_faster(data, conv, "1a", dwc, PPO), _higher_auc(data, "1a'", dwc, PPO)]
    for i, v in enumerate(others):
        c1.append(_faster(data, conv, f"1{'bc'[i]}", v, PPO))
        c1[-1].primary = False
        c1.append(_higher_auc(data, f"1{'bc'[i]}'", v, PPO))
    c2 = [
        _better_score(
            data, "2a", "tracking", dwc, PPO, "steady-state MAE (deg, lower)", _mean_mae, "deg"
        ),
        _better_score(
            data,
            "2a'",
            "tracking",
            dwc,
            PPO,
            "IAE (deg s, lower)",
            _sum_iae,
            "deg s",
            primary=False,
        ),
    ]
    for i, v in enumerate(others):
        c2.append(
            _better_score(
                data,
                f"2{'bc'[i]}",
                "tracking",
                v,
                PPO,
                "steady-state MAE (deg, lower)",
                _mean_mae,
                "deg",
                primary=False,
            )
        )
    c4 = [_faster(data, conv, f"4{c}", v, PPO) for c, v in zip("abc", PD_VARIANTS, strict=True)]
    c4 += [_higher_auc(data, f"4{c}'", v, PPO) for c, v in zip("abc", PD_VARIANTS, strict=True)]
    c8 = [_faster(data, conv, "8a", dwc, PPO, "seconds")] + [
        _faster(data, conv, f"8{c}", v, PPO, "seconds")
        for c, v in zip("bcd", PD_VARIANTS, strict=True)
    ]
    gate_dwc(c8[:1], binding)
    if jobs != 1:
        for f in c8:
            f.verdict = stats.NOT_MEASURED
            f.notes.append(f"{jobs} training jobs shared the machine: seconds are mostly load")
    claims = [
        Claim(
            "1",
            "PPO-DWC converges faster than PPO",
            f"~{PAPER.dwc_iterations} vs ~{PAPER.ppo_iterations} iterations (3x)",
            conv_test + f"; primary: {DISPLAY[dwc]}",
            gate_dwc(c1, binding),
        ),
        Claim(
            "2",
            "PPO-DWC tracks more accurately than PPO",
            "Figs. 8-9: smaller steady-state MAE from [-30, -20, -10] deg",
            "tracking scenario at the same budget: steady-state MAE (last 2 s, mean over "
            f"axes); IAE (sum over axes) secondary; primary: {DISPLAY[dwc]}",
            gate_dwc(c2, binding),
        ),
        _claim3(data, dwc),
        Claim(
            "4",
            "SAS speeds learning: every PPO-PD converges faster than PPO",
            f"~{PAPER.pd_iterations} vs ~{PAPER.ppo_iterations} iterations",
            conv_test,
            c4,
        ),
        _claim5(data),
        _claim6(data, dwc, binding),
        _claim7(data),
        Claim(
            "8",
            "Wall-clock to convergence: PPO-DWC and PPO-PD before PPO",
            f"{PAPER.iterations} iterations in {PAPER.total_time_s} s ({PAPER.gpu}); "
            f"PPO-DWC {PAPER.dwc_time_s} s, PPO {PAPER.ppo_time_s} s, "
            f"PPO-PD ~{PAPER.pd_time_s:g} s",
            f"training seconds (1 torch thread, {jobs} job(s) at a time) until convergence as "
            "in claim 1; measured only with one job at a time",
            c8,
        ),
    ]
    return claims


def _claim3(data: StudyData, dwc: str = DWC) -> Claim:
    per = data.scores.get("robustness_size", {}).get("pid", {})
    notes = ""
    if per:
        s = per[-1]
        bad = sorted({float(a) for a, ok in zip(s.arm, s.settled, strict=True) if not ok})
        notes = "PID does not settle at L = " + (
            ", ".join(f"{a:g}" for a in bad) + " m" if bad else "none of the arm lengths"
        )
    measure = f"sum over L >= {LARGE_ARM_M:g} m of IAE summed over axes (deg s, lower)"
    findings = [
        _better_score(data, k, "robustness_size", v, "pid", measure, _large_arm_iae, "deg s")
        for k, v in (("3a", PPO), ("3b", dwc))
    ]
    if notes:
        findings[0].notes.append(notes)
    return Claim(
        "3",
        "RL beats PID at large arm lengths (PPO and PPO-DWC)",
        "Figs. 10-11: PID oscillates for L beyond 0.6 m, RL degrades less",
        f"robustness_size (start [-15, -10, -10] deg), L >= {LARGE_ARM_M:g} m; "
        "PID is deterministic (one value for all seeds)",
        findings,
    )


def _claim5(data: StudyData) -> Claim:
    pairs = (("ppo_pd-param_iii", "ppo_pd-param_ii"), ("ppo_pd-param_ii", "ppo_pd-param_i"))
    findings = []
    for i, (a, b) in enumerate(pairs):
        tag = "ab"[i]
        findings.append(_final(data, f"5{tag}1", a, b, "return"))
        findings.append(_final(data, f"5{tag}2", a, b, "value_loss"))
        findings.append(
            _better_score(
                data,
                f"5{tag}3",
                "stability",
                a,
                b,
                "stability-test steady-state MAE (deg, lower)",
                _mean_mae,
                "deg",
            )
        )
    return Claim(
        "5",
        "The more stable the PD parameters, the better PPO-PD (III > II > I)",
        "Figs. 13, 14, 16: value loss, return and steady-state error",
        "final return and final value loss (mean of the last 10 % of the frames), and the "
        "stability test's steady-state MAE (Fig. 16's set-up), for III vs II and II vs I",
        findings,
    )


def _claim6(data: StudyData, dwc: str = DWC, binding: float = math.nan) -> Claim:
    conv = data.convergence
    others = (PPO, dwc, *PD_VARIANTS)
    findings = [_faster(data, conv, f"6a{i + 1}", DWC_PD, o) for i, o in enumerate(others)]
    # DWC-PD against a variant without DWC: DWC's effect, under the verdict rule
    gate_dwc(
        [f for f, o in zip(findings, others, strict=True) if not o.startswith("ppo_dwc")], binding
    )
    for i, other in enumerate(("ppo_pd-param_iii", dwc)):
        tag = "12"[i]
        findings.append(
            _better_score(
                data,
                f"6b{tag}",
                "worst_case",
                DWC_PD,
                other,
                "worst-case steady-state MAE (deg, lower)",
                _mean_mae,
                "deg",
            )
        )
        findings.append(
            _better_score(
                data,
                f"6b{tag}'",
                "worst_case",
                DWC_PD,
                other,
                "worst-case IAE (deg s, lower)",
                _sum_iae,
                "deg s",
                primary=False,
            )
        )
    if not (math.isfinite(binding) and binding >= BINDING_CUT):
        gate_dwc([f for f in findings if f.key.startswith("6b1")], binding)
    return Claim(
        "6",
        "PPO-DWC-PD converges fastest and is the most stable in the worst case",
        "Figs. 17-19: fastest to the maximum reward; L = 1.5 m from [-40, -40, -40] deg",
        "6a: convergence as in claim 1 against every other variant; 6b: worst case "
        "(L = 1.5 m, [-40, -40, -40] deg) against PPO-PD (III) and PPO-DWC",
        findings,
    )


def _claim7(data: StudyData) -> Claim:
    per = data.scores.get("stability", {})
    yn = {True: "yes", False: "no"}

    def check(key: str, label: str, what: str, expect: Callable[[Scores], bool]) -> Finding:
        if label not in per:
            return missing(key, DISPLAY[label], what, "no stability result")
        s = per[label][-1]
        axes = "/".join(yn[bool(x)] for x in s.settled_axes[0])
        value = (
            f"settled r/p/y: {axes}; left envelope: {yn[bool(s.left[0])]}; "
            f"MAE {fmt(s.mae[0], 'deg')}"
        )
        ok = bool(expect(s))
        return Finding(
            key,
            DISPLAY[label],
            what,
            value,
            "deterministic",
            "n/a",
            stats.HOLDS if ok else stats.FAILS,
        )

    findings = [
        check("7a", "pd-param_i", "does not stabilise", lambda s: not s.settled[0]),
        check(
            "7b",
            "pd-param_ii",
            "stabilises roll and pitch",
            lambda s: bool(s.settled_axes[0, :2].all()),
        ),
        check("7c", "pd-param_ii", "does not stabilise yaw", lambda s: not s.settled_axes[0, 2]),
        check("7d", "pd-param_iii", "stabilises", lambda s: bool(s.settled[0])),
    ]
    return Claim(
        "7",
        "PD I alone does not stabilise; PD II stabilises roll and pitch but not yaw; PD III does",
        "Fig. 15, Sec. IV.B.2",
        "stability scenario ([-30, -30, -30] deg), the PD law alone; an axis is "
        "stabilised if it stays in the envelope and settles within 1 deg for the last >= 1 s",
        findings,
    )


def convergence_sensitivity(
    data: StudyData,
) -> tuple[dict[float, float], list[tuple[str, dict[float, str]]]]:
    """Verdicts of the convergence comparisons (1, 4a-c, 6a) at other threshold fractions.

    Returns:
        The threshold T of every fraction, and per comparison its verdict per fraction.
    """
    rule = data.spec.convergence
    fractions = sorted({rule.fraction, *rule.sensitivity})
    dwc = primary_dwc(data)
    pairs = [("1a", dwc, PPO)]
    pairs += [(f"4{c}", v, PPO) for c, v in zip("abc", PD_VARIANTS, strict=True)]
    pairs += [(f"6a{i + 1}", DWC_PD, o) for i, o in enumerate((PPO, dwc, *PD_VARIANTS))]
    rows: dict[str, dict[float, str]] = {}
    names: dict[str, str] = {}
    thresholds: dict[float, float] = {}
    for fr in fractions:
        conv, thr = data.convergence_at(fr)
        thresholds[fr] = thr[0]
        binding = ppo_binding(data)
        for key, a, b in pairs:
            f = _faster(data, conv, key, a, b)
            if key == "1a" or (key.startswith("6a") and not b.startswith("ppo_dwc")):
                gate_dwc([f], binding)
            names[key] = f"{key}: {f.name}"
            rows.setdefault(key, {})[fr] = f.verdict
    return thresholds, [(names[k], rows[k]) for k, _, _ in pairs]
