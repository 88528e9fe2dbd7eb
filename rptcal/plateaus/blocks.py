"""The block detector: plateaus of signals held constant (friction staircases, SPEC §3.3).

:func:`find_plateaus` finds the steady part of each plateau of one or several signals;
:func:`find_plateaus_with_stats` also gives an outlier-resistant mean and spread of each signal
over them (the rule of :mod:`rptcal.plateaus.stats` applied to block means).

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

:func:`find_plateaus_with_stats` applies the rule of :func:`rptcal.plateaus.robust_mean` to the
block means of each plateau and leaves out whole blocks (a block holding a torque spike), which
costs a few samples and makes it fast on hour-long logs; there the second scale is
(q90 − q10)/2.563: a plateau has only tens of blocks, and the one with a spike would be their q99.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rptcal.errors import InputError
from rptcal.plateaus.filters import (
    GAP_DEFAULT,
    _median_dt,
    as_samples,
    despike,
    resolution,
    running_range,
    runs,
)
from rptcal.plateaus.stats import _ROBUST_BLOCKS, _SPREAD_BLOCKS, PlateauStats, _centre_and_threshold

__all__ = ["Plateau", "find_plateaus", "find_plateaus_with_stats"]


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


def _plateau_list(start: np.ndarray, stop: np.ndarray, t_start: np.ndarray, t_stop: np.ndarray
                  ) -> list[Plateau]:
    """The :class:`Plateau` of each entry (the frozen dataclass's fields set directly: a long
    log has thousands of plateaus, and its ``__init__`` costs twice as much)."""
    new = object.__new__
    out = []
    for fields in zip(start.tolist(), stop.tolist(), t_start.tolist(), t_stop.tolist(),
                      strict=True):
        p = new(Plateau)
        p.__dict__.update(zip(_PLATEAU_FIELDS, fields, strict=True))
        out.append(p)
    return out


_PLATEAU_FIELDS = ("start", "stop", "t_start", "t_stop")


@dataclass
class _Detection:
    b: int                       # samples per block
    start: np.ndarray            # first sample of each plateau
    stop: np.ndarray             # one past its last sample
    block_start: np.ndarray      # first block of each plateau
    block_stop: np.ndarray       # one past its last block
    means: list[np.ndarray]      # raw block means per channel (NaN where a block has a NaN)
    sumsq: list[np.ndarray | None]  # block sums of squares per channel (where asked for)
    t_start: np.ndarray          # time of each plateau's first sample
    t_stop: np.ndarray           # time of its last sample

    def __len__(self) -> int:
        return int(self.start.size)

    @property
    def plateaus(self) -> list[Plateau]:
        """The plateaus as :class:`Plateau` objects (made on each call)."""
        return _plateau_list(self.start, self.stop, self.t_start, self.t_stop)


def _detect(t, signal, *, tol, min_tol, tol_factor, window, block, min_duration, settle, trim,
            max_gap, squares=False) -> _Detection | None:
    from scipy import ndimage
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
        rng = running_range(xs, w)
        if tol_c is None and nb > 2 * w:
            d = d[use]
            sigma = 1.4826 * float(np.median(d)) / np.sqrt(6.0) if d.size else 0.0
            tol_c = max(float(floor_c or 0.0), tol_factor * sigma, 2.0 * res / (b * w))
        elif tol_c is None:
            tol_c = max(float(floor_c or 0.0), 2.0 * res / (b * w))
        steady &= rng <= float(tol_c)

    steady &= valid

    run_start, run_stop = runs(steady)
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
    return _Detection(b=b, start=s0, stop=s1, block_start=b0, block_stop=b1, means=means,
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
    return [] if det is None or not len(det) else det.plateaus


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
    det, stats = _detect_with_stats(t, signal, tol=tol, min_tol=min_tol, tol_factor=tol_factor,
                                    window=window, block=block, min_duration=min_duration,
                                    settle=settle, trim=trim, max_gap=max_gap, reject=reject,
                                    std=std)
    return ([] if det is None else det.plateaus), stats


def _detect_with_stats(t, signal, *, tol, min_tol, tol_factor, window, block, min_duration,
                       settle, trim, max_gap, reject, std
                       ) -> tuple[_Detection | None, list[PlateauStats]]:
    """:func:`find_plateaus_with_stats` with the detection itself (None when no plateau), whose
    arrays give the plateaus' samples and times without a :class:`Plateau` per plateau."""
    det = _detect(t, signal, tol=tol, min_tol=min_tol, tol_factor=tol_factor, window=window,
                  block=block, min_duration=min_duration, settle=settle, trim=trim,
                  max_gap=max_gap, squares=std)
    if det is None or not len(det):
        chans = len(_as_channels(signal, np.asarray(t).size))
        empty = PlateauStats(np.empty(0), np.empty(0), np.empty(0, dtype=np.int64),
                             np.empty(0, dtype=np.int64), np.empty(0))
        return None, [empty] * chans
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
    return det, stats


find_plateaus_with_stats.__doc__ = find_plateaus_with_stats.__doc__.replace(
    "    {params}", _DETECT_DOC_PARAMS.lstrip("\n"))

