"""Claims, figures and the report on the synthetic study of conftest.py (no training)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quadrl.apps.reproduce.claims import evaluate_claims
from quadrl.apps.reproduce.data import load_study
from quadrl.apps.reproduce.figures import make_figures
from quadrl.apps.reproduce.report import claims_text_table, write_report
from quadrl.apps.reproduce.spec import VARIANTS
from quadrl.apps.reproduce.sweep import discover_runs


@pytest.fixture(scope="module")
def study(synthetic_study):
    records = discover_runs(synthetic_study.runs_dir)
    data = load_study(synthetic_study, records)
    return data, evaluate_claims(data)


def test_runs_are_found_and_the_failed_one_is_set_aside(study, synthetic_study):
    data, _ = study
    assert sorted(data.runs) == sorted(v.key for v in VARIANTS)
    assert all(len(r) == 3 for r in data.runs.values())
    assert len(data.failed) == 1 and data.failed[0].variant == "ppo"
    assert "RuntimeError: boom" in data.failed[0].reason


def test_convergence_uses_one_threshold_and_orders_the_variants(study):
    data, _ = study
    thr, r_lo, r_hi = data.threshold
    # R_hi: the worst seed-mean final return (PPO, still rising); R_lo: the first points
    finals = {v: np.mean(list(f.values())) for v, f in data.final_return.items()}
    assert r_hi == pytest.approx(min(finals.values())) and min(finals, key=finals.get) == "ppo"
    assert r_lo == pytest.approx(-480.0, abs=1.5)
    assert thr == pytest.approx(r_lo + 0.9 * (r_hi - r_lo))

    def mean_frames(v):
        return np.mean([c.frames for c in data.convergence[v].values()])

    assert mean_frames("ppo_pd-param_iii") < mean_frames("ppo_dwc") < mean_frames("ppo")
    assert not any(c.censored for v in data.convergence.values() for c in v.values())
    # seconds = frames / fps at that frame (fps about 40k in the synthetic logs)
    c = data.convergence["ppo"][0]
    assert c.seconds == pytest.approx(c.frames / 40_000, rel=0.03)


def test_every_claim_gets_the_designed_verdict(study, expected_verdicts):
    _, claims = study
    assert [c.id for c in claims] == [str(i) for i in range(1, 9)]
    assert {c.id: c.verdict for c in claims} == expected_verdicts
    by_key = {f.key: f for c in claims for f in c.findings}
    assert by_key["5a1"].verdict == "does not hold"  # II's final return beats III's
    assert by_key["5b1"].verdict == "holds"
    assert by_key["6a3"].verdict == "inconclusive"  # both at their first logged point
    assert by_key["7a"].verdict == "holds" and by_key["7c"].verdict == "does not hold"
    assert by_key["3a"].comparison is not None and by_key["3a"].comparison.diff.n == 3
    assert "0.9" in " ".join(by_key["3a"].notes)  # PID does not settle from 0.9 m on


def test_penalised_scores_count_a_crash_as_the_envelope_limit(study):
    from quadrl.apps.reproduce.data import penalised_scores
    from quadrl.results.io import Trajectories
    from quadrl.results.scoring import EvalResult, compute_metrics

    t = np.arange(201) * 0.02  # 4 s
    att = np.zeros((2, 201, 3))
    att[1, 50:] = 50.0  # run 1 leaves the envelope at t = 1 s
    alive = np.ones((2, 201), dtype=bool)
    alive[1, 50:] = False
    traj = Trajectories(
        "x",
        "s",
        0.02,
        45.0,
        t,
        att,
        np.zeros_like(att),
        np.zeros_like(att),
        np.full((2, 200, 4), 0.5),
        alive,
        np.array([0.31, 0.31]),
        np.zeros((2, 3)),
        np.full(2, 0.5),
    )
    summary = EvalResult(traj, compute_metrics(traj)).summary()
    assert np.isnan(summary["runs"][1]["metrics"]["iae_deg_s"][0])  # undefined there
    s = penalised_scores(summary, traj)
    assert s.left.tolist() == [False, True] and s.settled.tolist() == [True, False]
    assert s.mae[0] == 0 and s.mae[1] == pytest.approx(45.0)  # the last 2 s are all outside
    # IAE: 45 deg on 3 axes from t = 1 s to 4 s, plus the trapezoid's half step at the jump
    assert s.iae[1] == pytest.approx(3 * 45.0 * 3.01, rel=1e-9)


def test_report_has_every_section_figure_and_claim(study, synthetic_study):
    data, claims = study
    figures = make_figures(data)
    assert not [f for f in figures if f.error], [f.error for f in figures if f.error]
    for f in figures:
        assert (synthetic_study.figures_dir / f.file).stat().st_size > 5_000, f.file
    meta = {
        "command": "python scripts/reproduce.py --x",
        "sweep_commands": ["python a"],
        "phases": {"train": 12.5, "evaluate": 3.0},
        "machine": {"cpu": "test"},
        "eval_errors": [],
        "started": "now",
    }
    path = write_report(data, claims, figures, meta)
    text = path.read_text()
    for section in (
        "## Set-up",
        "### Budget",
        "### Wall time per phase",
        "## Statistical rule",
        "### Convergence",
        "## Claims",
        "## Training",
        "## Evaluation",
        "## Figures",
        "## Problems",
    ):
        assert section in text, section
    for f in figures:
        assert f"(figures/{f.file})" in text
    assert "python scripts/reproduce.py --x" in text and "1932.4" in text
    assert "ppo_seed3: FAILED: RuntimeError: boom" in text
    for c in claims:
        assert f"| {c.id} | {c.title} |" in text and f"**{c.verdict}**" in text
    saved = json.loads((synthetic_study.study_dir / "claims.json").read_text())
    assert [c["verdict"] for c in saved["claims"]] == [c.verdict for c in claims]
    table = claims_text_table(claims)
    assert len(table.splitlines()) == 1 + len(claims) and "does not hold" in table


def test_report_names_no_machine_path_and_carries_the_quick_caveat(study, synthetic_study):
    import sys

    from quadrl.apps.reproduce.report import QUICK_CAVEAT
    from quadrl.apps.reproduce.sweep import ROOT

    data, claims = study
    out = synthetic_study.study_dir.resolve()
    meta = {
        "command": f"python scripts/reproduce.py --quick --out {out.parent}",
        "sweep_commands": [f"{sys.executable} {ROOT}/scripts/train.py hydra.sweep.dir={out}/a"],
        "phases": {},
        "machine": {},
        "eval_errors": [{"label": "pid", "seed": 0, "error": f"no file {out}/eval/x.json"}],
    }
    text = write_report(data, claims, [], meta).read_text()
    assert str(out.parent) not in text and str(ROOT) not in text and sys.executable not in text
    assert "python scripts/train.py hydra.sweep.dir=<out>/default/a" in text
    assert "--out <out>" in text and "no file <out>/default/eval/x.json" in text
    # the smoke-test caveat sits next to the verdicts, in the report and on the console
    claims_part = text.split("## Claims", 1)[1].lstrip()
    assert claims_part.startswith(f"> {QUICK_CAVEAT}")
    table = claims_text_table(claims, quick=True).splitlines()
    assert QUICK_CAVEAT in table[0] and QUICK_CAVEAT in table[-1]
    saved = json.loads((synthetic_study.study_dir / "claims.json").read_text())
    assert saved["caveat"] == QUICK_CAVEAT
