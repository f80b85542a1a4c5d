"""Metrics against synthetic responses with known answers (hand derivations in comments)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadrl.results import metrics as m
from quadrl.results import stats as rstats


def _stack(*axes: np.ndarray) -> np.ndarray:
    """(T,) signals per axis -> (1, T, 3)."""
    return np.stack(axes, axis=-1)[None]


def _exp(e0: float, tau: float, dt: float, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(round(t_end / dt) + 1) * dt
    return t, e0 * np.exp(-t / tau)


def _second_order(e0: float, zeta: float, wn: float, dt: float, t_end: float) -> np.ndarray:
    # unit step response y(t) = 1 - exp(-zeta wn t) (cos(wd t) + zeta / sqrt(1 - zeta^2)
    # sin(wd t)); the error to the target is e = e0 (1 - y).
    t = np.arange(round(t_end / dt) + 1) * dt
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    return e0 * (1 - y)


def test_settling_time_of_exponential_is_tau_ln_ratio():
    # |e| = 30 exp(-t/tau) enters the 1 deg band at t = tau ln(30 / 1) and never leaves.
    dt = 0.02
    _, roll = _exp(30.0, 0.5, dt, 10.0)
    _, pitch = _exp(-20.0, 0.3, dt, 10.0)  # sign does not matter: tau ln 20
    yaw = np.full_like(roll, 5.0)  # never inside the band
    ts = m.settling_time(_stack(roll, pitch, yaw), dt, band_deg=1.0)
    assert ts.shape == (1, 3)
    assert ts[0, 0] == pytest.approx(0.5 * math.log(30.0), abs=1e-3)
    assert ts[0, 1] == pytest.approx(0.3 * math.log(20.0), abs=1e-3)
    assert ts[0, 2] == math.inf


def test_settling_time_band_and_hold():
    dt = 0.02
    _, e = _exp(30.0, 0.5, dt, 10.0)
    # 2 deg band: tau ln 15
    assert m.settling_time(_stack(e, e, e), dt, 2.0)[0, 0] == pytest.approx(
        0.5 * math.log(15), abs=1e-3
    )
    # every sample inside: 0
    assert m.settling_time(_stack(e * 0.01, e * 0.01, e * 0.01), dt)[0, 0] == 0.0
    # inside only for the last 0.5 s: settled without a hold, not with a 1 s hold
    late = np.where(np.arange(e.size) * dt < 9.5, 5.0, 0.0)
    x = _stack(late, late, late)
    assert m.settling_time(x, dt, 1.0, hold_s=0.0)[0, 0] == pytest.approx(9.5 - dt, abs=dt)
    assert m.settling_time(x, dt, 1.0, hold_s=1.0)[0, 0] == math.inf


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_overshoot_of_underdamped_second_order(zeta):
    # peak overshoot of a second-order step response: exp(-zeta pi / sqrt(1 - zeta^2))
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    e = _second_order(-30.0, zeta, 6.0, 0.001, 6.0)
    os_ = m.overshoot(_stack(e, -e, 0.5 * e))
    np.testing.assert_allclose(os_[0], expected, rtol=2e-3)


def test_overshoot_zero_for_monotone_and_nan_without_initial_error():
    _, e = _exp(30.0, 0.5, 0.02, 5.0)
    os_ = m.overshoot(_stack(e, e, np.zeros_like(e)))
    assert os_[0, 0] == 0.0 and os_[0, 1] == 0.0
    assert math.isnan(os_[0, 2])  # |e(0)| = 0 <= 1 deg: undefined


def test_rise_time_of_exponential_is_tau_ln9():
    # y = 1 - exp(-t/tau) reaches 0.1 at tau ln(10/9) and 0.9 at tau ln 10: tau ln 9
    dt = 0.005
    _, e = _exp(-30.0, 0.4, dt, 5.0)
    rt = m.rise_time(_stack(e, e, e), dt)
    np.testing.assert_allclose(rt[0], 0.4 * math.log(9.0), atol=1e-4)
    # 5 % to 95 %: tau ln 19
    rt = m.rise_time(_stack(e, e, e), dt, low=0.05, high=0.95)
    np.testing.assert_allclose(rt[0], 0.4 * math.log(19.0), atol=1e-4)


def test_rise_time_never_reached_is_inf():
    dt = 0.02
    e = np.full(200, 30.0)
    e[50:] = 10.0  # only 2/3 of the error removed
    assert m.rise_time(_stack(e, e, e), dt)[0, 0] == math.inf


def test_iae_of_known_signals():
    dt = 0.001
    t, e = _exp(30.0, 0.5, dt, 4.0)
    # integral of 30 exp(-t/tau) over [0, T] = 30 tau (1 - exp(-T/tau))
    expected_exp = 30 * 0.5 * (1 - math.exp(-4.0 / 0.5))
    # integral of |10 sin(2 pi t)| over 4 periods = 4 * 2 * 10 / pi
    s = 10 * np.sin(2 * np.pi * t)
    out = m.iae(_stack(e, s, np.full_like(t, -2.0)), dt)
    np.testing.assert_allclose(out[0], [expected_exp, 80 / math.pi, 8.0], rtol=1e-5)


def test_steady_state_mae_uses_only_the_last_window():
    dt = 0.02
    t = np.arange(501) * dt
    big = np.where(t < 8.0 - 1e-9, 40.0, 0.5 + 0.2 * np.sin(2 * np.pi * t))
    neg = -big
    out = m.steady_state_mae(_stack(big, neg, np.ones_like(t)), dt, window_s=2.0)
    # the window [8, 10] s holds whole periods of the sine: mean |0.5 + 0.2 sin| = 0.5
    np.testing.assert_allclose(out[0], [0.5, 0.5, 1.0], atol=1e-12)
    # a 3 s window includes one second at 40 deg: (50 * 40 + 101 * 0.5) / 151 samples
    out3 = m.steady_state_mae(_stack(big, big, big), dt, window_s=3.0)
    assert out3[0, 0] == pytest.approx((50 * 40 + 101 * 0.5) / 151, rel=1e-9)


def test_masked_samples_after_exit():
    dt = 0.02
    _, e = _exp(30.0, 0.5, dt, 10.0)
    x = np.repeat(_stack(e, e, e), 2, axis=0)
    alive = np.ones(x.shape[:2], dtype=bool)
    alive[1, 100:] = False  # run 1 left the envelope at t = 2 s
    masked = m.mask_after_exit(x, alive)
    ss = m.steady_state_mae(masked, dt)
    st = m.settling_time(masked, dt)
    ia = m.iae(masked, dt)
    rt = m.rise_time(masked, dt)
    assert np.isfinite(ss[0]).all() and np.isnan(ss[1]).all()
    assert np.isfinite(st[0]).all() and np.isinf(st[1]).all()
    assert np.isfinite(ia[0]).all() and np.isnan(ia[1]).all()
    np.testing.assert_allclose(rt[1], rt[0])  # rose before it left


def test_peak_rate_effort_and_saturation():
    rates = np.zeros((1, 4, 3))
    rates[0, :, 0] = [0.0, -100.0, 50.0, 300.0]
    alive = np.array([[True, True, True, False]])
    assert m.peak_rate(rates, alive)[0, 0] == 100.0  # the 300 deg/s sample is outside
    assert m.peak_rate(rates)[0, 0] == 300.0
    applied = np.array([[[0.5, 0.5, 0.5, 0.5], [0.0, 1.0, 0.5, 0.5], [0.6, 0.4, 0.5, 0.5]]])
    # deviations^2 from 0.5: step means 0, 0.125, 0.005 -> mean over the 3 alive steps
    assert m.control_effort(applied, 0.5, alive)[0] == pytest.approx((0 + 0.125 + 0.005) / 3)
    # two of twelve (step, rotor) samples at a limit
    assert m.saturation_fraction(applied, alive)[0] == pytest.approx(2 / 12)
    alive2 = np.array([[True, True, False, False]])
    assert m.saturation_fraction(applied, alive2)[0] == pytest.approx(2 / 8)


@pytest.mark.parametrize(
    ("df", "q"), [(1, 12.706204736), (4, 2.776445105), (10, 2.228138852), (30, 2.042272456)]
)
def test_student_t_quantile(df, q):
    assert rstats.student_t_quantile(0.975, df) == pytest.approx(q, abs=1e-8)
    assert rstats.student_t_quantile(0.025, df) == pytest.approx(-q, abs=1e-8)


def test_confidence_interval_of_known_sample():
    # [1..5]: mean 3, sample std sqrt(2.5), half-width t(0.975, 4) sqrt(2.5) / sqrt(5)
    agg = rstats.aggregate(np.array([1.0, 2.0, 3.0, 4.0, 5.0]))
    half = 2.776445105 * math.sqrt(2.5) / math.sqrt(5)
    assert agg["mean"] == pytest.approx(3.0)
    assert agg["std"] == pytest.approx(math.sqrt(2.5))
    assert agg["ci_low"] == pytest.approx(3.0 - half, abs=1e-8)
    assert agg["ci_high"] == pytest.approx(3.0 + half, abs=1e-8)
    assert int(agg["n"]) == 5


def test_aggregate_skips_non_finite_per_element():
    v = np.array([[1.0, np.inf], [3.0, 2.0], [np.nan, 4.0]])
    agg = rstats.aggregate(v)
    np.testing.assert_allclose(agg["mean"], [2.0, 3.0])
    np.testing.assert_array_equal(agg["n"], [2, 2])
    one = rstats.aggregate(np.array([[1.0], [np.nan]]))
    assert one["mean"][0] == 1.0 and math.isnan(one["std"][0]) and math.isnan(one["ci_low"][0])


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="shape"):
        m.settling_time(np.zeros((10, 3)), 0.02)
    with pytest.raises(ValueError, match="dt"):
        m.iae(np.zeros((1, 10, 3)), 0.0)
    with pytest.raises(ValueError, match="low < high"):
        m.rise_time(np.zeros((1, 10, 3)), 0.02, low=0.9, high=0.1)
