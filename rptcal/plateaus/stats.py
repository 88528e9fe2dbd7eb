"""Robust statistics of plateaus: outlier-resistant mean and spread per plateau.

The robust centre is the median, the robust scale the larger of 1.4826·MAD and (q99 − q1)/4.653
(both σ for Gaussian noise; the second does not collapse to zero on quantised data with few
distinct levels); values farther than ``reject`` scales from the centre are outliers
(:func:`robust_mean`, :func:`plateau_stats`). The block detector applies the same rule to block
means (:func:`rptcal.plateaus.find_plateaus_with_stats`), with (q90 − q10)/2.563 as the second
scale.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rptcal.plateaus.blocks import Plateau

__all__ = ["PlateauStats", "robust_mean", "plateau_stats"]

#: Values per plateau used to estimate its robust centre and scale (the mean uses all).
_ROBUST_SUBSAMPLE = 256
#: Block means per plateau used to estimate its robust centre and scale.
_ROBUST_BLOCKS = 64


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
