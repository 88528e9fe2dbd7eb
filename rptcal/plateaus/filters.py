"""Signal helpers of the plateau detectors: resolution, running median and range, spikes, runs.

Shared by both front ends of :mod:`rptcal.plateaus` (the block detector of
:func:`~rptcal.plateaus.find_plateaus` and the setpoint-step detector of
:func:`~rptcal.plateaus.steady_segments`) and by the step methods of :mod:`rptcal.friction` and
:mod:`rptcal.inertia`: the one running median of 5 (Hampel filter), the one resolution estimate,
the one rule for a usable window.
"""

from __future__ import annotations

import numpy as np

__all__ = ["GAP_DEFAULT", "as_samples", "resolution", "running_median5", "running_range", "despike",
           "window_ok", "runs"]

#: Running-median length in blocks (or samples) of the Hampel filter.
_MEDIAN_BLOCKS = 5
#: Default gap threshold in median sample steps (as rptcal.io.logs reports gaps).
GAP_DEFAULT = 5.0

def as_samples(x) -> np.ndarray:
    """``x`` as a float array: float32 and float64 arrays as they are (no copy), else float64.

    Long logs may be read with their float32 channels kept (:func:`rptcal.io.logs.read_log`
    with ``keep_float32``); the detector works on them without a float64 copy.
    """
    a = np.asarray(x)
    return a if a.dtype in (np.float32, np.float64) else a.astype(np.float64)



def _chunk_starts(n: int, chunks: int, length: int) -> np.ndarray:
    """Starts of ``chunks`` evenly spread runs of ``length`` consecutive indices in ``range(n)``."""
    return np.unique(np.linspace(0, max(n - length, 0), chunks).astype(np.int64))


def _consecutive_diffs(x: np.ndarray, most: int) -> np.ndarray:
    """Differences of consecutive samples, at most ``most`` of them, from evenly spread runs
    (contiguous runs read fast; a strided sample would touch every cache line of a long log)."""
    n = x.size
    if n - 1 <= most:
        return np.diff(x)
    length = 1000
    starts = _chunk_starts(n, max(1, most // length), length + 1)
    idx = (starts[:, None] + np.arange(length + 1)[None, :]).ravel()
    return np.diff(x[idx].reshape(starts.size, length + 1), axis=1).ravel()


def _median_dt(t: np.ndarray) -> float:
    """Median sample step [s], from at most 20 000 steps in evenly spread runs."""
    return float(np.median(_consecutive_diffs(t, 20_000)))


def _median(x: np.ndarray, most: int = 20_000) -> float:
    """Median of at most ``most`` evenly strided samples of ``x`` (a robust scale needs no more)."""
    return float(np.median(x[:: max(1, x.size // most)]))


def resolution(x, pairs: int = 10_000) -> float:
    """Per-sample resolution of a signal: the median non-zero step between consecutive samples.

    For a quantised signal (an encoder speed, a torque logged to 0.01 N·m) this is the
    quantum; for a noisy one, about its sample-to-sample noise. Estimated on at most ``pairs``
    pairs of consecutive samples from evenly spread runs.

    Parameters
    ----------
    x : array_like
        The samples [unit].
    pairs : int
        Most pairs of consecutive samples used.

    Returns
    -------
    float
        The resolution (0 for a constant signal) [unit].
    """
    x = as_samples(x)
    if x.size < 2:
        return 0.0
    d = np.abs(_consecutive_diffs(x, pairs).astype(np.float64, copy=False))
    d = d[np.isfinite(d) & (d > 0.0)]
    return float(np.median(d)) if d.size else 0.0


def running_median5(x: np.ndarray) -> np.ndarray:
    """``ndimage.median_filter(x, size=5, mode="nearest")`` of a 1-D array, by min/max.

    For finite values the median of 5 is the median of the middle one and the two middle values
    of the other four, ``max(min(a, b), min(d, e))`` and ``min(max(a, b), max(d, e))``: ten
    vectorised min/max passes instead of a selection per sample. Other input goes to ndimage.
    """
    from scipy import ndimage
    if x.ndim != 1 or x.size == 0 or not np.isfinite(x).all():
        return ndimage.median_filter(x, size=5, mode="nearest")
    n = x.size
    p = np.concatenate((x[:1], x[:1], x, x[-1:], x[-1:]))
    a, b, c, d, e = (p[k:k + n] for k in range(5))
    lo, tmp, hi = np.minimum(a, b), np.minimum(d, e), np.maximum(a, b)  # three work arrays
    np.maximum(lo, tmp, out=lo)            # the larger of the two pair minima
    np.maximum(d, e, out=tmp)
    np.minimum(hi, tmp, out=hi)            # the smaller of the two pair maxima
    np.minimum(lo, hi, out=tmp)            # median of (c, lo, hi) =
    np.maximum(lo, hi, out=lo)             #   max(min(lo, hi), min(max(lo, hi), c))
    np.minimum(lo, c, out=lo)
    return np.maximum(tmp, lo, out=tmp)


def running_range(x: np.ndarray, w: int) -> np.ndarray:
    """Max − min over ``w`` samples around each one, with ndimage's window and ``nearest`` edges.

    Short windows of finite values by ``w − 1`` vectorised max/min passes over shifted views
    (two samples: the absolute difference of neighbours, the same value); otherwise
    ``ndimage.maximum_filter1d − ndimage.minimum_filter1d``.
    """
    from scipy import ndimage
    if w > 9 or x.size == 0 or not np.isfinite(x).all():
        return (ndimage.maximum_filter1d(x, size=w, mode="nearest")
                - ndimage.minimum_filter1d(x, size=w, mode="nearest"))
    n, left = x.size, w // 2  # ndimage centres a window of w on its element w // 2
    if w == 2 and x.dtype.kind == "f":  # the window of x[i] is (x[i-1], x[i]): their distance
        out = np.empty(n, dtype=x.dtype)
        out[0] = 0.0
        np.subtract(x[1:], x[:-1], out=out[1:])
        return np.abs(out, out=out)
    p = np.concatenate((np.full(left, x[0]), x, np.full(w - 1 - left, x[-1])))
    hi, lo = p[:n].copy(), p[:n].copy()
    for k in range(1, w):
        np.maximum(hi, p[k:k + n], out=hi)
        np.minimum(lo, p[k:k + n], out=lo)
    return np.subtract(hi, lo, out=hi)


def _spikes(x: np.ndarray, floor: float, factor: float, valid) -> tuple[np.ndarray, np.ndarray]:
    from scipy import ndimage
    med = (running_median5(x) if _MEDIAN_BLOCKS == 5
           else ndimage.median_filter(x, size=_MEDIAN_BLOCKS, mode="nearest"))
    dev = np.abs(x - med)
    sel = dev if valid is None else dev[valid]
    scale = 1.4826 * _median(sel) if sel.size else 0.0
    return dev > max(factor * scale, floor), med


def window_ok(t, *arrays, gap: float = GAP_DEFAULT, dt: float | None = None) -> bool:
    """Whether a window of a log can be used by a step method: every value finite, no gap.

    The one check of the inertia step methods (:func:`rptcal.friction.step_inertia`,
    :func:`rptcal.inertia.torque_step_inertia`): a window with a missing value or a run of
    missing rows (a time step above ``gap`` × the median one) is left out, not bridged.

    Parameters
    ----------
    t : array_like
        Times of the window [s].
    *arrays : array_like
        Its channels [unit].
    gap : float
        Largest time step, in median (or ``dt``) steps [-].
    dt : float or None
        Nominal time step (default: the window's median step) [s].

    Returns
    -------
    bool
    """
    t = np.asarray(t, dtype=float)
    if t.size < 2 or not all(np.all(np.isfinite(a)) for a in arrays):
        return False
    steps = np.diff(t)
    ref = float(np.median(steps)) if dt is None else float(dt)
    return bool(steps.max() <= gap * ref)


def despike(x, *, floor: float = 0.0, factor: float = 8.0, valid=None) -> np.ndarray:
    """Replace isolated outliers by the running median of 5 samples (a Hampel filter).

    Only samples farther than ``max(factor·scale, floor)`` from the running median are replaced
    (``scale`` = 1.4826·the median absolute departure from it), so a quantised signal keeps its
    values, and with them the telescoping property of its running means, and only real spikes
    are removed.

    Parameters
    ----------
    x : array_like
        Samples, finite [unit].
    floor : float
        Smallest departure that counts as a spike, e.g. a few quanta of a quantised signal
        [unit].
    factor : float
        Departure that counts as a spike, in robust standard deviations [-].
    valid : array_like of bool or None
        Samples that take part in the scale estimate (default all).

    Returns
    -------
    numpy.ndarray
        The samples with spikes replaced (``x`` itself when there are none).
    """
    xb = np.asarray(x, dtype=float)
    if xb.size < _MEDIAN_BLOCKS:
        return xb
    spikes, med = _spikes(xb, floor, factor, valid)
    return np.where(spikes, med, xb) if spikes.any() else xb


#: Quantiles whose spread bounds the robust scale from below, and that spread in σ of a normal
#: distribution: of samples, (q1, q99), so that quantised data with a level as rare as 1 % keeps


def runs(mask) -> tuple[np.ndarray, np.ndarray]:
    """Start and stop (exclusive) indices of the runs of True in a boolean array.

    Parameters
    ----------
    mask : array_like of bool
        The samples (or blocks) that qualify.

    Returns
    -------
    start, stop : numpy.ndarray of int
        ``mask[start[k]:stop[k]]`` is the k-th run of True, in order.
    """
    edges = np.diff(np.concatenate(([0], np.asarray(mask, dtype=bool).view(np.int8), [0])))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
