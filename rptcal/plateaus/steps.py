"""The step detector: steady segments of setpoint-step logs (the DTC map, paper §4.2).

The front end of :mod:`rptcal.plateaus` for logs whose plateaus are *commanded*: a speed held
(by the AF-PMSM's speed controller) while a setpoint channel steps through a staircase (the
drive's torque setpoint τ̂), the response channel (the torque sensor τ) answering each step.
Where the block detector (:func:`rptcal.plateaus.find_plateaus`) finds plateaus from the
steadiness of the signals themselves, this one knows where they start: at every setpoint step, at
every arrival at a new speed hold and after every gap. It shares the signal helpers of
:mod:`rptcal.plateaus.filters` (resolution, running median of 5, runs) and returns robust means of
(ω, τ̂, τ) per segment (:class:`SteadySegments`), which :mod:`rptcal.dtc` turns into the error map.

Its parameters are those of ``calibrate-dtc``: segments start at setpoint steps, gaps are time
steps above 10 median steps (the block detector: 5), samples beyond 5 robust standard deviations
of their segment (1.4826·MAD, floored at the channel's resolution) are outliers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rptcal.errors import InputError
from rptcal.options.stages import DEFAULT_OMEGA_TOL, DEFAULT_SETTLE, DEFAULT_TAU_TOL
from rptcal.plateaus.filters import resolution, running_median5, runs

__all__ = ["DEFAULT_SETTLE", "DEFAULT_OMEGA_TOL", "DEFAULT_TAU_TOL", "SteadySegments",
           "concat_segments", "steady_segments", "dropped_text"]

# the defaults (time dropped after a step [s], speed and setpoint tolerances of a hold [rad/s],
# [N·m]) are the options' (rptcal.options, one definition)

_OUTLIER_K = 5.0          # robust-sigma multiple beyond which a sample is an outlier
_MAD_TO_SIGMA = 1.4826    # σ = 1.4826·MAD for a normal distribution
_GAP_FACTOR = 10.0        # a time step longer than this many median steps splits a segment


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
        """ε = τ − τ̂ per segment (:func:`rptcal.dtc.torque_error`) [N·m]."""
        return self.tau - self.tau_set

    def take(self, mask) -> SteadySegments:
        """The segments selected by a boolean mask or an index array."""
        sel = np.asarray(mask)
        return SteadySegments(
            **{k: getattr(self, k)[sel] for k in _SEGMENT_ARRAYS},
            sources=list(self.sources), dropped=dict(self.dropped))

    def dropped_text(self) -> str:
        """The ``dropped`` counts as one human-readable phrase."""
        return dropped_text(self.dropped)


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


def dropped_text(dropped: dict[str, int]) -> str:
    """What a detection dropped (:attr:`SteadySegments.dropped`) as one human-readable phrase."""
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
    csum = np.concatenate(([0.0], np.cumsum(running_median5(w_fill))))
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
    run_s, run_e = runs(moving)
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

    # Robust statistics per segment (vectorised with pandas group-bys; imported here, the
    # emulator runtime imports this module for its tolerances only).
    import pandas as pd

    ki = np.flatnonzero(keep)
    sk = seg[ki]
    inlier = np.ones(ki.size, dtype=bool)
    for key, x, floor in (("omega_outliers", w[ki], _floor(w)),
                          ("tau_outliers", tq[ki], _floor(tq))):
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
                         f"dropping {dropped_text(dropped)} (settling time {settle:g} s; "
                         f"does '{ch_s}' hold steps at held speeds?)")
    return SteadySegments(
        omega=stats["w"].to_numpy(float), omega_std=stats["w_std"].fillna(0.0).to_numpy(float),
        tau_set=stats["ts"].to_numpy(float), tau=stats["tq"].to_numpy(float),
        tau_std=stats["tq_std"].fillna(0.0).to_numpy(float), n=stats["n"].to_numpy(int),
        t_start=stats["t0"].to_numpy(float), t_end=stats["t1"].to_numpy(float),
        row_start=stats["r0"].to_numpy(int) + 1, row_end=stats["r1"].to_numpy(int) + 1,
        source=np.zeros(len(stats), dtype=int), sources=[source], dropped=dropped)


def _floor(x: np.ndarray) -> float:
    """Floor of the robust scale of a channel's outlier rejection: its resolution over all pairs
    of consecutive samples (:func:`rptcal.plateaus.resolution`), so that a quantised segment whose
    MAD is zero keeps its neighbouring levels; 1e-12 for a constant channel."""
    return resolution(x, pairs=x.size) or 1e-12
