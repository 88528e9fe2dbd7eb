"""Speed and torque signals of coast-downs: smoothing, noise level, deceleration ratio."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rptcal.plateaus import despike, resolution, running_median5

__all__ = ["FrictionModel", "smooth_speed"]

FrictionModel = Callable[[object], object]


def _window_samples(t: np.ndarray, window: float) -> int:
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    return max(1, int(round(window / dt)))


def smooth_speed(t, omega, window: float = 0.05) -> np.ndarray:
    """Despiked and smoothed speed: Hampel filter against spikes, then a running mean.

    The Hampel filter (:func:`rptcal.plateaus.despike`, at least 3 encoder quanta) leaves the
    quantised samples as they are, so the running mean keeps the telescoping property of an
    encoder speed (its quantisation error falls with the window length) also at low speed, where
    a plain running median would round the sparse counts down.

    Parameters
    ----------
    t : array_like
        Sample times [s].
    omega : array_like
        Speed, e.g. a quantised encoder speed [rad/s]; NaN values are filled from neighbours.
    window : float
        Length of the running mean [s].

    Returns
    -------
    numpy.ndarray
        Smoothed speed [rad/s].
    """
    t = np.asarray(t, dtype=float)
    w = np.asarray(omega, dtype=float)
    bad = ~np.isfinite(w)
    if bad.any():
        if bad.all():
            return np.full_like(w, np.nan)
        idx = np.flatnonzero(~bad)
        w = np.interp(np.arange(w.size), idx, w[idx])
    w = despike(w, floor=3.0 * resolution(w))
    from scipy import ndimage

    return ndimage.uniform_filter1d(w, size=_window_samples(t, window), mode="nearest")


def _smooth_abs(t: np.ndarray, x: np.ndarray, window: float) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    bad = ~np.isfinite(x)
    if bad.any():
        x = np.where(bad, 0.0, x)
    if x.size >= 5:
        x = running_median5(x)
    from scipy import ndimage

    return np.abs(ndimage.uniform_filter1d(x, size=_window_samples(t, window), mode="nearest"))


def _noise_std(x: np.ndarray) -> float:
    """Robust white-noise std of samples, from their consecutive differences (trend-proof)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size < 4:
        return 0.0
    d = np.diff(x)
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / np.sqrt(2.0))


def _deceleration_ratio(t: np.ndarray, ws: np.ndarray, friction: FrictionModel,
                        span: float) -> np.ndarray:
    """``−(dω/dt)/τ_f(ω)`` by central differences of the smoothed speed over ``span``: equal to
    ``1/J`` wherever the drivetrain decelerates freely [1/(kg·m²)]."""
    m = max(1, _window_samples(t, span) // 2)
    r = np.full(ws.size, np.nan)
    if ws.size <= 2 * m:
        return r
    a = (ws[2 * m:] - ws[:-2 * m]) / (t[2 * m:] - t[:-2 * m])
    tf = np.asarray(friction(ws[m:-m]), dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r[m:-m] = np.where(tf > 0.0, -a / tf, np.nan)
    return r
