"""A claim's verdict at its edges: secondary findings are shown, never counted."""

from __future__ import annotations

import pytest

from quadrl.apps.reproduce import stats
from quadrl.apps.reproduce.claims import Claim, Finding
from quadrl.apps.reproduce.stats import FAILS, HOLDS, INCONCLUSIVE


def _finding(key: str, verdict: str, primary: bool) -> Finding:
    return Finding(key, key, "m", "a", "b", "d", verdict, primary)


@pytest.mark.parametrize("secondary", [FAILS, INCONCLUSIVE])
def test_primary_finding_holds_while_a_secondary_one_does_not(secondary):
    # e.g. claim 2: the steady-state MAE (primary) is better, the IAE (secondary) is not
    claim = Claim(
        "2", "t", "p", "x", [_finding("2", HOLDS, True), _finding("2'", secondary, False)]
    )
    assert claim.verdict == HOLDS


def test_a_failing_secondary_cannot_rescue_or_sink_the_primaries():
    for primary, expected in ((FAILS, FAILS), (INCONCLUSIVE, INCONCLUSIVE)):
        claim = Claim(
            "c", "t", "p", "x", [_finding("a", primary, True), _finding("b", HOLDS, False)]
        )
        assert claim.verdict == expected


def test_every_primary_must_hold():
    parts = [_finding("a", HOLDS, True), _finding("b", INCONCLUSIVE, True)]
    assert Claim("c", "t", "p", "x", parts).verdict == INCONCLUSIVE
    parts = [_finding("a", HOLDS, True), _finding("b", FAILS, True), _finding("c", HOLDS, True)]
    assert Claim("c", "t", "p", "x", parts).verdict == FAILS
    assert Claim("c", "t", "p", "x", [_finding("s", HOLDS, False)]).verdict == INCONCLUSIVE


def test_finding_from_a_comparison_keeps_its_verdict_and_role():
    from quadrl.apps.reproduce.claims import finding

    comp = stats.compare({0: 1.0, 1: 1.1, 2: 0.9}, {0: 2.0, 1: 2.1, 2: 2.2}, False)
    f = finding("2'", "n", "IAE", comp, "deg s", primary=False)
    assert f.verdict == HOLDS and not f.primary and f.comparison is comp
