"""Metrics at the edges the synthetic step responses do not reach: zero-mean oscillations
(an error that changes sign), where a mean of the signed error would score a failing
controller as perfect."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadrl.results import metrics as m


def _t(t_end: float, dt: float) -> np.ndarray:
    return np.arange(round(t_end / dt) + 1) * dt


@pytest.mark.parametrize("amplitude", [0.5, 3.0, 20.0])
@pytest.mark.parametrize("freq_hz", [1.0, 2.5])
def test_steady_state_mae_of_a_zero_mean_sine_is_2a_over_pi(amplitude, freq_hz):
    # mean over whole periods of |A sin(w t)| = (1/pi) int_0^pi A sin = 2 A / pi; the 2 s
    # window holds 2 (or 5) whole periods, sampled finely enough for 1e-4 relative accuracy
    dt = 0.001
    t = _t(10.0, dt)
    sine = amplitude * np.sin(2 * np.pi * freq_hz * t)
    error = np.stack((sine, -sine, amplitude * np.cos(2 * np.pi * freq_hz * t)), -1)[None]
    out = m.steady_state_mae(error, dt, window_s=2.0)
    np.testing.assert_allclose(out[0], 2 * amplitude / math.pi, rtol=2e-3)


def test_iae_of_an_oscillation_counts_both_signs_and_uses_trapezoids():
    # int_0^T |A cos(2 pi f t)| dt = 2 A T / pi over whole half-periods (here f = 1 Hz,
    # T = 4 s). The end samples sit at |cos| = 1, so a rectangle rule is off by A dt (half
    # a sample at each end) while the trapezoid rule is off by 0.0084 here (the kinks of
    # |cos| at its zeros): the bound below separates the two.
    dt, amplitude = 0.01, 10.0
    t = _t(4.0, dt)
    cos = amplitude * np.cos(2 * np.pi * t)
    out = m.iae(np.stack((cos, -cos, np.zeros_like(t)), -1)[None], dt)
    expected = 2 * amplitude * 4.0 / math.pi
    np.testing.assert_allclose(out[0, :2], expected, rtol=1e-3)
    assert abs(out[0, 0] - expected) < 0.2 * amplitude * dt
    assert out[0, 2] == 0.0


def test_oscillation_inside_the_band_settles_and_outside_never_does():
    dt = 0.02
    t = _t(10.0, dt)
    small = 0.8 * np.sin(2 * np.pi * t)  # always inside the 1 deg band
    large = 3.0 * np.sin(2 * np.pi * t)  # leaves the band every half period
    out = m.settling_time(np.stack((small, large, large), -1)[None], dt, band_deg=1.0, hold_s=1.0)
    assert out[0, 0] == 0.0
    assert np.isinf(out[0, 1:]).all()
