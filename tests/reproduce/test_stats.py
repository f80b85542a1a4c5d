"""The verdict rule and the convergence measure on hand-made numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadrl.apps.reproduce import stats
from quadrl.apps.reproduce.stats import FAILS, HOLDS, INCONCLUSIVE


def test_t_interval_matches_the_hand_value():
    # [1, 2, 3]: mean 2, s = 1, t_{0.975, 2} = 4.302653 -> half-width 4.302653 / sqrt(3)
    ci = stats.t_interval([1.0, 2.0, 3.0])
    assert ci.mean == 2.0 and ci.std == 1.0 and ci.n == 3
    assert ci.high - ci.mean == pytest.approx(4.302653 / math.sqrt(3), rel=1e-6)
    assert ci.low == pytest.approx(2.0 - 2.484138, rel=1e-6)


def test_t_interval_skips_non_finite_values_and_needs_two():
    assert stats.t_interval([1.0, np.nan, np.inf, 3.0]).n == 2
    one = stats.t_interval([5.0])
    assert one.n == 1 and one.mean == 5.0 and math.isnan(one.low)
    assert stats.t_interval([]).n == 0


@pytest.mark.parametrize(
    ("a", "b", "higher", "expected"),
    [
        # a clearly lower (better) error than b in every seed
        ({0: 1.0, 1: 1.1, 2: 0.9}, {0: 2.0, 1: 2.2, 2: 1.9}, False, HOLDS),
        # the opposite, significantly
        ({0: 2.0, 1: 2.2, 2: 1.9}, {0: 1.0, 1: 1.1, 2: 0.9}, False, FAILS),
        # differences of both signs: the interval contains 0
        ({0: 1.0, 1: 3.0, 2: 2.0}, {0: 2.0, 1: 2.0, 2: 2.1}, False, INCONCLUSIVE),
        # higher is better: a return
        ({0: -10.0, 1: -11.0, 2: -10.5}, {0: -20.0, 1: -19.0, 2: -21.0}, True, HOLDS),
        ({0: -20.0, 1: -19.0, 2: -21.0}, {0: -10.0, 1: -11.0, 2: -10.5}, True, FAILS),
        # one seed only: never a verdict
        ({0: 1.0}, {0: 2.0}, False, INCONCLUSIVE),
        # identical values: the interval is the point 0
        ({0: 1.0, 1: 1.0}, {0: 1.0, 1: 1.0}, False, INCONCLUSIVE),
        # a constant nonzero difference: the interval is a point above 0
        ({0: 1.0, 1: 2.0}, {0: 2.0, 1: 3.0}, False, HOLDS),
    ],
)
def test_compare_verdicts(a, b, higher, expected):
    assert stats.compare(a, b, higher).verdict == expected


def test_compare_orients_the_difference_and_pairs_by_seed():
    comp = stats.compare({0: 1.0, 1: 2.0, 5: 9.0}, {0: 3.0, 1: 5.0, 2: 7.0}, False)
    assert comp.diff.n == 2  # seeds 0 and 1 only
    assert comp.diff.mean == pytest.approx(2.5)  # (3 - 1 + 5 - 2) / 2, > 0 supports "a lower"


def test_a_deterministic_baseline_is_one_number_for_every_seed():
    comp = stats.compare({0: 1.0, 1: 1.2, 2: 0.8}, 5.0, False)
    assert comp.verdict == HOLDS and comp.diff.mean == pytest.approx(4.0)
    assert comp.b_ci.n == 1 and comp.b_ci.mean == 5.0
    assert stats.compare({0: 6.0, 1: 6.5, 2: 7.0}, 5.0, False).verdict == FAILS


def test_censoring_rules_out_a_verdict_it_could_have_caused():
    a, b = {0: 1.0, 1: 1.1, 2: 0.9}, {0: 3.0, 1: 3.0, 2: 3.0}
    assert stats.compare(a, b, False).verdict == HOLDS
    # a censored run on the claimed-faster side: its true time could be anything longer
    guarded = stats.compare(a, b, False, censored_a=[1])
    assert guarded.verdict == INCONCLUSIVE and "censored" in guarded.notes[0]
    # censoring the slower side only makes its times lower bounds: 'holds' stands
    assert stats.compare(a, b, False, censored_b=[0, 1, 2]).verdict == HOLDS
    # and a 'does not hold' with the other side censored is ruled out
    assert stats.compare(b, a, False, censored_b=[0]).verdict == INCONCLUSIVE
    assert stats.compare(b, a, False).verdict == FAILS


def test_combine():
    assert stats.combine([HOLDS, HOLDS]) == HOLDS
    assert stats.combine([HOLDS, INCONCLUSIVE]) == INCONCLUSIVE
    assert stats.combine([HOLDS, FAILS, INCONCLUSIVE]) == FAILS
    assert stats.combine([]) == INCONCLUSIVE


def test_trailing_mean_and_first_sustained_crossing():
    steps = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    values = np.array([0.0, 10.0, 0.0, 10.0, 10.0, 10.0])
    np.testing.assert_allclose(stats.trailing_mean(steps, values, 0.5), values)  # no smoothing
    np.testing.assert_allclose(stats.trailing_mean(steps, values, 2.0)[1:3], [5.0, 5.0])
    # reaches 5 at step 2 but dips at step 3: converged only from step 4
    assert stats.first_sustained(steps, values, 5.0) == 4.0
    assert stats.first_sustained(steps, values, -1.0) == 1.0
    assert stats.first_sustained(steps, np.array([0, 10, 10, 10, 10, 0.0]), 5.0) is None
    assert stats.first_sustained([], [], 0.0) is None


def test_final_mean_and_common_threshold():
    steps = np.arange(1.0, 11.0)
    # the last 20 % of 10 frames: steps 8, 9, 10 -> values 16, 18, 20
    assert stats.final_mean(steps, steps * 2, total=10.0, fraction=0.2) == pytest.approx(18.0)
    assert stats.final_mean(steps, steps, total=100.0, fraction=0.1) == 10.0  # last point
    curves = {
        "slow": [(steps, np.linspace(-100, -10, 10))],
        "fast": [(steps, np.full(10, -5.0))],
    }
    finals = {"slow": [-10.0, -12.0], "fast": [-5.0]}
    # R_lo = -100, R_hi = min(-11, -5) = -11 -> T = -100 + 0.9 * 89
    thr, lo, hi = stats.common_threshold(curves, finals, 0.9)
    assert (lo, hi) == (-100.0, -11.0) and thr == pytest.approx(-19.9)
