"""Step-response metrics: the one definition of each. Pure numpy, no torch.

Every per-axis metric takes an attitude-error array ``error`` of shape ``(R, T, 3)`` in
degrees (R runs, T samples ``t_k = k * dt`` from ``t_0 = 0``, axes roll/pitch/yaw) and
returns ``(R, 3)``. A sample that is ``NaN`` is *masked*: the run had left the flight
envelope (see :func:`mask_after_exit`), and a metric whose definition needs a masked sample
is undefined for that run.

Conventions:

- ``NaN`` = undefined (the run left the envelope inside the window that the metric needs,
  or the axis starts with no error to speak of); ``inf`` = the event never happens in the
  horizon (never settles, never rises to 90 %).
- Crossing times are linearly interpolated between samples, so they are not quantised
  to ``dt``.
- Step-response metrics (overshoot, rise time) use the normalised response
  ``y(t) = 1 - e(t) / e(0)``, which goes from 0 to 1 when the error is driven to 0.
  They are ``NaN`` for an axis whose ``|e(0)|`` does not exceed ``min_initial_deg``.
- The steady-state window is :func:`final_window`, for every metric that has one.
- *Penalised* scores (:func:`penalise_after_exit`) count a run that left the envelope at
  the envelope limit from its first sample outside on, so that a crash scores worse than
  any run that stays in; the metrics themselves stay undefined (NaN) there.

Consumers (evaluation, reproduction, robustness study, benchmarks, PID tuner) import these
functions; none keeps its own copy (``tests/test_results_core.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def _as_error(error: ArrayLike) -> FloatArray:
    e = np.asarray(error, dtype=np.float64)
    if e.ndim != 3:
        raise ValueError(f"error must have shape (R, T, axes), got {e.shape}")
    if e.shape[1] < 2:
        raise ValueError(f"error needs at least 2 time samples, got {e.shape[1]}")
    return e


def _check_dt(dt: float) -> float:
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0 (s), got {dt!r}")
    return float(dt)


def mask_after_exit(values: ArrayLike, alive: ArrayLike) -> FloatArray:
    """``values`` with every sample where ``alive`` is False set to NaN.

    Args:
        values: ``(R, T, ...)``.
        alive: ``(R, T)`` bool, True while the run is still inside the envelope.

    Returns:
        ``(R, T, ...)`` float64 copy.
    """
    v = np.array(values, dtype=np.float64)
    a = np.asarray(alive, dtype=bool)
    if a.shape != v.shape[:2]:
        raise ValueError(f"alive must have shape {v.shape[:2]}, got {a.shape}")
    v[~a] = np.nan
    return v


def _crossing_time(above: FloatArray, level: float, k: NDArray[np.int64], dt: float) -> FloatArray:
    """Time where the linear interpolant of ``above`` between samples ``k - 1`` and ``k``
    reaches ``level`` (``above[k-1] < level <= above[k]``); ``k == 0`` gives 0."""
    prev = np.take_along_axis(above, np.maximum(k - 1, 0)[:, None, :], axis=1)[:, 0]
    cur = np.take_along_axis(above, k[:, None, :], axis=1)[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(cur > prev, (level - prev) / (cur - prev), 1.0)
    frac = np.clip(np.nan_to_num(frac, nan=1.0), 0.0, 1.0)
    return np.where(k == 0, 0.0, (k - 1 + frac) * dt)


def final_window(num_samples: int, dt: float, window_s: float) -> NDArray[np.bool_]:
    """The steady-state window: samples ``t_k = k dt`` with ``t_k >= t_end - window_s``
    (101 of them for 2 s at dt = 0.02 s; a tolerance of ``1e-9 dt`` keeps the sample at
    exactly ``t_end - window_s`` in). Every metric with a final window uses this one.

    Args:
        num_samples: T, the number of samples (``t_0 = 0`` .. ``t_end = (T - 1) dt``).
        dt: sample period (s), > 0.
        window_s: window length (s), > 0.

    Returns:
        ``(T,)`` bool.
    """
    dt = _check_dt(dt)
    if not window_s > 0:
        raise ValueError(f"window_s must be > 0, got {window_s!r}")
    if not (isinstance(num_samples, int | np.integer) and num_samples >= 1):
        raise ValueError(f"num_samples must be an int >= 1, got {num_samples!r}")
    t = np.arange(num_samples) * dt
    return t >= t[-1] - window_s - 1e-9 * dt


def penalise_after_exit(error: ArrayLike, alive: ArrayLike, limit_deg: float) -> FloatArray:
    """``|error|`` with every sample outside the envelope set to the envelope limit.

    The scoring rule of the reproduction and robustness reports: a run that leaves the
    envelope counts as ``limit_deg`` on every axis from its first sample outside on, so its
    steady-state MAE and IAE (of this array) are worse than those of any run that stays in.

    Args:
        error: ``(R, T, 3)`` attitude error (deg).
        alive: ``(R, T)`` bool, True while inside the envelope.
        limit_deg: the envelope's half-width (deg), > 0.

    Returns:
        ``(R, T, 3)`` float64 absolute error (deg), finite where ``error`` is.
    """
    if not (math.isfinite(limit_deg) and limit_deg > 0):
        raise ValueError(f"limit_deg must be a finite number > 0 (deg), got {limit_deg!r}")
    e = np.abs(_as_error(error))
    a = np.asarray(alive, dtype=bool)
    if a.shape != e.shape[:2]:
        raise ValueError(f"alive must have shape {e.shape[:2]}, got {a.shape}")
    e[~a] = limit_deg
    return e


def steady_state_mae(error: ArrayLike, dt: float, window_s: float = 2.0) -> FloatArray:
    """Mean absolute error over the last ``window_s`` seconds (Figs. 9, 16).

    The window holds the samples with ``t >= t_end - window_s`` (101 samples for 2 s at
    dt = 0.02 s). NaN if any of them is masked.

    Args:
        error: ``(R, T, 3)`` attitude error (deg).
        dt: sample period (s).
        window_s: length of the steady-state window (s), > 0.

    Returns:
        ``(R, 3)`` MAE in deg.
    """
    e = _as_error(error)
    in_window = final_window(e.shape[1], dt, window_s)
    return np.abs(e[:, in_window]).mean(axis=1)


def settled(
    error: ArrayLike, dt: float, band_deg: float = 1.0, window_s: float = 2.0
) -> FloatArray:
    """1.0 where a run ends settled, else 0.0: every axis within ``+-band_deg`` at every
    sample of the last ``window_s`` seconds and no sample masked (the run never left the
    envelope; mask with :func:`mask_after_exit`). The issue-9 robustness criterion.

    Args:
        error: ``(R, T, 3)`` attitude error (deg), NaN after an exit.
        dt: sample period (s).
        band_deg: band half-width (deg).
        window_s: final window (s).

    Returns:
        ``(R,)`` 0.0 or 1.0.
    """
    e = _as_error(error)
    in_window = final_window(e.shape[1], dt, window_s)
    never_left = ~np.isnan(e).any(axis=(1, 2))
    with np.errstate(invalid="ignore"):
        inside = (np.abs(e[:, in_window]) <= band_deg).all(axis=(1, 2))
    return np.asarray(never_left & inside, dtype=np.float64)


def settling_time(
    error: ArrayLike, dt: float, band_deg: float = 1.0, hold_s: float = 0.0
) -> FloatArray:
    """First time after which ``|e|`` enters the band ``band_deg`` and stays in it.

    Interpolated between the last sample outside the band and the next one; 0 if every
    sample is inside; ``inf`` if the last sample is outside or masked (never settles within
    the horizon, or left the envelope), or if the error stays in the band for less than
    ``hold_s`` before the end (an oscillation that happens to pass through the band at
    the last samples has not settled).

    Args:
        error: ``(R, T, 3)`` attitude error (deg).
        dt: sample period (s).
        band_deg: half-width of the band (deg), > 0.
        hold_s: least time in the band before the end of the horizon (s), >= 0.

    Returns:
        ``(R, 3)`` settling time in s.
    """
    e = _as_error(error)
    dt = _check_dt(dt)
    if not band_deg > 0:
        raise ValueError(f"band_deg must be > 0, got {band_deg!r}")
    if not hold_s >= 0:
        raise ValueError(f"hold_s must be >= 0, got {hold_s!r}")
    mag = np.abs(e)
    outside = ~(mag <= band_deg)  # NaN (masked) counts as outside
    n = e.shape[1]
    any_out = outside.any(axis=1)
    last_out = n - 1 - np.argmax(outside[:, ::-1], axis=1)  # (R, 3)
    k = np.minimum(last_out + 1, n - 1)
    # crossing of -|e| upwards through -band between last_out and last_out + 1
    t_cross = _crossing_time(-mag, -band_deg, k, dt)
    result = np.where(any_out, t_cross, 0.0)
    never = any_out & ((last_out == n - 1) | (t_cross > (n - 1) * dt - hold_s + 1e-9 * dt))
    return np.where(never, np.inf, result)


def _normalised_response(
    e: FloatArray, min_initial_deg: float
) -> tuple[FloatArray, NDArray[np.bool_]]:
    e0 = e[:, :1, :]
    defined = np.abs(e0[:, 0]) > min_initial_deg
    with np.errstate(invalid="ignore", divide="ignore"):
        y = 1.0 - e / np.where(np.abs(e0) > 0, e0, 1.0)
    return y, defined


def overshoot(error: ArrayLike, min_initial_deg: float = 1.0) -> FloatArray:
    """Largest excursion past zero error, in % of the initial error.

    ``100 * max(0, max_t (-e(t) / e(0)))`` over the unmasked samples: the peak of the
    normalised response above 1. For a second-order step response with damping ratio
    ``zeta < 1`` this is ``100 exp(-zeta pi / sqrt(1 - zeta^2))``.

    Args:
        error: ``(R, T, 3)`` attitude error (deg).
        min_initial_deg: NaN for an axis with ``|e(0)| <= min_initial_deg`` (deg).

    Returns:
        ``(R, 3)`` overshoot in %.
    """
    e = _as_error(error)
    y, defined = _normalised_response(e, min_initial_deg)
    with np.errstate(invalid="ignore"):
        peak = np.nanmax(np.where(np.isnan(y), -np.inf, y), axis=1)
    return np.where(defined, 100.0 * np.maximum(peak - 1.0, 0.0), np.nan)


def rise_time(
    error: ArrayLike, dt: float, low: float = 0.1, high: float = 0.9, min_initial_deg: float = 1.0
) -> FloatArray:
    """Time for the normalised response to go from ``low`` to ``high`` (10 % to 90 % of the
    initial error removed). For ``e = e0 exp(-t / tau)`` it is ``tau ln 9``.

    Each level's time is the first (interpolated) crossing. ``inf`` if ``high`` is not
    reached before the end or the first masked sample; NaN for an axis with
    ``|e(0)| <= min_initial_deg``.

    Args:
        error: ``(R, T, 3)`` attitude error (deg).
        dt: sample period (s).
        low: lower fraction, in [0, high).
        high: upper fraction, in (low, 1].
        min_initial_deg: see :func:`overshoot`.

    Returns:
        ``(R, 3)`` rise time in s.
    """
    e = _as_error(error)
    dt = _check_dt(dt)
    if not 0 <= low < high <= 1:
        raise ValueError(f"need 0 <= low < high <= 1, got low={low!r}, high={high!r}")
    y, defined = _normalised_response(e, min_initial_deg)
    # Samples after the first masked one never count: the run had left the envelope.
    alive = np.cumprod(~np.isnan(y), axis=1).astype(bool)
    y_alive = np.where(alive, y, -np.inf)
    times = []
    for level in (low, high):
        reached = y_alive >= level
        k = np.argmax(reached, axis=1)
        t = _crossing_time(y_alive, level, k, dt)
        times.append(np.where(reached.any(axis=1), t, np.inf))
    with np.errstate(invalid="ignore"):
        rise = times[1] - times[0]
    return np.where(defined, rise, np.nan)


def iae(error: ArrayLike, dt: float) -> FloatArray:
    """Integral of the absolute error over the horizon, trapezoidal rule (deg s).

    NaN if any sample is masked (the run left the envelope).

    Args:
        error: ``(R, T, 3)`` attitude error (deg).
        dt: sample period (s).

    Returns:
        ``(R, 3)`` IAE in deg s.
    """
    e = _as_error(error)
    dt = _check_dt(dt)
    a = np.abs(e)
    return dt * (a.sum(axis=1) - 0.5 * (a[:, 0] + a[:, -1]))


def peak_rate(rates: ArrayLike, alive: ArrayLike | None = None) -> FloatArray:
    """Largest ``|rate|`` per axis over the samples inside the envelope.

    Args:
        rates: ``(R, T, 3)`` angular rates (deg/s).
        alive: optional ``(R, T)`` bool mask.

    Returns:
        ``(R, 3)`` peak rate in deg/s.
    """
    r = np.abs(np.asarray(rates, dtype=np.float64))
    if alive is not None:
        r = mask_after_exit(r, alive)
    with np.errstate(invalid="ignore"):
        return np.nanmax(np.where(np.isnan(r), -np.inf, r), axis=1)


def _action_mask(applied: FloatArray, alive: ArrayLike | None) -> NDArray[np.bool_]:
    if applied.ndim != 3:
        raise ValueError(f"applied throttle must have shape (R, T, rotors), got {applied.shape}")
    if alive is None:
        return np.ones(applied.shape[:2], dtype=bool)
    a = np.asarray(alive, dtype=bool)
    # an action counts when the state it was computed from was inside the envelope
    a = a[:, : applied.shape[1]]
    if a.shape != applied.shape[:2]:
        raise ValueError(f"alive must cover {applied.shape[:2]}, got {np.shape(alive)}")
    return a


def control_effort(
    applied: ArrayLike, hover: ArrayLike = 0.5, alive: ArrayLike | None = None
) -> FloatArray:
    """Mean squared throttle deviation from hover, over rotors and steps inside the envelope.

    Args:
        applied: ``(R, T, 4)`` applied throttles in [0, 1]; step ``k`` acts on
            ``[t_k, t_{k+1})``.
        hover: hover throttle per rotor, scalar or ``(R,)`` (``total_lift / 4``).
        alive: optional ``(R, T')`` mask of the states, ``T' >= T``.

    Returns:
        ``(R,)`` effort in throttle^2.
    """
    a = np.asarray(applied, dtype=np.float64)
    m = _action_mask(a, alive)
    h = np.broadcast_to(np.asarray(hover, dtype=np.float64), (a.shape[0],))[:, None, None]
    sq = ((a - h) ** 2).mean(axis=2)
    with np.errstate(invalid="ignore"):
        return np.where(m, sq, 0.0).sum(axis=1) / m.sum(axis=1)


def saturation_fraction(
    applied: ArrayLike, alive: ArrayLike | None = None, tol: float = 1e-6
) -> FloatArray:
    """Fraction of (step, rotor) samples inside the envelope where the applied throttle is
    at a limit (``<= tol`` or ``>= 1 - tol``).

    Args:
        applied: ``(R, T, 4)`` applied throttles in [0, 1].
        alive: optional ``(R, T')`` mask of the states, ``T' >= T``.
        tol: distance from 0 or 1 that counts as saturated.

    Returns:
        ``(R,)`` fraction in [0, 1].
    """
    a = np.asarray(applied, dtype=np.float64)
    m = _action_mask(a, alive)
    sat = ((a <= tol) | (a >= 1.0 - tol)).mean(axis=2)
    with np.errstate(invalid="ignore"):
        return np.where(m, sat, 0.0).sum(axis=1) / m.sum(axis=1)


def action_smoothness(action: ArrayLike, alive: ArrayLike | None = None) -> FloatArray:
    """Mean ``|u_k - u_{k-1}|`` per step, over rotors and the step pairs inside the envelope
    (GymFC's "mean delta action"; lower is smoother).

    Args:
        action: ``(R, T, 4)`` throttles (the commanded ones, before any delay or lag).
        alive: optional ``(R, T')`` mask of the states, ``T' >= T``.

    Returns:
        ``(R,)`` throttle per step; NaN for a run with fewer than two steps inside.
    """
    a = np.asarray(action, dtype=np.float64)
    m = _action_mask(a, alive)
    if a.shape[1] < 2:
        return np.full(a.shape[0], np.nan)
    delta = np.abs(np.diff(a, axis=1)).mean(axis=2)  # (R, T - 1)
    pair = m[:, 1:] & m[:, :-1]
    with np.errstate(invalid="ignore"):
        return np.where(pair, delta, 0.0).sum(axis=1) / pair.sum(axis=1)


def mean_motor_output(applied: ArrayLike, alive: ArrayLike | None = None) -> FloatArray:
    """Mean applied throttle over rotors and steps inside the envelope (GymFC's "mean motor
    output"; the paper's hover throttle is 0.5).

    Args:
        applied: ``(R, T, 4)`` applied throttles in [0, 1].
        alive: optional ``(R, T')`` mask of the states, ``T' >= T``.

    Returns:
        ``(R,)`` throttle.
    """
    a = np.asarray(applied, dtype=np.float64)
    m = _action_mask(a, alive)
    with np.errstate(invalid="ignore"):
        return np.where(m, a.mean(axis=2), 0.0).sum(axis=1) / m.sum(axis=1)
