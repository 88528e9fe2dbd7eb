"""The start and the end of a coast-down: its part of the log, the release and the end speed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rptcal.errors import ComputationError
from rptcal.inertia.signals import (
    FrictionModel,
    _deceleration_ratio,
    _noise_std,
    _smooth_abs,
    _window_samples,
)
from rptcal.plateaus import despike, resolution

__all__ = ["Release", "find_coastdowns", "find_release", "find_end"]


@dataclass(frozen=True)
class Release:
    """A detected release.

    Attributes
    ----------
    index : int
        First sample of the free deceleration.
    by : str
        ``"torque"`` or ``"speed"``.
    how : str
        The criterion in words (zero level, noise and threshold; or the deceleration ratio).
    """

    index: int
    by: str
    how: str


def find_coastdowns(t, omega_s, omega_end: float = 0.0, *, window: float = 0.05
                    ) -> list[tuple[int, int, int]]:
    """Every coast-down of a log: each fall of the smoothed speed through the end speed.

    A fall counts once the speed has risen well above the end speed since the previous one
    (by 10 % of the log's top speed above it, at least 2 rad/s), so noise at the end speed
    does not split a coast-down.

    Parameters
    ----------
    t : array_like
        Sample times [s].
    omega_s : array_like
        Smoothed speed (:func:`smooth_speed`) [rad/s].
    omega_end : float
        End speed; below 0.5 rad/s it is taken as 0.5 rad/s (standstill) [rad/s].
    window : float
        Smoothing length of the speed (the ends it extends are skipped) [s].

    Returns
    -------
    list of (int, int, int)
        Per coast-down ``(start, peak, end)``: the first sample of its part of the log (after
        the previous coast-down), the sample of its top speed, and the first sample at or below
        the end speed. Empty when the speed never falls through the end speed.
    """
    t = np.asarray(t, dtype=float)
    ws = np.asarray(omega_s, dtype=float)
    w_end = max(float(omega_end), 0.5)
    edge = _window_samples(t, window)
    good = np.isfinite(ws)
    if not good.any():
        return []
    top = float(np.nanmax(ws))
    arm = w_end + max(2.0, 0.1 * (top - w_end))
    out: list[tuple[int, int, int]] = []
    start, armed = 0, False
    above = ws > arm
    for k in np.flatnonzero(np.diff((ws <= w_end).astype(np.int8)) == 1) + 1:
        if not armed:
            armed = bool(above[start:k].any())
        if not armed:
            continue
        lo = start + edge if k - start > 2 * edge + 1 else start
        i_peak = lo + int(np.nanargmax(ws[lo:k]))
        out.append((start, i_peak, int(k)))
        start, armed = int(k), False
    return out


def find_release(t, omega_s, torque=None, *, window: float = 0.05, omega_end: float = 0.0,
                 friction: FrictionModel | None = None, segment: tuple[int, int, int] | None = None,
                 n_sigma: float = 6.0, ratio_tol: float = 0.1, drop: float = 0.3,
                 channel: str = "the torque") -> Release:
    """The release of a coast-down: where the drive torque has gone, before free deceleration.

    With a torque channel (setpoint or sensor) the release is the end of the last stretch,
    between the top speed and the end of the coast-down, in which the smoothed torque differs
    from its zero level by more than a threshold. Zero level and noise are measured on the
    torque after the release (the last fifth of the time from the top speed to the end, which a
    coast-down spends decelerating freely) and, where the log has it, at standstill after the
    end; the threshold is ``n_sigma`` standard deviations of the smoothed torque (at least the
    channel's resolution there), not a fraction of a peak, so a hold at the friction torque,
    a ramp of the setpoint to 0 and a sensor's zero offset are all told from the release.

    Without one, the release is where the deceleration becomes the free, friction-only one:
    ``−(dω/dt)/τ_f(ω)`` equals ``1/J`` over the whole free deceleration and nowhere else (0 in
    a hold, negative in a ramp up, off in a driven ramp down); the release is the start of the
    last stretch before the end in which it stays within ``ratio_tol`` of its value over the
    lower speeds (plus half the differentiation span, so the start is never early). Without a
    friction model it is the first sample ``drop`` below the top speed.

    Parameters
    ----------
    t : array_like
        Sample times [s].
    omega_s : array_like
        Smoothed speed (:func:`smooth_speed`) [rad/s].
    torque : array_like or None
        Drive torque setpoint or sensor torque [N·m].
    window : float
        Smoothing length of the torque [s].
    omega_end : float
        End speed of the coast-down [rad/s].
    friction : callable or None
        Friction model ``tau_f(omega)`` for the speed criterion [N·m].
    segment : (int, int, int) or None
        The coast-down (:func:`find_coastdowns`); default: the first one of the log.
    n_sigma : float
        Threshold of the torque criterion in standard deviations of the smoothed torque [-].
    ratio_tol : float
        Relative tolerance of the deceleration ratio of the speed criterion [-].
    drop : float
        Speed drop below the top that marks the release without torque and friction [rad/s].
    channel : str
        Name of the torque channel in the description.

    Returns
    -------
    Release
        Index of the first free sample, what marked it and how.

    Raises
    ------
    ComputationError
        No release: the torque never falls to its zero level after the top speed, or the speed
        never falls below its maximum / never decelerates freely.
    """
    t = np.asarray(t, dtype=float)
    ws = np.asarray(omega_s, dtype=float)
    w_end = max(float(omega_end), 0.5)
    if segment is None:
        found = find_coastdowns(t, ws, w_end, window=window)
        if found:
            segment = found[0]
        else:
            edge = _window_samples(t, window)
            inner = ws[edge: ws.size - edge] if ws.size > 2 * edge + 1 else ws
            i_peak = int(np.nanargmax(inner)) + (edge if inner is not ws else 0)
            segment = (0, i_peak, ws.size)
    start, i_peak, i_stop = segment
    top = f"{ws[i_peak]:.4g} rad/s at t={t[i_peak]:.6g} s"
    if torque is not None:
        x = np.asarray(torque, dtype=float)
        xr = despike(np.nan_to_num(x))
        tail0 = i_stop - max(_window_samples(t, 0.2), (i_stop - i_peak) // 5)
        tail = [xr[max(i_peak, tail0):i_stop]]
        still = np.flatnonzero(ws[i_stop:] > w_end)   # standstill after the end, if any
        rest = xr[i_stop: i_stop + (int(still[0]) if still.size else ws.size - i_stop)]
        if w_end <= 0.5 and rest.size > _window_samples(t, 0.2):
            tail.append(rest)
        ref = np.concatenate(tail)
        zero = float(np.median(ref))
        sigma = max(_noise_std(r) for r in tail)
        w = _window_samples(t, window)
        thr = max(n_sigma * sigma / np.sqrt(w), resolution(ref), 1e-6 * max(1.0, abs(zero)))
        dev = _smooth_abs(t, x - zero, window)
        on = np.flatnonzero(dev[start:i_stop] > thr)
        if on.size == 0:
            raise ComputationError(f"no release found: the torque never falls after the top "
                                   f"speed ({top}): {channel} stays at {zero:.3g} N·m "
                                   "throughout")
        i0 = start + int(on[-1]) + 1
        if i0 >= i_stop - 1:
            raise ComputationError(f"no release found: the torque never falls to its zero "
                                   f"level ({zero:.3g} ± {thr:.2g} N·m) after the top speed "
                                   f"({top})")
        # The running mean lags a step by up to half its window: go back to the last raw
        # sample (Hampel-filtered against spikes) off the zero level by more than the noise.
        lo = max(start, i0 - w)
        raw_thr = max(thr, n_sigma * sigma)
        above = np.flatnonzero(np.abs(xr[lo:i0 + 1] - zero) > raw_thr)
        if above.size:
            i0 = lo + int(above[-1]) + 1
        how = (f"{channel} falls to its zero level {zero:.3g} N·m (threshold ±{thr:.2g} N·m, "
               f"{n_sigma:g} σ of the smoothed noise {sigma:.2g} N·m measured after the release"
               f"{' and at standstill' if len(tail) > 1 else ''})")
        return Release(int(i0), "torque", how)
    if friction is None:
        fall = np.flatnonzero(ws[i_peak:i_stop] < ws[i_peak] - drop)
        if fall.size == 0:
            raise ComputationError(f"no release found: the speed never falls below its maximum "
                                   f"{top}")
        return Release(i_peak + int(fall[0]), "speed",
                       f"speed falls {drop:g} rad/s below its top")
    span = 0.5
    r = _deceleration_ratio(t, ws, friction, span)
    seg = slice(i_peak, i_stop)
    wseg = ws[seg]
    lo_w = w_end + 0.1 * (ws[i_peak] - w_end)
    hi_w = w_end + 0.5 * (ws[i_peak] - w_end)
    ref = r[seg][(wseg >= lo_w) & (wseg <= hi_w) & np.isfinite(r[seg])]
    if ref.size < 10 or not np.median(ref) > 0.0:
        raise ComputationError(f"no release found: the speed never decelerates freely after "
                               f"the top speed ({top})")
    r_free = float(np.median(ref))
    bad = ~(np.abs(r[seg] / r_free - 1.0) <= ratio_tol)
    bad &= wseg > lo_w      # the last tenth of the speed range is free by definition
    off = np.flatnonzero(bad)
    i0 = i_peak + (int(off[-1]) + 1 if off.size else 0) + _window_samples(t, span) // 2
    if i0 >= i_stop - 1:
        raise ComputationError(f"no release found: the deceleration never becomes the "
                               f"friction-only one after the top speed ({top})")
    how = (f"speed: from here the deceleration is the friction-only one "
           f"(−dω/dt / τ_f(ω) within {100 * ratio_tol:g} % of 1/{1.0 / r_free:.4g} kg·m²)")
    return Release(int(i0), "speed", how)


def find_end(t, omega_s, i0: int, omega_end: float) -> tuple[float, int]:
    """First crossing of ``omega_end`` by the smoothed speed after sample ``i0``.

    Parameters
    ----------
    t : array_like
        Sample times [s].
    omega_s : array_like
        Smoothed speed [rad/s].
    i0 : int
        First sample of the free deceleration.
    omega_end : float
        End speed [rad/s].

    Returns
    -------
    T : float
        Crossing time, interpolated between samples [s].
    index : int
        First sample at or below ``omega_end``.

    Raises
    ------
    ComputationError
        The speed never reaches ``omega_end``.
    """
    t = np.asarray(t, dtype=float)
    ws = np.asarray(omega_s, dtype=float)
    below = np.flatnonzero(ws[i0:] <= omega_end)
    if below.size == 0:
        low = float(np.nanmin(ws[i0:])) if ws.size > i0 else float("nan")
        raise ComputationError(f"the coast-down never reaches the end speed {omega_end:.4g} rad/s "
                               f"(lowest {low:.4g} rad/s)")
    k = i0 + int(below[0])
    if k == i0:
        return float(t[k]), k
    w1, w2 = ws[k - 1], ws[k]
    frac = (w1 - omega_end) / (w1 - w2) if w1 != w2 else 1.0
    return float(t[k - 1] + frac * (t[k] - t[k - 1])), k
