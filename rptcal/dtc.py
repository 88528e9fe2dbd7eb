"""Direct torque control (DTC) calibration: the drive's torque error map and its inverse.

The ABB drives of the emulator convert a torque setpoint τ̂ into switching states with DTC, whose
torque estimator is imperfect: the shaft torque read by the torque sensor is
``τ = τ̂ + ε(τ̂, ω)`` with an error ε that depends on the setpoint and the speed (paper §4.2,
Fig. 8). A DTC-map test holds a grid of speeds with the AF-PMSM and sends a staircase of setpoints
at each; this module

1. finds the steady segments of such a log (one setpoint at one held speed, the drive's transient
   after each step dropped) and takes robust means of (ω, τ̂, τ) per segment
   (:func:`steady_segments`);
2. clusters the segment means onto the grid of held speeds and the grid of setpoints and forms the
   measured error map ε = τ − τ̂ (:func:`build_error_map`);
3. inverts the response per speed into a calibration table that maps the desired torque and ω to
   the setpoint τ̂* the drive must receive (:func:`invert_error_map`), for the desired torque being
   the shaft (sensor) torque τ or the air-gap torque τ + τ_f,IM(ω) (SPEC §4.3);
4. estimates the calibrated error by cross-validation, leaving one setpoint out
   (:func:`fit_dtc` does 2–4).

The runtime objects :class:`DTCCalibration` (desired torque, ω → τ̂*) and :class:`DTCErrorMap`
(τ̂, ω → ε, the drive's response for the emulator's plant model) are 2-D tables with linear
inter- AND extrapolation in both axes and a scalar ``__call__`` fast enough for a 1 ms loop.

Signs follow SPEC §1: τ̂ and τ are positive when they drive the runner; ω > 0 in the runner's own
direction. A segment *motors* when τ̂·ω ≥ 0 and *generates* otherwise.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.ndimage import median_filter

from rptcal.conventions import REFERENCES
from rptcal.errors import InputError
from rptcal.io.hdf5tree import Node

__all__ = [
    "DEFAULT_SETTLE",
    "DEFAULT_OMEGA_TOL",
    "DEFAULT_TAU_TOL",
    "REFERENCES",
    "SteadySegments",
    "MeasuredErrorMap",
    "DTCFit",
    "DTCCalibration",
    "DTCErrorMap",
    "interp_linear",
    "cluster_values",
    "torque_error",
    "steady_segments",
    "concat_segments",
    "build_error_map",
    "invert_error_map",
    "fit_dtc",
    "DriveLag",
    "identify_drive_lag",
]

#: Time dropped after every setpoint step and every arrival at a speed hold [s].
DEFAULT_SETTLE = 0.5
#: Segment speeds closer than this belong to the same speed hold [rad/s].
DEFAULT_OMEGA_TOL = 2.0
#: Segment setpoints closer than this belong to the same grid setpoint [N·m].
DEFAULT_TAU_TOL = 0.5

_OUTLIER_K = 5.0          # robust-sigma multiple beyond which a sample is an outlier
_MAD_TO_SIGMA = 1.4826    # σ = 1.4826·MAD for a normal distribution
_GAP_FACTOR = 10.0        # a time step longer than this many median steps splits a segment
_SPIKE_FILTER = 5         # samples of the median filter that removes encoder spikes
_MAX_TARGETS = 4001       # cap on the length of the tau_target grid


# --- small numerical helpers

def interp_linear(x, xp, fp) -> np.ndarray:
    """Piecewise-linear interpolation with linear extrapolation beyond both ends.

    Parameters
    ----------
    x : array_like
        Where to evaluate [unit of ``xp``].
    xp : array_like
        Breakpoints, strictly increasing, at least two [any].
    fp : array_like
        Values at the breakpoints [any].

    Returns
    -------
    numpy.ndarray
        The values at ``x``; beyond the ends the first / last segment is extended.
    """
    x = np.asarray(x, dtype=float)
    xp = np.asarray(xp, dtype=float)
    fp = np.asarray(fp, dtype=float)
    if xp.size < 2:
        raise ValueError("interp_linear needs at least two breakpoints")
    i = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, xp.size - 2)
    frac = (x - xp[i]) / (xp[i + 1] - xp[i])
    return fp[i] + (fp[i + 1] - fp[i]) * frac


def cluster_values(values, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Group 1-D values into clusters separated by gaps larger than ``tol``.

    Parameters
    ----------
    values : array_like
        The values (finite) [any].
    tol : float
        Sorted neighbours closer than or equal to this belong to the same cluster [unit of values].

    Returns
    -------
    labels : numpy.ndarray of int
        Cluster index of each value; clusters are numbered in increasing order of value.
    centers : numpy.ndarray
        Mean of each cluster, strictly increasing.
    """
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0)
    order = np.argsort(v, kind="stable")
    sv = v[order]
    lab_sorted = np.cumsum(np.concatenate(([True], np.diff(sv) > tol))) - 1
    labels = np.empty(v.size, dtype=int)
    labels[order] = lab_sorted
    centers = np.bincount(lab_sorted, sv) / np.bincount(lab_sorted)
    return labels, centers


def torque_error(tau, tau_set) -> np.ndarray:
    """The drive's torque error ε = τ − τ̂ (paper Fig. 8).

    Parameters
    ----------
    tau : array_like
        Measured (sensor) torque [N·m].
    tau_set : array_like
        Torque setpoint sent to the drive [N·m].

    Returns
    -------
    numpy.ndarray
        ε [N·m].
    """
    return np.asarray(tau, dtype=float) - np.asarray(tau_set, dtype=float)


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) indices of the runs of True in a boolean array."""
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def _resolution(x: np.ndarray) -> float:
    """Typical sample-to-sample step of a signal: the median of its non-zero |Δx|.

    For a quantised signal (encoder speed) this is the quantisation step, for a noisy one about
    the noise's standard deviation; it is the floor of the robust scale in outlier rejection, so
    that a quantised segment whose MAD is zero does not lose its neighbouring levels.
    """
    d = np.abs(np.diff(x[np.isfinite(x)]))
    d = d[d > 0]
    return float(np.median(d)) if d.size else 1e-12


# --- 1. steady segments of a log

@dataclass
class SteadySegments:
    """Robust means of the steady segments of DTC-map logs (one row per segment).

    Attributes
    ----------
    omega, omega_std : numpy.ndarray
        Mean speed and the standard deviation of its samples [rad/s].
    tau_set : numpy.ndarray
        Setpoint [N·m].
    tau, tau_std : numpy.ndarray
        Mean sensor torque and the standard deviation of its samples [N·m].
    n : numpy.ndarray of int
        Samples averaged.
    t_start, t_end : numpy.ndarray
        Time span of the averaged samples [s].
    row_start, row_end : numpy.ndarray of int
        The same span as 1-based data rows of the log.
    source : numpy.ndarray of int
        Index of the log each segment comes from (into ``sources``).
    sources : list of str
        The logs.
    dropped : dict of str to int
        What was dropped and how much (samples or segments, see the keys).
    """

    omega: np.ndarray
    omega_std: np.ndarray
    tau_set: np.ndarray
    tau: np.ndarray
    tau_std: np.ndarray
    n: np.ndarray
    t_start: np.ndarray
    t_end: np.ndarray
    row_start: np.ndarray
    row_end: np.ndarray
    source: np.ndarray
    sources: list[str] = field(default_factory=list)
    dropped: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.omega.size)

    @property
    def error(self) -> np.ndarray:
        """ε = τ − τ̂ per segment [N·m]."""
        return torque_error(self.tau, self.tau_set)

    def take(self, mask) -> SteadySegments:
        """The segments selected by a boolean mask or an index array."""
        sel = np.asarray(mask)
        return SteadySegments(
            **{k: getattr(self, k)[sel] for k in _SEGMENT_ARRAYS},
            sources=list(self.sources), dropped=dict(self.dropped))

    def dropped_text(self) -> str:
        """The ``dropped`` counts as one human-readable phrase."""
        return _dropped_text(self.dropped)


_SEGMENT_ARRAYS = ("omega", "omega_std", "tau_set", "tau", "tau_std", "n", "t_start", "t_end",
                   "row_start", "row_end", "source")

_DROP_LABELS = {
    "non_finite": "samples with a missing value",
    "moving": "samples while the speed changed",
    "transient": "samples in the settling time after a step",
    "setpoint_ramps": "samples in setpoint ramps",
    "omega_outliers": "speed outliers",
    "tau_outliers": "torque outliers",
    "short_segments": "segments too short after settling",
    "unheld_segments": "segments whose speed drifted",
    "gaps": "gaps in the sample times",
}


def _dropped_text(dropped: dict[str, int]) -> str:
    parts = [f"{v} {_DROP_LABELS.get(k, k)}" for k, v in dropped.items() if v]
    return ", ".join(parts) if parts else "nothing"


def concat_segments(parts: list[SteadySegments]) -> SteadySegments:
    """Pool the segments of several logs (``source`` indices are renumbered, drops summed)."""
    if not parts:
        raise ValueError("concat_segments needs at least one part")
    sources: list[str] = []
    arrays: dict[str, list[np.ndarray]] = {k: [] for k in _SEGMENT_ARRAYS}
    dropped: dict[str, int] = {}
    for part in parts:
        offset = len(sources)
        sources.extend(part.sources)
        for k in _SEGMENT_ARRAYS:
            a = getattr(part, k)
            arrays[k].append(a + offset if k == "source" else a)
        for k, v in part.dropped.items():
            dropped[k] = dropped.get(k, 0) + int(v)
    return SteadySegments(**{k: np.concatenate(v) for k, v in arrays.items()},
                          sources=sources, dropped=dropped)


def steady_segments(t, omega, tau_set, tau, *, settle: float = DEFAULT_SETTLE,
                    min_duration: float = 0.2, smooth: float = 0.2, rate_max: float = 2.0,
                    omega_tol: float = DEFAULT_OMEGA_TOL, tau_tol: float = DEFAULT_TAU_TOL,
                    source: str = "log", channels: tuple[str, str, str] = ("omega", "tau_set",
                                                                             "tau")
                    ) -> SteadySegments:
    """Split a DTC-map log into steady segments and take robust means (paper §4.2).

    A segment starts at every setpoint step (a change of ``tau_set``), at every arrival at a new
    speed hold (the end of a speed change of more than ``omega_tol``) and after every gap in
    the sample times. Dropped: samples with a missing value, setpoint ramps (runs of steps each
    shorter than ``min_duration``), samples while the speed changes (|dω/dt| of the speed,
    smoothed over ``smooth`` within each step, above ``rate_max``), the first ``settle`` seconds
    of every segment (the drive's and the speed controller's transient), outliers of speed and
    torque beyond 5 robust standard deviations of their segment (scale 1.4826·MAD, floored at
    the signal's resolution so that encoder quantisation is kept), segments shorter than
    ``min_duration`` after that and segments whose smoothed speed drifts by more than
    ``omega_tol``. The counts are in :attr:`SteadySegments.dropped`.

    Parameters
    ----------
    t : array_like
        Sample times, strictly increasing [s].
    omega : array_like
        Encoder speed [rad/s].
    tau_set : array_like
        Torque setpoint sent to the drive [N·m].
    tau : array_like
        Torque sensor reading [N·m].
    settle : float
        Transient dropped after each step and each arrival at a speed [s].
    min_duration : float
        Shortest usable segment after settling [s].
    smooth : float
        Window of the moving mean that detects speed changes [s].
    rate_max : float
        |dω/dt| of the smoothed speed above which the speed counts as changing [rad/s²].
    omega_tol : float
        Largest drift of the smoothed speed within a hold [rad/s].
    tau_tol : float
        Setpoint changes up to 1e-6·|τ̂| + 1e-9 are no step; a segment whose setpoint
        still spreads by more than this is a ramp and is dropped [N·m].
    source : str
        The log's name, for messages and :attr:`SteadySegments.sources`.
    channels : tuple of str
        Names of the speed, setpoint and torque channels, for messages.

    Returns
    -------
    SteadySegments
        One row per usable segment, in time order.

    Raises
    ------
    InputError
        A segment long enough to be used holds no finite value of a channel (a NaN segment), or
        no steady segment is left.
    """
    t = np.asarray(t, dtype=float)
    w = np.asarray(omega, dtype=float)
    ts = np.asarray(tau_set, dtype=float)
    tq = np.asarray(tau, dtype=float)
    n = t.size
    if not (w.size == ts.size == tq.size == n):
        raise ValueError("t, omega, tau_set and tau must have the same length")
    if settle < 0 or min_duration <= 0 or smooth <= 0 or rate_max <= 0:
        raise ValueError("settle must be >= 0 and min_duration, smooth, rate_max > 0")
    ch_w, ch_s, ch_t = channels
    if n < 3:
        raise InputError(f"{source}: only {n} samples, too few for a DTC map")
    dt = np.diff(t)
    dt_med = float(np.median(dt))
    fin_w, fin_s, fin_t = np.isfinite(w), np.isfinite(ts), np.isfinite(tq)
    if not fin_w.any():
        raise InputError(f"{source}: channel '{ch_w}' has no finite value")

    # Setpoint steps and gaps delimit the steps of the staircase.
    start = np.zeros(n, dtype=bool)
    start[0] = True
    nan_s = ~fin_s
    step_tol = 1e-6 * np.abs(np.where(fin_s, ts, 0.0)) + 1e-9
    with np.errstate(invalid="ignore"):
        jump = np.abs(np.diff(ts)) > step_tol[1:]
    start[1:] |= (nan_s[1:] != nan_s[:-1]) | (fin_s[1:] & fin_s[:-1] & jump)
    gaps = np.flatnonzero(dt > _GAP_FACTOR * dt_med) + 1
    start[gaps] = True

    # Speed changes: the spike-free speed, smoothed, and its rate over ±one window, both taken
    # within each step only (so that the speed dip caused by the next step, or by a setpoint
    # ramp, is not seen ahead of it).
    step_id = np.cumsum(start) - 1
    bounds = np.concatenate((np.flatnonzero(start), [n]))
    a, b = bounds[step_id], bounds[step_id + 1]
    w_fill = w if fin_w.all() else np.interp(t, t[fin_w], w[fin_w])
    csum = np.concatenate(([0.0], np.cumsum(median_filter(w_fill, size=_SPIKE_FILTER,
                                                          mode="nearest"))))
    win = max(1, int(round(smooth / dt_med)))
    idx = np.arange(n)
    lo = np.maximum(idx - win // 2, a)
    hi = np.minimum(idx + win // 2 + 1, b)
    w_smooth = (csum[hi] - csum[lo]) / (hi - lo)
    hi = np.minimum(idx + win, b - 1)
    lo = np.maximum(idx - win, a)
    span = t[hi] - t[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(span > 0.0, (w_smooth[hi] - w_smooth[lo]) / span, 0.0)
    moving = np.abs(rate) > rate_max

    # Arrivals at a new speed hold start a segment too.
    run_s, run_e = _runs(moving)
    if run_s.size:
        # A dip and its recovery (the speed controller rejecting a torque step) are two runs of
        # opposite sign close together: merge runs less than one window apart, then a run is a
        # change of hold only if the smoothed speed after it differs by more than omega_tol.
        close = (t[np.minimum(run_s[1:], n - 1)] - t[run_e[:-1] - 1]) < smooth
        first = np.concatenate(([True], ~close))
        last = np.concatenate((~close, [True]))
        run_s, run_e = run_s[first], run_e[last]
        before = w_smooth[np.maximum(run_s - 1, 0)]
        after = w_smooth[np.minimum(run_e, n - 1)]
        arrivals = run_e[(np.abs(after - before) > omega_tol) & (run_e < n)]
        start[arrivals] = True
    seg = np.cumsum(start) - 1
    n_seg = int(seg[-1]) + 1
    since = t - t[start][seg]
    post = ~moving & (since >= settle)

    # NaN segments: long enough to be used, but a channel has no finite value there.
    n_post = np.bincount(seg, post, minlength=n_seg)
    min_samples = max(3, int(np.ceil(min_duration / dt_med)))
    first_row = np.flatnonzero(start)
    last_row = np.concatenate((first_row[1:], [n])) - 1
    for name, fin in ((ch_s, fin_s), (ch_t, fin_t), (ch_w, fin_w)):
        n_fin = np.bincount(seg, post & fin, minlength=n_seg)
        bad = np.flatnonzero((n_post >= min_samples) & (n_fin == 0))
        if bad.size:
            k = int(bad[0])
            a, b = int(first_row[k]), int(last_row[k])
            more = f" ({bad.size} such segments)" if bad.size > 1 else ""
            raise InputError(f"{source}: channel '{name}', rows {a + 1}–{b + 1} "
                             f"(t = {t[a]:.6g}–{t[b]:.6g} s): no finite value in this segment"
                             f"{more}")

    # Setpoint ramps: runs of steps each shorter than a usable segment.
    in_ramp = (np.bincount(seg, minlength=n_seg) < min_samples)[seg]
    finite = fin_w & fin_s & fin_t
    keep = finite & post & ~in_ramp
    dropped = {
        "non_finite": int((~finite).sum()),
        "moving": int((finite & moving).sum()),
        "setpoint_ramps": int((finite & ~moving & in_ramp).sum()),
        "transient": int((finite & ~moving & ~in_ramp & (since < settle)).sum()),
        "gaps": int(gaps.size),
    }

    # Robust statistics per segment (vectorised with pandas group-bys).
    ki = np.flatnonzero(keep)
    sk = seg[ki]
    inlier = np.ones(ki.size, dtype=bool)
    for key, x, floor in (("omega_outliers", w[ki], _resolution(w)),
                          ("tau_outliers", tq[ki], _resolution(tq))):
        med = pd.Series(x).groupby(sk).transform("median").to_numpy()
        dev = np.abs(x - med)
        mad = pd.Series(dev).groupby(sk).transform("median").to_numpy()
        ok = dev <= _OUTLIER_K * np.maximum(_MAD_TO_SIGMA * mad, floor)
        dropped[key] = int((inlier & ~ok).sum())
        inlier &= ok
    ki, sk = ki[inlier], sk[inlier]
    frame = pd.DataFrame({"seg": sk, "w": w[ki], "ts": ts[ki], "tq": tq[ki], "t": t[ki],
                          "row": ki, "ws": w_smooth[ki]})
    g = frame.groupby("seg", sort=True)
    stats = g.agg(w=("w", "mean"), w_std=("w", "std"), ts=("ts", "mean"), ts_min=("ts", "min"),
                  ts_max=("ts", "max"), tq=("tq", "mean"), tq_std=("tq", "std"),
                  n=("w", "size"), t0=("t", "min"), t1=("t", "max"), r0=("row", "min"),
                  r1=("row", "max"), ws_min=("ws", "min"), ws_max=("ws", "max"))
    short = ((stats["t1"] - stats["t0"]) < min_duration - 0.5 * dt_med) | (stats["n"] < 3)
    unheld = ~short & ((stats["ws_max"] - stats["ws_min"]) > omega_tol)
    ramp = ~short & ~unheld & ((stats["ts_max"] - stats["ts_min"]) > tau_tol)
    dropped["short_segments"] = int(short.sum())
    dropped["unheld_segments"] = int(unheld.sum())
    dropped["setpoint_ramps"] += int(stats.loc[ramp, "n"].sum())
    stats = stats[~(short | unheld | ramp)]
    if stats.empty:
        raise InputError(f"{source}: no steady segment of at least {min_duration:g} s after "
                         f"dropping {_dropped_text(dropped)} (settling time {settle:g} s; "
                         f"does '{ch_s}' hold steps at held speeds?)")
    return SteadySegments(
        omega=stats["w"].to_numpy(float), omega_std=stats["w_std"].fillna(0.0).to_numpy(float),
        tau_set=stats["ts"].to_numpy(float), tau=stats["tq"].to_numpy(float),
        tau_std=stats["tq_std"].fillna(0.0).to_numpy(float), n=stats["n"].to_numpy(int),
        t_start=stats["t0"].to_numpy(float), t_end=stats["t1"].to_numpy(float),
        row_start=stats["r0"].to_numpy(int) + 1, row_end=stats["r1"].to_numpy(int) + 1,
        source=np.zeros(len(stats), dtype=int), sources=[source], dropped=dropped)


# --- 2. the measured error map

@dataclass
class MeasuredErrorMap:
    """The drive's torque error ε = τ − τ̂ on the grid of setpoints × held speeds (paper Fig. 8).

    Attributes
    ----------
    omega : numpy.ndarray
        Held speeds, strictly increasing (n_omega) [rad/s].
    tau_set : numpy.ndarray
        Setpoints, strictly increasing (n_tau) [N·m].
    error : numpy.ndarray
        ε at each (setpoint, speed), shape (n_tau, n_omega) [N·m].
    count : numpy.ndarray of int
        Segments averaged per cell (0 where the cell was filled).
    spread : numpy.ndarray
        Standard deviation of the segment errors of a cell (NaN with fewer than two) [N·m].
    filled : numpy.ndarray of bool
        Cells without a measurement, filled by linear inter/extrapolation along τ̂ (or along ω
        where a speed has fewer than two setpoints).
    set_label, omega_label : numpy.ndarray of int
        Grid row and column of each input point.
    """

    omega: np.ndarray
    tau_set: np.ndarray
    error: np.ndarray
    count: np.ndarray
    spread: np.ndarray
    filled: np.ndarray
    set_label: np.ndarray
    omega_label: np.ndarray

    def to_error_map(self) -> DTCErrorMap:
        """The runtime lookup object of this map."""
        return DTCErrorMap(self.omega, self.tau_set, self.error)


def build_error_map(omega, tau_set, error, *, omega_tol: float = DEFAULT_OMEGA_TOL,
                    tau_tol: float = DEFAULT_TAU_TOL, label: str = "DTC map") -> MeasuredErrorMap:
    """Form the measured error map on the grid of held speeds and setpoints.

    Segment speeds are clustered to the hold grid and setpoints to the setpoint grid (gaps larger
    than the tolerances separate grid values; a grid value is the mean of its cluster). The cells
    average their segments; because a segment's speed and setpoint differ slightly from the grid
    values, each cell is then resampled onto the grid by linear interpolation along ω (within its
    setpoint row) and along τ̂ (within its speed column). Cells without a measurement are filled by
    linear inter/extrapolation along τ̂, or along ω for a speed with fewer than two setpoints.

    Parameters
    ----------
    omega : array_like
        Segment speeds [rad/s].
    tau_set : array_like
        Segment setpoints [N·m].
    error : array_like
        Segment errors ε = τ − τ̂ [N·m].
    omega_tol : float
        Clustering tolerance of the speeds [rad/s].
    tau_tol : float
        Clustering tolerance of the setpoints [N·m].
    label : str
        What the points are (e.g. ``"runner1"``), for messages.

    Returns
    -------
    MeasuredErrorMap
        The map.

    Raises
    ------
    InputError
        Fewer than two setpoints or fewer than two speeds, or a cell that cannot be filled.
    """
    w = np.asarray(omega, dtype=float)
    s = np.asarray(tau_set, dtype=float)
    e = np.asarray(error, dtype=float)
    if not (np.isfinite(w).all() and np.isfinite(s).all() and np.isfinite(e).all()):
        raise InputError(f"{label}: non-finite segment mean in the DTC map")
    jl, W = cluster_values(w, omega_tol)
    il, S = cluster_values(s, tau_tol)
    if S.size < 2:
        raise InputError(f"{label}: only one torque setpoint ({_fmt(S)} N·m); a DTC map needs "
                         f"a staircase of at least two setpoints at each speed")
    if W.size < 2:
        raise InputError(f"{label}: only one held speed ({_fmt(W)} rad/s); a DTC map needs at "
                         f"least two speeds to interpolate between")
    shape = (S.size, W.size)
    flat = il * W.size + jl
    cnt = np.bincount(flat, minlength=S.size * W.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        mw = (np.bincount(flat, w, cnt.size) / cnt).reshape(shape)
        ms = (np.bincount(flat, s, cnt.size) / cnt).reshape(shape)
        me = (np.bincount(flat, e, cnt.size) / cnt).reshape(shape)
        ms2 = (np.bincount(flat, e * e, cnt.size) / cnt).reshape(shape)
    cnt = cnt.reshape(shape)
    spread = np.where(cnt > 1, np.sqrt(np.maximum(ms2 - me * me, 0.0) * cnt
                                       / np.maximum(cnt - 1, 1)), np.nan)
    meas = cnt > 0
    E = np.where(meas, me, np.nan)
    # Resample the cells from their own (ω, τ̂) onto the grid values.
    for i in range(S.size):
        j = np.flatnonzero(meas[i])
        if j.size >= 2:
            E[i, j] = interp_linear(W[j], mw[i, j], E[i, j])
    for j in range(W.size):
        i = np.flatnonzero(meas[:, j])
        if i.size >= 2:
            E[i, j] = interp_linear(S[i], ms[i, j], E[i, j])
    # Fill the cells without a measurement.
    filled = ~meas
    if filled.any():
        ok_col = meas.sum(axis=0) >= 2
        for j in np.flatnonzero(ok_col):
            i = np.flatnonzero(meas[:, j])
            miss = np.flatnonzero(~meas[:, j])
            if miss.size:
                E[miss, j] = interp_linear(S[miss], S[i], E[i, j])
        bad_cols = np.flatnonzero(~ok_col)
        if bad_cols.size:
            good = np.flatnonzero(ok_col)
            if good.size < 2:
                raise InputError(f"{label}: too few speeds with two or more setpoints to fill "
                                 f"the DTC map at ω = {_fmt(W[bad_cols])} rad/s")
            for j in bad_cols:
                for i in np.flatnonzero(~meas[:, j]):
                    E[i, j] = interp_linear(W[j], W[good], E[i, good])
    return MeasuredErrorMap(omega=W, tau_set=S, error=E, count=cnt, spread=spread,
                            filled=filled, set_label=il, omega_label=jl)


# --- 3. inversion

def invert_error_map(emap: MeasuredErrorMap, offset=None, *, tau_step: float | None = None,
                     label: str = "DTC map", desired: str = "τ") -> tuple[np.ndarray, np.ndarray]:
    """Invert the drive's response per speed into the calibration table (SPEC §4.3).

    At each held speed ω_j the desired torque reached with setpoint τ̂_i is
    ``d_ij = τ̂_i + ε_ij + offset_j`` (offset 0 for the shaft reference, τ_f,IM(ω_j) for the
    air-gap reference). It must be strictly increasing in τ̂; the table holds, on a regular grid
    of desired torques spanning all speeds, the setpoint τ̂* with ``d(τ̂*) = d``, linear between
    the measured setpoints and linearly extrapolated beyond them.

    Parameters
    ----------
    emap : MeasuredErrorMap
        The measured error map.
    offset : array_like, optional
        Added to the sensor torque at each held speed (n_omega) [N·m].
    tau_step : float, optional
        Step of the ``tau_target`` grid (default a quarter of the smallest setpoint step) [N·m].
    label : str
        Name for messages.
    desired : str
        How the desired torque is written in messages.

    Returns
    -------
    tau_target : numpy.ndarray
        Desired torques, regular (n_tau) [N·m].
    tau_setpoint : numpy.ndarray
        Setpoint τ̂* to send, shape (n_tau, n_omega) [N·m].

    Raises
    ------
    InputError
        The response is not strictly increasing at some speed (naming the speed and the two
        setpoints).
    """
    S, W = emap.tau_set, emap.omega
    off = np.zeros(W.size) if offset is None else np.broadcast_to(
        np.asarray(offset, dtype=float), W.shape)
    D = S[:, None] + emap.error + off[None, :]
    bad = np.argwhere(np.diff(D, axis=0) <= 0.0)
    if bad.size:
        i, j = (int(v) for v in bad[bad[:, 1].argsort(kind="stable")][0])
        note = " (filled cell)" if emap.filled[i, j] or emap.filled[i + 1, j] else ""
        raise InputError(
            f"{label}: the drive's response is not strictly increasing at ω = {_fmt(W[j])} rad/s "
            f"between the setpoints {_fmt(S[i])} and {_fmt(S[i + 1])} N·m ({desired} = "
            f"{D[i, j]:.4g} and {D[i + 1, j]:.4g} N·m){note}; the DTC map cannot be inverted "
            f"(drop these setpoints or repeat the test)")
    step = float(np.min(np.diff(S))) / 4.0 if tau_step is None else float(tau_step)
    lo, hi = float(D[0].min()), float(D[-1].max())
    n = int(np.clip(np.ceil((hi - lo) / step) + 1, 2, _MAX_TARGETS))
    target = np.linspace(lo, hi, n)
    table = np.empty((n, W.size))
    for j in range(W.size):
        table[:, j] = interp_linear(target, D[:, j], S)
    return target, table


# --- 4. the whole fit with cross-validation

@dataclass
class DTCFit:
    """The DTC calibration of one drivetrain and its validation.

    Attributes
    ----------
    reference : str
        ``shaft`` or ``airgap``.
    error_map : MeasuredErrorMap
        The measured error map (grid, cells).
    tau_target, tau_setpoint : numpy.ndarray
        The calibration table (n_tau), (n_tau, n_omega) [N·m].
    calibration : DTCCalibration
        The runtime lookup of the table.
    offset : numpy.ndarray
        τ_f,IM at the held speeds for ``airgap``, zeros for ``shaft`` [N·m].
    segments : SteadySegments
        The measured points.
    desired : numpy.ndarray
        Desired torque reached at each point: τ, or τ + τ_f,IM(ω) [N·m].
    raw_error : numpy.ndarray
        Uncalibrated error at each point, desired − τ̂ [N·m].
    cv_setpoint : numpy.ndarray
        τ̂* the calibration built without the point's setpoint would send for its desired
        torque (NaN where that fold could not be built) [N·m].
    cv_error : numpy.ndarray
        The calibrated error this setpoint would give, (∂d/∂τ̂)·(τ̂* − τ̂) [N·m].
    raw_rmse, calibrated_rmse : float
        RMS of ``raw_error`` and of the finite ``cv_error`` (NaN with fewer than three
        setpoints) [N·m].
    notes : list of str
        What the fit left out and why (e.g. a speed hold with a single setpoint).
    """

    reference: str
    error_map: MeasuredErrorMap
    tau_target: np.ndarray
    tau_setpoint: np.ndarray
    calibration: DTCCalibration
    offset: np.ndarray
    segments: SteadySegments
    desired: np.ndarray
    raw_error: np.ndarray
    cv_setpoint: np.ndarray
    cv_error: np.ndarray
    raw_rmse: float
    calibrated_rmse: float
    notes: list[str] = field(default_factory=list)

    @property
    def omega_range(self) -> list[float]:
        """[min, max] of the held speeds [rad/s]."""
        return [float(self.error_map.omega[0]), float(self.error_map.omega[-1])]

    @property
    def tau_range(self) -> list[float]:
        """[min, max] of the desired torque the table covers by interpolation [N·m]."""
        return [float(self.tau_target[0]), float(self.tau_target[-1])]

    def summary(self) -> dict:
        """The ``--json`` entry of this drivetrain (SPEC §4)."""
        cal = self.calibrated_rmse
        return {"omega_range": self.omega_range, "tau_range": self.tau_range,
                "raw_rmse": float(self.raw_rmse),
                "calibrated_rmse": float(cal) if np.isfinite(cal) else None}

    def to_node(self) -> Node:
        """The ``/dtc/runnerN`` group of SPEC §5."""
        em = self.error_map
        attrs = {"reference": self.reference, "n_points": int(len(self.segments)),
                 "raw_rmse": float(self.raw_rmse)}
        if np.isfinite(self.calibrated_rmse):
            attrs["calibrated_rmse"] = float(self.calibrated_rmse)
        return Node(attrs=attrs, datasets={
            "omega": np.asarray(em.omega, dtype=float),
            "tau_target": np.asarray(self.tau_target, dtype=float),
            "tau_setpoint": np.asarray(self.tau_setpoint, dtype=float),
            "omega_meas": np.asarray(em.omega, dtype=float),
            "tau_set_meas": np.asarray(em.tau_set, dtype=float),
            "error": np.asarray(em.error, dtype=float),
        })


def _fit_table(omega, tau_set, error, friction_im, *, omega_tol, tau_tol, label, desired):
    emap = build_error_map(omega, tau_set, error, omega_tol=omega_tol, tau_tol=tau_tol,
                           label=label)
    offset = (np.zeros(emap.omega.size) if friction_im is None
              else np.asarray(friction_im(emap.omega), dtype=float).reshape(emap.omega.shape))
    if not np.isfinite(offset).all():
        raise InputError(f"{label}: the IM friction is not finite at the held speeds")
    target, table = invert_error_map(emap, offset, label=label, desired=desired)
    return emap, offset, target, table


def _sparse_holds(omega, tau_set, omega_tol, tau_tol) -> tuple[np.ndarray, list[str]]:
    """Mask of the points in speed holds with at least two setpoints, and notes on the rest.

    A hold with a single setpoint (e.g. the standstill before the first speed, or the zero-torque
    settling at a new speed) says nothing about the setpoint dependence; it is dropped as long
    as at least two holds with two or more setpoints remain.
    """
    jl, W = cluster_values(omega, omega_tol)
    sparse = []
    for j in range(W.size):
        _, S = cluster_values(tau_set[jl == j], tau_tol)
        if S.size < 2:
            sparse.append((j, S))
    keep = np.ones(omega.size, dtype=bool)
    if W.size - len(sparse) < 2:
        return keep, []
    notes = []
    for j, S in sparse:
        keep[jl == j] = False
        notes.append(f"dropped the hold at {_fmt(W[j])} rad/s: only one setpoint "
                     f"({_fmt(S)} N·m)")
    return keep, notes


def fit_dtc(segments: SteadySegments, *, reference: str = "shaft",
            friction_im: Callable[[np.ndarray], np.ndarray] | None = None,
            omega_tol: float = DEFAULT_OMEGA_TOL, tau_tol: float = DEFAULT_TAU_TOL,
            label: str = "DTC map") -> DTCFit:
    """Calibrate one drive from its steady segments (paper §4.2, SPEC §4.3).

    Drops speed holds with a single setpoint (see ``notes``), builds the measured error map,
    inverts it into the calibration table and estimates the calibrated error by
    cross-validation: for each grid setpoint, the table is rebuilt without the segments of that
    setpoint and asked for the setpoint that gives each left-out segment's desired torque; the
    torque error it would make is (∂d/∂τ̂)·(τ̂* − τ̂), with the slope of the full map.

    Parameters
    ----------
    segments : SteadySegments
        Steady-segment means of the drive.
    reference : {"shaft", "airgap"}
        Desired torque: the sensor torque τ, or the air-gap torque τ + τ_f,IM(ω).
    friction_im : callable, optional
        τ_f,IM(ω) of the induction machine (vectorised, positive when braking); required for
        ``airgap`` [rad/s → N·m].
    omega_tol : float
        Clustering tolerance of the held speeds [rad/s].
    tau_tol : float
        Clustering tolerance of the setpoints [N·m].
    label : str
        Name of the drive for messages (``runner1``).

    Returns
    -------
    DTCFit
        The calibration and its validation.

    Raises
    ------
    InputError
        One setpoint or one speed only, a non-monotonic response, or ``airgap`` without the IM
        friction.
    """
    if reference not in REFERENCES:
        raise InputError(f"{label}: unknown reference {reference!r} (use shaft or airgap)")
    if reference == "airgap" and friction_im is None:
        raise InputError(f"{label}: --reference airgap needs the IM friction (--friction)")
    fric = friction_im if reference == "airgap" else None
    desired_name = "τ + τ_f,IM" if fric is not None else "τ"
    keep, notes = _sparse_holds(segments.omega, segments.tau_set, omega_tol, tau_tol)
    if not keep.all():
        segments = segments.take(keep)
    w, s, e = segments.omega, segments.tau_set, segments.error
    try:
        emap, offset, target, table = _fit_table(w, s, e, fric, omega_tol=omega_tol,
                                                 tau_tol=tau_tol, label=label,
                                                 desired=desired_name)
    except InputError as exc:
        short = int(segments.dropped.get("short_segments", 0))
        if short and "only one" in str(exc):
            raise InputError(f"{exc} ({short} segments were too short after the settling "
                             f"time: is it longer than the steps?)") from None
        raise
    f_pts = np.zeros(w.size) if fric is None else np.asarray(fric(w), dtype=float)
    desired = segments.tau + f_pts
    raw = desired - s

    # Slope of the response ∂d/∂τ̂ = 1 + ∂ε/∂τ̂ at each point, from the full map.
    full = emap.to_error_map()
    h = 1e-3 * float(np.min(np.diff(emap.tau_set)))
    slope = 1.0 + (full.evaluate(s + h, w) - full.evaluate(s - h, w)) / (2.0 * h)

    cv_set = np.full(w.size, np.nan)
    if emap.tau_set.size >= 3:
        for i in range(emap.tau_set.size):
            out = emap.set_label == i
            try:
                em_i, _, tg, tb = _fit_table(w[~out], s[~out], e[~out], fric,
                                             omega_tol=omega_tol, tau_tol=tau_tol, label=label,
                                             desired=desired_name)
            except InputError:
                continue
            cal_i = DTCCalibration(em_i.omega, tg, tb)
            cv_set[out] = cal_i.evaluate(desired[out], w[out])
    cv_err = slope * (cv_set - s)
    fin = np.isfinite(cv_err)
    return DTCFit(
        reference=reference, error_map=emap, tau_target=target, tau_setpoint=table,
        calibration=DTCCalibration(emap.omega, target, table), offset=offset,
        segments=segments, desired=desired, raw_error=raw, cv_setpoint=cv_set, cv_error=cv_err,
        raw_rmse=float(np.sqrt(np.mean(raw ** 2))),
        calibrated_rmse=float(np.sqrt(np.mean(cv_err[fin] ** 2))) if fin.any() else float("nan"),
        notes=notes)


def _fmt(values) -> str:
    v = np.atleast_1d(np.asarray(values, dtype=float))
    v = np.where(np.abs(v) < 1e-9, 0.0, v)     # round-off of a ramp that ends at 0
    return ", ".join(f"{x:.4g}" for x in v)


# --- runtime lookups ------------------------------------------------------------------------------

class _Bilinear:
    """A 2-D table v[i, j] at (x_i, y_j) with bilinear interpolation and linear extrapolation.

    Beyond an axis end the first / last interval of that axis is extended, in both axes at once
    (the bilinear form with fractions outside [0, 1]). The scalar ``_lookup`` works on cached
    Python lists (about a microsecond); ``evaluate`` is the vectorised equivalent.
    """

    _x_name = "x"
    _y_name = "y"
    _v_name = "values"

    def __init__(self, x, y, values) -> None:
        x = np.array(x, dtype=float).ravel()
        y = np.array(y, dtype=float).ravel()
        v = np.array(values, dtype=float)
        for name, axis in ((self._x_name, x), (self._y_name, y)):
            if axis.size < 2:
                raise InputError(f"{type(self).__name__}: '{name}' needs at least two values")
            if not np.isfinite(axis).all() or not (np.diff(axis) > 0).all():
                raise InputError(f"{type(self).__name__}: '{name}' must be finite and strictly "
                                 f"increasing")
        if v.shape != (x.size, y.size):
            raise InputError(f"{type(self).__name__}: '{self._v_name}' has shape {v.shape}, "
                             f"expected ({x.size}, {y.size}) ({self._x_name} × {self._y_name})")
        if not np.isfinite(v).all():
            raise InputError(f"{type(self).__name__}: '{self._v_name}' holds non-finite values")
        for a in (x, y, v):
            a.setflags(write=False)
        self._xa, self._ya, self._va = x, y, v
        self._x = x.tolist()
        self._y = y.tolist()
        self._v = v.tolist()
        self._idx = (1.0 / np.diff(x)).tolist()
        self._idy = (1.0 / np.diff(y)).tolist()
        self._ix_max = x.size - 2
        self._iy_max = y.size - 2

    def _lookup(self, x: float, y: float) -> float:
        xs = self._x
        i = bisect_right(xs, x) - 1
        if i < 0:
            i = 0
        elif i > self._ix_max:
            i = self._ix_max
        ys = self._y
        j = bisect_right(ys, y) - 1
        if j < 0:
            j = 0
        elif j > self._iy_max:
            j = self._iy_max
        fx = (x - xs[i]) * self._idx[i]
        fy = (y - ys[j]) * self._idy[j]
        r0 = self._v[i]
        r1 = self._v[i + 1]
        a = r0[j] + (r0[j + 1] - r0[j]) * fy
        b = r1[j] + (r1[j + 1] - r1[j]) * fy
        return a + (b - a) * fx

    def evaluate(self, x, y) -> np.ndarray:
        """Vectorised lookup at broadcast arrays ``x``, ``y`` (same as the scalar call)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        xg, yg, v = self._xa, self._ya, self._va
        i = np.clip(np.searchsorted(xg, x, side="right") - 1, 0, xg.size - 2)
        j = np.clip(np.searchsorted(yg, y, side="right") - 1, 0, yg.size - 2)
        fx = (x - xg[i]) / (xg[i + 1] - xg[i])
        fy = (y - yg[j]) / (yg[j + 1] - yg[j])
        a = v[i, j] + (v[i, j + 1] - v[i, j]) * fy
        b = v[i + 1, j] + (v[i + 1, j + 1] - v[i + 1, j]) * fy
        return a + (b - a) * fx


class DTCCalibration(_Bilinear):
    """The DTC calibration table: (desired torque, ω) → setpoint τ̂* for the drive (paper §4.2).

    Parameters
    ----------
    omega : array_like
        Speed breakpoints, strictly increasing (n_omega) [rad/s].
    tau_target : array_like
        Desired-torque breakpoints, strictly increasing (n_tau) [N·m].
    tau_setpoint : array_like
        Setpoint to send, shape (n_tau, n_omega) [N·m].

    Notes
    -----
    Bilinear interpolation with linear extrapolation in both axes, as the paper's 2-D lookup
    table. ``cal(tau_desired, omega)`` takes Python floats and returns a float in about a
    microsecond; a NaN input gives NaN (the emulator's safety layer handles it).
    """

    _x_name = "tau_target"
    _y_name = "omega"
    _v_name = "tau_setpoint"

    def __init__(self, omega, tau_target, tau_setpoint) -> None:
        super().__init__(tau_target, omega, tau_setpoint)

    @property
    def omega(self) -> np.ndarray:
        """Speed breakpoints [rad/s]."""
        return self._ya

    @property
    def tau_target(self) -> np.ndarray:
        """Desired-torque breakpoints [N·m]."""
        return self._xa

    @property
    def tau_setpoint(self) -> np.ndarray:
        """Setpoints, (n_tau, n_omega) [N·m]."""
        return self._va

    #: ``cal(tau_desired, omega)``: setpoint τ̂* [N·m] for the desired torque [N·m] at speed ω
    #: [rad/s] (the scalar lookup itself, bound directly to save a call in the 1 ms loop).
    __call__ = _Bilinear._lookup

    @classmethod
    def from_node(cls, node: Node) -> DTCCalibration:
        """Build from a ``/dtc/runnerN`` group (datasets omega, tau_target, tau_setpoint)."""
        d = node.datasets
        missing = [k for k in ("omega", "tau_target", "tau_setpoint") if k not in d]
        if missing:
            raise InputError(f"DTC group: missing dataset '{missing[0]}'")
        return cls(d["omega"], d["tau_target"], d["tau_setpoint"])


class DTCErrorMap(_Bilinear):
    """The drive's measured torque error ε(τ̂, ω) = τ − τ̂ (paper Fig. 8), for the plant model.

    Parameters
    ----------
    omega_meas : array_like
        Held speeds, strictly increasing (n_omega) [rad/s].
    tau_set_meas : array_like
        Setpoints, strictly increasing (n_tau) [N·m].
    error : array_like
        ε, shape (n_tau, n_omega) [N·m].

    Notes
    -----
    The emulator's plant model takes the drive's shaft torque as τ = τ̂ + ε(τ̂, ω)
    (:meth:`response`). Bilinear with linear extrapolation in both axes; ``emap(tau_set, omega)``
    is a fast scalar call.
    """

    _x_name = "tau_set_meas"
    _y_name = "omega_meas"
    _v_name = "error"

    def __init__(self, omega_meas, tau_set_meas, error) -> None:
        super().__init__(tau_set_meas, omega_meas, error)

    @property
    def omega_meas(self) -> np.ndarray:
        """Held speeds [rad/s]."""
        return self._ya

    @property
    def tau_set_meas(self) -> np.ndarray:
        """Setpoints [N·m]."""
        return self._xa

    @property
    def error(self) -> np.ndarray:
        """ε, (n_tau, n_omega) [N·m]."""
        return self._va

    #: ``emap(tau_set, omega)``: ε [N·m] at setpoint τ̂ [N·m] and speed ω [rad/s].
    __call__ = _Bilinear._lookup

    def response(self, tau_set: float, omega: float) -> float:
        """The drive's shaft torque τ = τ̂ + ε(τ̂, ω) [N·m]."""
        return tau_set + self._lookup(tau_set, omega)

    @classmethod
    def from_node(cls, node: Node) -> DTCErrorMap:
        """Build from a ``/dtc/runnerN`` group (datasets omega_meas, tau_set_meas, error)."""
        d = node.datasets
        missing = [k for k in ("omega_meas", "tau_set_meas", "error") if k not in d]
        if missing:
            raise InputError(f"DTC group: missing dataset '{missing[0]}'")
        return cls(d["omega_meas"], d["tau_set_meas"], d["error"])


@dataclass(frozen=True)
class DriveLag:
    """The drive's torque lag (and the IM-side inertia) identified from a DTC-map log.

    Attributes
    ----------
    lag : float
        Time constant T_d of the drive's first-order torque response [s] (NaN if not found).
    lag_std : float
        Its standard error (spread of the per-step optima) [s].
    J_im : float
        Inertia on the IM side of the torque sensor, found with it [kg·m²].
    n_steps : int
        Setpoint steps used.
    """

    lag: float
    lag_std: float
    J_im: float
    n_steps: int


def identify_drive_lag(t, tau_set, tau, omega, *, before: float = 0.2, after: float = 0.15,
                       level: tuple[float, float] = (0.3, 0.7), min_step: float = 5.0
                       ) -> DriveLag:
    """The drive's torque lag from the setpoint steps of a DTC-map log.

    At a setpoint step the drive's torque x moves from one steady level to the next through its
    first-order lag T_d (the setpoint of a sample held until the next: ``x_k = a·x_(k−1) +
    (1 − a)·x*``, a = exp(−Δt/T_d), first seen by the sensor one sample after the step, as in a
    causal 1 ms loop). The sensor between the IM and the AF-PMSM reads τ_s = x − τ_f,IM − J_im·ω̇,
    and the steady sensor levels before and after the step are x − τ_f,IM, so with
    g(t) = τ_s0 + (τ_s1 − τ_s0)·(1 − lag response) the IM side obeys J_im·φ̈ = g − τ_s, φ the
    encoder angle (the running sum of the count-difference speeds). Twice integrated over a window
    around the step, φ = φ_0 + ω_0·t + (1/J_im)·∬(g − τ_s): for a trial T_d a linear least-squares
    fit per step; each step's T_d minimises its residual (bounded scalar search) and the lag is the
    median over the steps, robust to the odd step that the speed controller disturbs. Whatever
    the AF-PMSM's speed controller does acts only through τ_s, which is measured, so the method
    needs no model of it. The angle moves by a few encoder counts in such a transient; the many
    steps of a map average the quantisation out.

    Parameters
    ----------
    t : array_like
        Time [s].
    tau_set : array_like
        Setpoint sent to the drive [N·m].
    tau : array_like
        Sensor torque [N·m].
    omega : array_like
        Encoder speed (count difference per sample) [rad/s].
    before, after : float
        Window fitted before and after each step [s].
    level : (float, float)
        Where, after the step, the new steady sensor level is taken [s].
    min_step : float
        Smallest setpoint change counted as a step [N·m].

    Returns
    -------
    DriveLag
    """
    from scipy.ndimage import median_filter
    from scipy.optimize import minimize_scalar

    t = np.asarray(t, dtype=float)
    u = np.asarray(tau_set, dtype=float)
    y = np.asarray(tau, dtype=float)
    w = np.asarray(omega, dtype=float)
    nan = DriveLag(float("nan"), float("nan"), float("nan"), 0)
    if t.size < 10 or not np.all(np.isfinite(t)):
        return nan
    jumps = np.flatnonzero(np.abs(np.diff(u)) >= min_step) + 1
    spikes = np.abs(y - median_filter(np.nan_to_num(y), size=5, mode="nearest")) > 5.0
    steps = []
    for j in jumps:
        t0 = t[j]
        pre = (t >= t0 - before) & (t < t0)
        win = (t >= t0 - before) & (t <= t0 + after)
        lev = (t >= t0 + level[0]) & (t <= t0 + level[1])
        if np.count_nonzero(pre) < 20 or np.count_nonzero(lev) < 20:
            continue
        if np.ptp(u[win & (t < t0)]) > 1e-9 or np.ptp(u[(t >= t0) & (t <= t0 + level[1])]) > 1e-9:
            continue                               # one clean step between two steady levels
        idx = np.flatnonzero(win)
        if not (np.all(np.isfinite(y[idx])) and np.all(np.isfinite(w[idx])) and
                not np.any(spikes[idx]) and np.all(np.diff(t[idx]) < 3e-3)):
            continue                               # gaps, missing values, sensor outliers
        s0, s1 = float(np.median(y[pre])), float(np.median(y[lev]))
        ts = t[idx]
        dts = np.diff(ts)
        phi = np.concatenate([[0.0], np.cumsum(w[idx][1:] * dts)])
        steps.append((ts, dts, int(np.searchsorted(ts, t0)), s0, s1, y[idx], phi))
    if len(steps) < 3:
        return DriveLag(float("nan"), float("nan"), float("nan"), len(steps))

    def fit(T, step):
        ts, dts, k0, s0, s1, ys, phi = step
        g = np.full(ts.size, s0)
        x = 0.0
        # the setpoint of sample k0 acts from k0 on; the sensor of sample k0 + 1 first sees it
        for k in range(k0 + 1, ts.size):
            a = math.exp(-dts[k - 1] / T)
            x = a * x + (1.0 - a)
            g[k] = s0 + (s1 - s0) * x
        f = g - ys
        i1 = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * dts)])
        i2 = np.concatenate([[0.0], np.cumsum(0.5 * (i1[1:] + i1[:-1]) * dts)])
        A = np.column_stack([np.ones(ts.size), ts - ts[0], i2])
        coef, *_ = np.linalg.lstsq(A, phi, rcond=None)
        return float(np.sum((phi - A @ coef) ** 2)), float(coef[2])

    grid = np.geomspace(2e-4, 0.05, 41)

    def argmin(step):
        # the residual need not be unimodal in T_d: a coarse log grid, then Brent in the bracket
        cost = [fit(T, step)[0] for T in grid]
        i = int(np.argmin(cost))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        return minimize_scalar(lambda T: fit(T, step)[0], bounds=(lo, hi), method="bounded",
                               options={"xatol": 1e-6}).x

    each = np.array([argmin(st) for st in steps])
    best = float(np.median(each))
    mad = float(np.median(np.abs(each - best))) * 1.4826
    inv = float(np.median([fit(best, st)[1] for st in steps]))
    return DriveLag(best, 1.2533 * mad / math.sqrt(each.size),
                    1.0 / inv if inv > 0 else float("nan"), len(steps))
