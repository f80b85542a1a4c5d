"""The verdict rule (issue 7): where PPO's binding clip fraction is below the cut, every
finding about DWC's effect is "not tested"; findings that do not involve DWC keep theirs."""

from __future__ import annotations

import pytest

from quadrl.apps.reproduce.claims import evaluate_claims
from quadrl.apps.reproduce.data import load_study
from quadrl.apps.reproduce.spec import BINDING_CUT
from quadrl.apps.reproduce.sweep import discover_runs


def _claims(build_study, root, binding):
    spec = build_study(root, binding=binding)
    data = load_study(spec, discover_runs(spec.runs_dir))
    return {c.id: c for c in evaluate_claims(data)}


@pytest.fixture(scope="module")
def low(study_builder, tmp_path_factory):
    return _claims(study_builder, tmp_path_factory.mktemp("low"), binding=BINDING_CUT / 5)


def test_dwc_claims_are_not_tested_below_the_cut(low):
    # claims 1 and 2 compare PPO-DWC with PPO only: every finding is gated
    for cid in ("1", "2"):
        assert low[cid].verdict == "not tested", cid
        assert {f.verdict for f in low[cid].findings} == {"not tested"}
        assert any("binding clip fraction" in n for f in low[cid].findings for n in f.notes)


def test_findings_without_dwc_keep_their_verdicts_below_the_cut(low, expected_verdicts):
    # claims 3 (each RL variant against the PID), 4-5 (SAS against PPO) and 7 (the PD laws
    # alone) compare no DWC variant with a variant without DWC
    for cid in ("3", "4", "5", "7"):
        assert low[cid].verdict == expected_verdicts[cid], cid
        assert "not tested" not in {f.verdict for f in low[cid].findings}


def test_claim6_gates_only_its_comparisons_with_variants_without_dwc(low):
    findings = low["6"].findings
    gated = [f for f in findings if f.verdict == "not tested"]
    assert gated and len(gated) < len(findings)


def test_just_above_the_cut_the_claims_are_tested(study_builder, tmp_path, expected_verdicts):
    at = _claims(study_builder, tmp_path, binding=BINDING_CUT * 1.05)
    assert at["1"].verdict == expected_verdicts["1"]
    assert at["2"].verdict == expected_verdicts["2"]
