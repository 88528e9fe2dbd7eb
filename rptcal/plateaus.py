"""Plateau (steady segment) detection in rig logs and robust per-plateau statistics.

A *plateau* is a stretch of a log during which one or more signals are held constant: the speed
steps of a friction characterisation (SPEC §3.3, paper §4.1) or the (speed, torque-setpoint) cells
of a DTC map (paper §4.2). :func:`find_plateaus` finds the steady part of each one;
:func:`find_plateaus_with_stats` also gives an outlier-resistant mean and spread of each signal
over them, and :func:`plateau_stats` does so for any other signal.

The detector is vectorised (no Python loop over samples) and works in four steps:

1. *Blocks.* The samples are averaged in blocks of about ``block`` seconds. A block mean of an
   encoder speed telescopes (it is the angle difference over the block divided by its length), so
   the ±1.5 rad/s per-sample quantisation of a 1024-ppr quadrature encoder at 1 ms shrinks by the
   block length; an isolated outlier is diluted by it. Block sums are float64 whether the
   samples are float64 or float32 (a long log read with its float32 channels kept): float32
   samples give the very results of the same values in float64.
2. *Smoothing.* A Hampel filter (running median over 5 blocks) replaces blocks that stand out
   as outliers, then a running mean over ``window`` seconds smooths the noise.
3. *Steadiness.* A block is steady when, for every signal, the range (max − min) of the smoothed
   signal over the ``window`` seconds around it stays below the signal's tolerance. The tolerance
   is either given or estimated from the data: ``tol_factor`` × the robust standard deviation of
   the smoothed signal, estimated as 1.4826·median|x̄(k+w) − 2x̄(k) + x̄(k−w)|/√6 (second
   differences of non-overlapping windows, blind to a steady ramp; the median is dominated by the
   plateaus, which are most of a log),
   and never below twice the signal's resolution (its median non-zero sample-to-sample step, the
   quantum of a quantised signal) divided by the samples in ``window``: the largest range that
   quantisation alone gives a running mean of a constant signal.
   A block that spans a gap in time (a step longer than ``max_gap``) or holds a missing value is
   never steady, so no plateau spans a gap. For the filters a block with a missing value takes
   the mean of the last block before it that has none: a step hidden in missing values still
   shows as a step, and the blocks next to a gap need not be given up as well.
4. *Trimming.* Each run of steady blocks becomes a plateau after dropping ``settle`` seconds at
   its start (the end of the speed controller's transient and of the inertia torque) and
   ``trim`` seconds at its end; runs shorter than ``min_duration`` after trimming are discarded.
   Plateaus therefore start and end on block boundaries.

Statistics (:func:`robust_mean`, :func:`plateau_stats`): the robust centre is the median, the
robust scale the larger of 1.4826·MAD and (q99 − q1)/4.653 (both σ for Gaussian noise; the second
does not collapse to zero on quantised data with few distinct levels); values farther than
``reject`` scales from the centre are outliers. :func:`find_plateaus_with_stats` applies this rule
to the block means of each plateau and leaves out whole blocks (a block holding a torque spike),
which costs a few samples and makes it fast on hour-long logs; there the second scale is
(q90 − q10)/2.563: a plateau has only tens of blocks, and the one with a spike would be their q99.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from rptcal.errors import InputError

__all__ = ["Plateau", "PlateauStats", "find_plateaus", "find_plateaus_with_stats",
           "plateau_stats", "robust_mean", "resolution", "despike", "as_samples", "GAP_DEFAULT",
           "window_ok"]

#: Running-median length in blocks (or samples) of the Hampel filter.
_MEDIAN_BLOCKS = 5
#: Values per plateau used to estimate its robust centre and scale (the mean uses all).
_ROBUST_SUBSAMPLE = 256
#: Block means per plateau used to estimate its robust centre and scale.
_ROBUST_BLOCKS = 64
#: Default gap threshold in median sample steps (as rptcal.io.logs reports gaps).
GAP_DEFAULT = 5.0


@dataclass(frozen=True)
class Plateau:
    """The steady part of one plateau: samples ``start`` to ``stop - 1`` of the log.

    Attributes
    ----------
    start : int
        Index of the first sample.
    stop : int
        One past the index of the last sample.
    t_start : float
        Time of the first sample [s].
    t_stop : float
        Time of the last sample [s].
    """

    start: int
    stop: int
    t_start: float
    t_stop: float

    @property
    def duration(self) -> float:
        """Length of the steady part [s]."""
        return self.t_stop - self.t_start

    @property
    def slice(self) -> slice:
        """The plateau's samples as a slice of the log's arrays."""
        return slice(self.start, self.stop)

    def __len__(self) -> int:
        return self.stop - self.start


@dataclass(frozen=True)
class PlateauStats:
    """Robust statistics of one signal over a list of plateaus (one entry per plateau).

    Attributes
    ----------
    mean : numpy.ndarray
        Mean over the samples kept [signal unit].
    std : numpy.ndarray
        Sample standard deviation of the samples kept (NaN with fewer than 2) [signal unit].
    n : numpy.ndarray
        Number of samples kept.
    n_rejected : numpy.ndarray
        Number of samples rejected as outliers or missing.
    duration : numpy.ndarray
        Length of each plateau [s].
    """

    mean: np.ndarray
    std: np.ndarray
    n: np.ndarray
    n_rejected: np.ndarray
    duration: np.ndarray


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

def as_samples(x) -> np.ndarray:
    """``x`` as a float array: float32 and float64 arrays as they are (no copy), else float64.

    Long logs may be read with their float32 channels kept (:func:`rptcal.io.logs.read_log`
    with ``keep_float32``); the detector works on them without a float64 copy.
    """
    a = np.asarray(x)
    return a if a.dtype in (np.float32, np.float64) else a.astype(np.float64)


def _as_channels(signal, n: int) -> list[np.ndarray]:
    """The signal(s) as a list of float 1-D arrays of length ``n`` (no copy when possible)."""
    if isinstance(signal, np.ndarray) and signal.ndim == 2:
        chans = [signal[:, j] for j in range(signal.shape[1])]
    elif isinstance(signal, np.ndarray) or np.isscalar(signal):
        chans = [signal]
    else:
        chans = list(signal)
    out = []
    for j, c in enumerate(chans):
        a = as_samples(c)
        if a.ndim != 1 or a.size != n:
            raise InputError(f"signal {j}: expected {n} samples like t, got shape {a.shape}")
        out.append(a)
    if not out:
        raise InputError("find_plateaus: no signal given")
    return out


def _per_channel(value, k: int, name: str) -> list:
    if value is None or np.isscalar(value):
        return [value] * k
    vals = list(value)
    if len(vals) != k:
        raise InputError(f"find_plateaus: {name} has {len(vals)} entries for {k} signals")
    return vals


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


def _running_median5(x: np.ndarray) -> np.ndarray:
    """``ndimage.median_filter(x, size=5, mode="nearest")`` of a 1-D array, by min/max.

    For finite values the median of 5 is the median of the middle one and the two middle values
    of the other four, ``max(min(a, b), min(d, e))`` and ``min(max(a, b), max(d, e))``: ten
    vectorised min/max passes instead of a selection per sample. Other input goes to ndimage.
    """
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


def _running_range(x: np.ndarray, w: int) -> np.ndarray:
    """Max − min over ``w`` samples around each one, with ndimage's window and ``nearest`` edges.

    Short windows of finite values by ``w − 1`` vectorised max/min passes over shifted views;
    otherwise ``ndimage.maximum_filter1d − ndimage.minimum_filter1d``.
    """
    if w > 9 or x.size == 0 or not np.isfinite(x).all():
        return (ndimage.maximum_filter1d(x, size=w, mode="nearest")
                - ndimage.minimum_filter1d(x, size=w, mode="nearest"))
    n, left = x.size, w // 2  # ndimage centres a window of w on its element w // 2
    p = np.concatenate((np.full(left, x[0]), x, np.full(w - 1 - left, x[-1])))
    hi, lo = p[:n].copy(), p[:n].copy()
    for k in range(1, w):
        np.maximum(hi, p[k:k + n], out=hi)
        np.minimum(lo, p[k:k + n], out=lo)
    return np.subtract(hi, lo, out=hi)


def _spikes(x: np.ndarray, floor: float, factor: float, valid) -> tuple[np.ndarray, np.ndarray]:
    med = (_running_median5(x) if _MEDIAN_BLOCKS == 5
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
#: it; of block means, (q10, q90), since a plateau has only tens of blocks and one block with a
#: spike would be its q99 (block means of quantised data take many levels).
_SPREAD_SAMPLES = (0.01, 0.99, 4.653)
_SPREAD_BLOCKS = (0.10, 0.90, 2.563)


def _centre_and_threshold(y: np.ndarray, starts: np.ndarray, stops: np.ndarray, reject: float,
                          floor: float, most: int = _ROBUST_SUBSAMPLE,
                          spread: tuple[float, float, float] = _SPREAD_SAMPLES
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Robust centre and rejection threshold of each slice ``y[start:stop]`` (vectorised).

    Estimated on ``most`` evenly spread values per slice (repeated for short slices), with one
    percentile call over all slices. The scale is the larger of 1.4826·MAD and the spread of
    the quantiles ``spread[:2]`` divided by ``spread[2]``.
    """
    lo_q, hi_q, sigmas = spread
    lens = stops - starts
    k = np.arange(most)
    idx = starts[:, None] + (k[None, :] * lens[:, None]) // most
    sub = y[idx]
    if np.isnan(sub).any():
        q_lo, centre, q_hi = np.nanpercentile(sub, [100.0 * lo_q, 50.0, 100.0 * hi_q], axis=1)
        mad = np.nanpercentile(np.abs(sub - centre[:, None]), 50.0, axis=1)
    else:  # order statistics of the sorted rows (linear interpolation, as np.percentile)
        sub.sort(axis=1)
        q_lo, centre, q_hi = (_sorted_quantile(sub, q) for q in (lo_q, 0.5, hi_q))
        dev = np.abs(sub - centre[:, None])
        dev.sort(axis=1)
        mad = _sorted_quantile(dev, 0.5)
    scale = np.maximum(1.4826 * mad, (q_hi - q_lo) / sigmas)
    thr = np.maximum(reject * scale, floor)
    return centre, thr


def _sorted_quantile(rows: np.ndarray, q: float) -> np.ndarray:
    """Quantile ``q`` of each sorted row (linear interpolation between order statistics)."""
    pos = q * (rows.shape[1] - 1)
    lo = int(np.floor(pos))
    hi = min(lo + 1, rows.shape[1] - 1)
    frac = pos - lo
    return rows[:, lo] + frac * (rows[:, hi] - rows[:, lo])


def _kept_stats(seg: np.ndarray, centre: float, thr: float) -> tuple[float, float, int]:
    """Mean, sample std and count of the samples of ``seg`` within ``thr`` of ``centre``."""
    dev = seg - centre
    keep = np.abs(dev) <= thr  # NaN compares False
    n_kept = int(np.count_nonzero(keep))
    if n_kept == 0:
        return float("nan"), float("nan"), 0
    if n_kept != seg.size:
        dev = dev[keep]
    s1 = float(dev.sum())
    mean_dev = s1 / n_kept
    if n_kept < 2:
        return centre + mean_dev, float("nan"), n_kept
    var = max(float(dev @ dev) - s1 * mean_dev, 0.0) / (n_kept - 1)
    return centre + mean_dev, var ** 0.5, n_kept


# --------------------------------------------------------------------------------------------
# detection
# --------------------------------------------------------------------------------------------

#: Samples per chunk when block sums are taken: a chunk of float64 stays in the L2 cache.
_SUM_CHUNK = 1 << 16


def _block_sums(x: np.ndarray, b: int, nb: int, squares: bool
                ) -> tuple[np.ndarray, np.ndarray | None]:
    """Means of the ``nb`` blocks of ``b`` samples of ``x`` and, if asked, their sums of squares.

    In float64 whatever the samples' float type, chunk by chunk: a float32 chunk is copied
    (exactly) into a float64 buffer that stays in the cache, so float32 samples give the very
    same sums as the same values in float64, and both sums take one pass over the samples.

    Returns
    -------
    mean : numpy.ndarray
        Block means, shape ``(nb,)`` (NaN where a block holds a NaN) [unit].
    sumsq : numpy.ndarray or None
        Block sums of squares, or ``None`` when not asked for [unit²].
    """
    avg = np.full(b, 1.0 / b)
    mean = np.empty(nb)
    sumsq = np.empty(nb) if squares else None
    xr = x[: nb * b].reshape(nb, b)
    rows = max(1, _SUM_CHUNK // b)
    buf = None if x.dtype == np.float64 else np.empty((min(rows, nb), b))
    for a in range(0, nb, rows):
        z = min(a + rows, nb)
        if buf is None:
            chunk = xr[a:z]
        else:
            chunk = buf[: z - a]
            np.copyto(chunk, xr[a:z])
        np.matmul(chunk, avg, out=mean[a:z])  # a matrix-vector product is fast
        if sumsq is not None:
            np.einsum("ij,ij->i", chunk, chunk, out=sumsq[a:z])
    return mean, sumsq


def _fill_nearest(x: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """``x`` with every value where ``ok`` is false replaced by the last one before it where
    ``ok`` is true (the first such value for a leading stretch); all NaN if none is."""
    if not ok.any():
        return np.full_like(x, np.nan)
    last = np.maximum.accumulate(np.where(ok, np.arange(x.size), -1))
    last[last < 0] = int(np.argmax(ok))
    return x[last]


@dataclass
class _Detection:
    b: int                       # samples per block
    plateaus: list[Plateau]
    block_start: np.ndarray      # first block of each plateau
    block_stop: np.ndarray       # one past its last block
    means: list[np.ndarray]      # raw block means per channel (NaN where a block has a NaN)
    sumsq: list[np.ndarray | None]  # block sums of squares per channel (where asked for)
    t_start: np.ndarray          # time of each plateau's first sample
    t_stop: np.ndarray           # time of its last sample


def _detect(t, signal, *, tol, min_tol, tol_factor, window, block, min_duration, settle, trim,
            max_gap, squares=False) -> _Detection | None:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise InputError(f"find_plateaus: t must be 1-D, got shape {t.shape}")
    n = t.size
    chans = _as_channels(signal, n)
    k = len(chans)
    tols = _per_channel(tol, k, "tol")
    floors = _per_channel(min_tol, k, "min_tol")
    want_sq = _per_channel(squares, k, "std")
    if n < 4:
        return None
    dt_med = _median_dt(t)
    if not np.isfinite(dt_med) or dt_med <= 0.0:
        raise InputError("find_plateaus: time not increasing")
    gap = GAP_DEFAULT * dt_med if max_gap is None else float(max_gap)
    b = max(1, int(round(block / dt_med)))
    nb = n // b
    if nb < 3:
        return None
    w = max(1, int(round(window / (b * dt_med))))

    # A block whose span (to the first sample of the next block) exceeds its nominal length by
    # more than a gap can never be steady; nor can one whose time does not increase.
    first = t[: nb * b: b].copy()  # one strided pass over a long t
    span = np.empty(nb)
    np.subtract(first[1:], first[:-1], out=span[:-1])
    span[-1] = t[min(nb * b, n - 1)] - first[-1]
    del first
    if not span[:-1].min() > 0.0:
        i = int(np.flatnonzero(~(span[:-1] > 0.0))[0]) * b
        raise InputError(f"find_plateaus: near row {i + 1}: time not increasing")
    valid = span <= b * dt_med + max(gap - dt_med, 0.0)
    del span

    steady = np.ones(nb, dtype=bool)
    means, sums_sq = [], []
    smoothed = []
    for x in chans:
        res = resolution(x)
        xb, x2 = _block_sums(x, b, nb, bool(want_sq[len(means)]))
        means.append(xb)
        sums_sq.append(x2)
        finite = np.isfinite(xb)
        if not finite.all():
            valid &= finite
            xb = _fill_nearest(xb, finite)
        xb = despike(xb, floor=2.0 * res / b, valid=valid)
        smoothed.append((res, ndimage.uniform_filter1d(xb, size=w, mode="nearest")))
    # the windows on which the noise is estimated: second differences of non-overlapping
    # windows, blind to a constant slope, so a ramp does not pass for noise (for noise their
    # variance is 6·σ̄²), on at most 20 000 evenly strided valid ones. A window in which a
    # channel is exactly constant (a standstill's zero counts, the drive off) is left out for
    # every channel — its noise is not the plateaus' — unless that leaves fewer than half (a
    # noise-free setpoint channel).
    pos = np.flatnonzero(valid[2 * w:] & valid[w:-w] & valid[: -2 * w]) if nb > 2 * w else \
        np.empty(0, dtype=np.int64)
    pos = pos[:: max(1, pos.size // 20_000)]
    diffs = [np.abs(xs[pos + 2 * w] - 2.0 * xs[pos + w] + xs[pos]) for _, xs in smoothed]
    moving = np.logical_and.reduce([d > 0.0 for d in diffs]) if diffs else np.empty(0, bool)
    use = moving if 2 * int(np.count_nonzero(moving)) > pos.size else slice(None)
    for (res, xs), d, tol_c, floor_c in zip(smoothed, diffs, tols, floors, strict=True):
        rng = _running_range(xs, w)
        if tol_c is None and nb > 2 * w:
            d = d[use]
            sigma = 1.4826 * float(np.median(d)) / np.sqrt(6.0) if d.size else 0.0
            tol_c = max(float(floor_c or 0.0), tol_factor * sigma, 2.0 * res / (b * w))
        elif tol_c is None:
            tol_c = max(float(floor_c or 0.0), 2.0 * res / (b * w))
        steady &= rng <= float(tol_c)

    steady &= valid

    edges = np.diff(np.concatenate(([0], steady.view(np.int8), [0])))
    run_start = np.flatnonzero(edges == 1)
    run_stop = np.flatnonzero(edges == -1)
    # Trim in whole blocks: settle at the start, trim at the end.
    block_dt = b * dt_med
    b0 = run_start + int(np.ceil(settle / block_dt - 1e-9))
    b1 = run_stop - int(np.ceil(trim / block_dt - 1e-9))
    keep = b1 > b0
    b0, b1 = b0[keep], b1[keep]
    s0, s1 = b0 * b, b1 * b
    ta, tz = t[s0], t[s1 - 1]
    long_enough = (tz - ta) >= min_duration
    b0, b1, s0, s1 = b0[long_enough], b1[long_enough], s0[long_enough], s1[long_enough]
    ta, tz = ta[long_enough], tz[long_enough]
    plateaus = list(map(Plateau, s0.tolist(), s1.tolist(), ta.tolist(), tz.tolist()))
    return _Detection(b=b, plateaus=plateaus, block_start=b0, block_stop=b1, means=means,
                      sumsq=sums_sq, t_start=ta, t_stop=tz)


_DETECT_DOC_PARAMS = """
    t : array_like
        Sample times, strictly increasing (shape ``(n,)``) [s].
    signal : array_like or sequence of array_like
        The signal(s) that must all be constant on a plateau: one array of shape ``(n,)``, an
        array of shape ``(n, k)`` or a sequence of ``k`` arrays of shape ``(n,)``, e.g.
        ``omega`` for a speed staircase or ``(omega, tau_set)`` for a DTC map [signal units].
        Missing values (NaN) are allowed; no plateau contains the block around them.
    tol : float or sequence of float or None
        Largest range (max − min) of the smoothed signal over ``window`` seconds that still counts
        as steady, one per signal; ``None`` estimates it from the data (see the module notes)
        [signal units].
    min_tol : float or sequence of float
        Lower bound of an estimated tolerance (e.g. the resolution that matters) [signal units].
    tol_factor : float
        Estimated tolerance in robust standard deviations of the smoothed signal [-].
    window : float
        Smoothing length, and the length over which the range is taken [s].
    block : float
        Length of the averaging blocks [s]; the detector's time resolution.
    min_duration : float
        Shortest steady part kept (after trimming) [s].
    settle : float
        Time dropped at the start of each steady run (rounded up to whole blocks) [s].
    trim : float
        Time dropped at the end of each steady run (rounded up to whole blocks) [s].
    max_gap : float or None
        A sample step longer than this is a gap that splits plateaus; default 5 × the median step [s].
"""


def find_plateaus(t, signal, *, tol=None, min_tol=0.0, tol_factor: float = 8.0,
                  window: float = 0.1, block: float = 0.02, min_duration: float = 1.0,
                  settle: float = 0.5, trim: float = 0.1, max_gap: float | None = None
                  ) -> list[Plateau]:
    """Find the steady part of every plateau of one or several signals.

    Parameters
    ----------
    {params}
    Returns
    -------
    list of Plateau
        In time order, non-overlapping, each within one gap-free stretch of the log.

    Raises
    ------
    InputError
        ``t`` and the signals differ in length, or ``t`` is not increasing.

    Examples
    --------
    >>> t = np.arange(0.0, 20.0, 1e-3)
    >>> omega = 5.24 * np.floor(t / 5.0)              # four 5-s steps
    >>> [round(p.t_start, 2) for p in find_plateaus(t, omega, min_tol=0.01)]
    [0.5, 5.58, 10.58, 15.58]
    """
    det = _detect(t, signal, tol=tol, min_tol=min_tol, tol_factor=tol_factor, window=window,
                  block=block, min_duration=min_duration, settle=settle, trim=trim,
                  max_gap=max_gap)
    return [] if det is None else det.plateaus


find_plateaus.__doc__ = find_plateaus.__doc__.replace("    {params}\n",
                                                      _DETECT_DOC_PARAMS.lstrip("\n"))


def find_plateaus_with_stats(t, signal, *, tol=None, min_tol=0.0, tol_factor: float = 8.0,
                             window: float = 0.1, block: float = 0.02, min_duration: float = 1.0,
                             settle: float = 0.5, trim: float = 0.1, max_gap: float | None = None,
                             reject: float = 6.0, std=True
                             ) -> tuple[list[Plateau], list[PlateauStats]]:
    """:func:`find_plateaus`, plus each signal's robust mean and spread over every plateau.

    The statistics come from the detector's block means and block sums of squares: the robust
    rule of :func:`robust_mean` is applied to the block means of each plateau (on 64 evenly
    spread ones), the blocks beyond the threshold (holding an outlier or a missing value) are left
    out, and mean and sample standard deviation are those of all samples of the blocks kept.

    Parameters
    ----------
    {params}    reject : float
        Rejection threshold in robust standard deviations of the block means [-].
    std : bool or sequence of bool
        Compute the standard deviation (block sums of squares, taken in the same pass over the
        samples as the means), per signal; where not, ``std`` is NaN.

    Returns
    -------
    plateaus : list of Plateau
        As :func:`find_plateaus`.
    stats : list of PlateauStats
        One per signal, in the order given.
    """
    det = _detect(t, signal, tol=tol, min_tol=min_tol, tol_factor=tol_factor, window=window,
                  block=block, min_duration=min_duration, settle=settle, trim=trim,
                  max_gap=max_gap, squares=std)
    if det is None or not det.plateaus:
        chans = len(_as_channels(signal, np.asarray(t).size))
        empty = PlateauStats(np.empty(0), np.empty(0), np.empty(0, dtype=np.int64),
                             np.empty(0, dtype=np.int64), np.empty(0))
        return [], [empty] * chans
    b = det.b
    b0, b1 = det.block_start, det.block_stop
    nblk = b1 - b0
    duration = det.t_stop - det.t_start
    # Block indices of all plateaus, concatenated, and the group boundaries for reduceat.
    offsets = np.concatenate(([0], np.cumsum(nblk)))
    idx = np.repeat(b0 - offsets[:-1], nblk) + np.arange(offsets[-1])
    stats = []
    for xb, x2 in zip(det.means, det.sumsq, strict=True):
        centre, thr = _centre_and_threshold(xb, b0, b1, reject, 0.0, most=_ROBUST_BLOCKS,
                                            spread=_SPREAD_BLOCKS)
        v = xb[idx]
        c_rep = np.repeat(centre, nblk)
        dev = v - c_rep
        keep = np.abs(dev) <= np.repeat(thr, nblk)  # NaN compares False
        kept = np.add.reduceat(keep.astype(np.int64), offsets[:-1])
        s1 = np.add.reduceat(np.where(keep, dev, 0.0), offsets[:-1]) * b
        n = kept * b
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            mean_dev = s1 / n
            mean = np.where(n > 0, centre + mean_dev, np.nan)
            if x2 is None:
                sd = np.full(mean.shape, np.nan)
            else:
                # Σ(x − c)² of the kept samples = Σx² − 2cΣx + n·c², block by block (all
                # float64: float32 samples are summed in float64, see _block_sums)
                sq = x2[idx]
                s2 = np.add.reduceat(np.where(keep, sq - 2.0 * c_rep * v * b + b * c_rep * c_rep,
                                              0.0), offsets[:-1])
                var = np.maximum(s2 - s1 * mean_dev, 0.0) / (n - 1)
                sd = np.where(n > 1, np.sqrt(var), np.nan)
        stats.append(PlateauStats(mean=mean, std=sd, n=n, n_rejected=nblk * b - n,
                                  duration=duration))
    return det.plateaus, stats


find_plateaus_with_stats.__doc__ = find_plateaus_with_stats.__doc__.replace(
    "    {params}", _DETECT_DOC_PARAMS.lstrip("\n"))


# --------------------------------------------------------------------------------------------
# statistics of any signal
# --------------------------------------------------------------------------------------------

def robust_mean(y, *, reject: float = 6.0, floor: float = 0.0) -> tuple[float, float, int, int]:
    """Mean and standard deviation of samples after rejecting outliers and missing values.

    The centre is the median and the scale the larger of 1.4826·MAD and (q99 − q1)/4.653, both
    estimated on 256 evenly spread samples (module notes). Samples farther than
    ``max(reject·scale, floor)`` from the centre are rejected.

    Parameters
    ----------
    y : array_like
        Samples [unit].
    reject : float
        Rejection threshold in robust standard deviations [-].
    floor : float
        Smallest rejection threshold [unit].

    Returns
    -------
    tuple
        ``(mean, std, n_kept, n_rejected)``; std is the sample standard deviation (ddof 1),
        NaN with fewer than 2 samples kept.

    Examples
    --------
    >>> y = np.r_[np.full(99, 2.0), 50.0]            # one outlier
    >>> robust_mean(y)[0], robust_mean(y)[3]
    (2.0, 1)
    """
    y = np.asarray(y, dtype=float).ravel()
    finite = np.isfinite(y)
    if not finite.any():
        return float("nan"), float("nan"), 0, int(y.size)
    fin = y if finite.all() else y[finite]
    centre, thr = _centre_and_threshold(fin, np.array([0]), np.array([fin.size]), reject, floor)
    mean, std, n_kept = _kept_stats(y, float(centre[0]), float(thr[0]))
    return mean, std, n_kept, int(y.size - n_kept)


def plateau_stats(y, plateaus: Sequence[Plateau], *, reject: float = 6.0, floor: float = 0.0
                  ) -> PlateauStats:
    """Outlier-resistant mean and spread of a signal over each plateau (sample by sample).

    See :func:`robust_mean` for the rejection rule; the robust centres and scales of all
    plateaus are estimated in one vectorised call.

    Parameters
    ----------
    y : array_like
        The signal, same samples as the ``t`` given to :func:`find_plateaus` [unit].
    plateaus : sequence of Plateau
        From :func:`find_plateaus`.
    reject : float
        Rejection threshold in robust standard deviations [-].
    floor : float
        Smallest rejection threshold [unit].

    Returns
    -------
    PlateauStats
        One entry per plateau.
    """
    y = np.asarray(y, dtype=float)
    m = len(plateaus)
    mean = np.full(m, np.nan)
    std = np.full(m, np.nan)
    n = np.zeros(m, dtype=np.int64)
    starts = np.fromiter((p.start for p in plateaus), dtype=np.int64, count=m)
    stops = np.fromiter((p.stop for p in plateaus), dtype=np.int64, count=m)
    duration = np.array([p.duration for p in plateaus], dtype=float)
    if m:
        centre, thr = _centre_and_threshold(y, starts, stops, reject, floor)
        for i, (a, z, c, h) in enumerate(zip(starts.tolist(), stops.tolist(), centre.tolist(),
                                             thr.tolist(), strict=True)):
            if np.isfinite(c):
                mean[i], std[i], n[i] = _kept_stats(y[a:z], c, h)
    return PlateauStats(mean=mean, std=std, n=n, n_rejected=(stops - starts) - n,
                        duration=duration)
