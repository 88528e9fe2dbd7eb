"""Rotational inertia from coast-down tests: eq. (11) and a trajectory fit as a cross-check.

A coast-down (SPEC §3.3, paper §4.1) brings a drivetrain to speed, removes the drive torque at
``T0`` and lets friction alone decelerate it, to standstill (hydraulic setup) or past
``omega_end`` = 35 rad/s (emulator setup, where the AF-PMSM's cogging torque would disturb the
end). With no hydraulic or machine torque, eq. (7) reduces to ``J·dω/dt = −τ_f(ω)`` and its
integral from ``T0`` to ``T`` is eq. (11)::

    J·[ω(T0) − ω(T)] = ∫_{T0}^{T} τ_f(ω(t)) dt

:func:`analyse_coastdown` finds ``T0`` and ``T``, evaluates eq. (11) with a given friction model
(:class:`rptcal.friction.LinearFriction` or :class:`rptcal.friction.FrictionTable`) and fits the
measured ``ω(t)`` with the simulated deceleration as a cross-check (``J_fit``).

The fit needs one simulation only: ``dω/dt = −τ_f(ω)/J`` is autonomous and scales with ``J``,
so every trajectory is ``ω(t) = W(s0 + (t − T0)/J)`` with ``W`` the deceleration of a unit inertia,
integrated once with :func:`rptcal.integrator.integrate`; the fit adjusts ``J`` and the start
``s0`` (i.e. ``ω(T0)``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.optimize import least_squares

from rptcal.errors import ComputationError, InputError
from rptcal.integrator import integrate
from rptcal.plateaus import despike, resolution, window_ok

__all__ = [
    "Coastdown",
    "smooth_speed",
    "Release",
    "find_coastdowns",
    "find_release",
    "find_end",
    "inertia_eq11",
    "unit_trajectory",
    "fit_coastdown",
    "coastdown_trajectory",
    "analyse_coastdown",
    "analyse_coastdowns",
    "coastdown_quality",
    "RMSE_RATIO_LIMITS",
    "J_DIFF_LIMITS",
    "START_DEV_LIMITS",
    "TorqueStepInertia",
    "torque_step_inertia",
    "DriveResidual",
    "drive_residual",
]

FrictionModel = Callable[[object], object]

#: Most samples of a coast-down used by the trajectory fit (evenly decimated).
_FIT_POINTS = 4000
#: Most points of the decimated curves kept for plotting.
_PLOT_POINTS = 3000


@dataclass(frozen=True)
class Coastdown:
    """The analysis of one coast-down.

    Attributes
    ----------
    T0 : float
        Start of the free deceleration used by eq. (11) [s].
    T : float
        End: the first crossing of the end speed (or standstill) [s].
    omega_T0, omega_T : float
        Speed at ``T0`` (a line fitted just after it, against encoder quantisation) and at ``T``
        (the smoothed speed) [rad/s].
    integral : float
        ``∫ τ_f dt`` from ``T0`` to ``T`` [N·m·s].
    J : float
        Inertia by eq. (11) [kg·m²].
    J_fit : float
        Inertia of the least-squares fit of the trajectory [kg·m²].
    omega0_fit : float
        Fitted speed at ``T0`` [rad/s].
    fit_rmse : float
        RMS speed residual of the trajectory fit [rad/s].
    release_by : str
        What marked the release: ``"torque"`` (the torque channel falls to its zero level),
        ``"speed"`` (the deceleration becomes the friction-only one) or ``"given"``.
    t_plot, omega_plot : numpy.ndarray
        The measured speed, decimated for plotting [s], [rad/s].
    t_model, omega_model, omega_model_fit : numpy.ndarray
        Model trajectories from ``T0`` to ``T``: with ``J`` from ``omega_T0``, and with ``J_fit``
        from ``omega0_fit`` [s], [rad/s].
    release_how : str
        The release criterion in words (zero level, noise and threshold, or the deceleration).
    noise : float
        Speed noise level over the free deceleration: robust std of the raw speed about its
        running mean [rad/s].
    J_fit_std : float
        Standard error of ``J_fit`` from the fit (residual variance × the Jacobian) [kg·m²].
    J_u : float
        Standard uncertainty of ``J`` from the speed at ``T0`` and ``T`` and, when given, the
        friction coefficients' standard errors [kg·m²].
    start_dev : float
        Relative deviation of the deceleration ratio ``−(dω/dt)/τ_f(ω)`` over the first second
        after ``T0`` from its value over the lower half of the speeds (0 for a free
        deceleration from ``T0`` on; −1 in a hold) [-].
    """

    T0: float
    T: float
    omega_T0: float
    omega_T: float
    integral: float
    J: float
    J_fit: float
    omega0_fit: float
    fit_rmse: float
    release_by: str
    t_plot: np.ndarray
    omega_plot: np.ndarray
    t_model: np.ndarray
    omega_model: np.ndarray
    omega_model_fit: np.ndarray
    release_how: str = ""
    noise: float = float("nan")
    J_fit_std: float = float("nan")
    J_u: float = float("nan")
    start_dev: float = float("nan")

    @property
    def rmse_ratio(self) -> float:
        """Trajectory-fit RMS over the speed noise level [-] (about 1 for a good fit)."""
        return self.fit_rmse / self.noise if self.noise > 0.0 else float("inf")

    @property
    def J_diff(self) -> float:
        """Relative difference ``(J_fit − J)/J`` of the two estimates [-]."""
        return (self.J_fit - self.J) / self.J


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
    return ndimage.uniform_filter1d(w, size=_window_samples(t, window), mode="nearest")


def _smooth_abs(t: np.ndarray, x: np.ndarray, window: float) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    bad = ~np.isfinite(x)
    if bad.any():
        x = np.where(bad, 0.0, x)
    if x.size >= 5:
        x = ndimage.median_filter(x, size=5, mode="nearest")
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


def _local_value(t: np.ndarray, w: np.ndarray, at: float, lo: float, hi: float) -> float:
    """Value at ``at`` of a straight line fitted to the samples in ``[lo, hi]``."""
    sel = (t >= lo) & (t <= hi) & np.isfinite(w)
    if np.count_nonzero(sel) < 3:
        return float(np.interp(at, t[np.isfinite(w)], w[np.isfinite(w)]))
    tt = t[sel] - at
    coef = np.polyfit(tt, w[sel], 1)
    return float(coef[1])


def inertia_eq11(t, omega, friction: FrictionModel, T0: float, T: float, *,
                 omega_T0: float | None = None, omega_T: float | None = None
                 ) -> tuple[float, float]:
    """Inertia by eq. (11): ``J = ∫_{T0}^{T} τ_f(ω) dt / (ω(T0) − ω(T))``.

    Parameters
    ----------
    t : array_like
        Sample times [s].
    omega : array_like
        Speed during the free deceleration (smoothed if noisy) [rad/s].
    friction : callable
        ``tau_f = friction(omega)`` for arrays, positive braking [N·m].
    T0, T : float
        Start and end of the free deceleration, ``T0 < T`` [s].
    omega_T0, omega_T : float or None
        Speed at ``T0`` and ``T``; interpolated from ``omega`` when not given [rad/s].

    Returns
    -------
    J : float
        Inertia [kg·m²].
    integral : float
        ``∫ τ_f dt`` (trapezoidal rule) [N·m·s].

    Raises
    ------
    ComputationError
        ``T <= T0``, or the speed did not fall (``ω(T0) <= ω(T)``).

    Examples
    --------
    A linear coast-down under constant friction β: ω = ω0 − β·t/J.

    >>> t = np.linspace(0.0, 10.0, 1001)
    >>> J, _ = inertia_eq11(t, 100.0 - 2.0 * t / 0.5, lambda w: 2.0 + 0.0 * w, 0.0, 10.0)
    >>> round(J, 9)
    0.5
    """
    t = np.asarray(t, dtype=float)
    w = np.asarray(omega, dtype=float)
    if not T > T0:
        raise ComputationError(f"eq. (11): end T={T:.6g} s is not after the start T0={T0:.6g} s")
    inside = (t > T0) & (t < T)
    w0 = float(np.interp(T0, t, w)) if omega_T0 is None else float(omega_T0)
    w1 = float(np.interp(T, t, w)) if omega_T is None else float(omega_T)
    tt = np.concatenate(([T0], t[inside], [T]))
    ww = np.concatenate(([w0], w[inside], [w1]))
    integral = float(np.trapezoid(np.asarray(friction(ww), dtype=float), tt))
    if not w0 > w1:
        raise ComputationError(f"eq. (11): the speed did not fall between T0 and T "
                               f"({w0:.4g} → {w1:.4g} rad/s)")
    return integral / (w0 - w1), integral


def unit_trajectory(friction: FrictionModel, omega_top: float, omega_bottom: float,
                    n_steps: int = 4000) -> tuple[np.ndarray, np.ndarray]:
    """Deceleration ``W(s)`` of a unit inertia, ``dW/ds = −τ_f(W)``, from ``omega_top`` down.

    Integrated with :func:`rptcal.integrator.integrate` (RK4) on a uniform grid long enough to
    reach ``omega_bottom``.

    Parameters
    ----------
    friction : callable
        ``tau_f = friction(omega)``, positive on ``[omega_bottom, omega_top]`` [N·m].
    omega_top : float
        Initial speed [rad/s].
    omega_bottom : float
        Lowest speed needed, ``0 < omega_bottom < omega_top`` [rad/s].
    n_steps : int
        Integration steps.

    Returns
    -------
    s : numpy.ndarray
        Scaled time ``t/J`` [s/(kg·m²)].
    W : numpy.ndarray
        Speed, strictly decreasing, ending at or below ``omega_bottom`` [rad/s].

    Raises
    ------
    ComputationError
        The friction is not positive over the speed range (the drivetrain would not decelerate).
    """
    grid = np.linspace(omega_bottom, omega_top, 2001)
    tf = np.asarray(friction(grid), dtype=float)
    if not (np.isfinite(tf).all() and tf.min() > 0.0):
        bad = grid[np.argmin(np.where(np.isfinite(tf), tf, -np.inf))]
        raise ComputationError(f"the friction model is not positive at {bad:.4g} rad/s "
                               f"({omega_bottom:.4g}..{omega_top:.4g} rad/s needed): "
                               "the drivetrain would not decelerate")
    s_total = float(np.trapezoid(1.0 / tf, grid))
    s = np.linspace(0.0, 1.05 * s_total, n_steps + 1)

    def rhs(_s: float, x: np.ndarray) -> np.ndarray:
        return np.array([-friction(float(x[0]))])

    W = integrate(rhs, np.array([omega_top]), s)[:, 0]
    below = np.flatnonzero(W <= omega_bottom)
    end = int(below[0]) + 1 if below.size else W.size
    s, W = s[:end], W[:end]
    if not np.all(np.diff(W) < 0.0):
        raise ComputationError("the simulated coast-down is not strictly decreasing")
    return s, W


def _w_of_s(s_grid: np.ndarray, W: np.ndarray, s: np.ndarray) -> np.ndarray:
    return np.interp(s, s_grid, W)


def _s_of_w(s_grid: np.ndarray, W: np.ndarray, w: float) -> float:
    return float(np.interp(w, W[::-1], s_grid[::-1]))


def coastdown_trajectory(t, friction: FrictionModel, J: float, omega0: float, T0: float
                         ) -> np.ndarray:
    """Simulated free deceleration ``J·dω/dt = −τ_f(ω)`` from ``omega0`` at ``T0``.

    Parameters
    ----------
    t : array_like
        Times at which the speed is wanted, ``>= T0`` [s].
    friction : callable
        Friction model [N·m].
    J : float
        Inertia [kg·m²].
    omega0 : float
        Speed at ``T0`` [rad/s].
    T0 : float
        Start [s].

    Returns
    -------
    numpy.ndarray
        Speed at ``t``; constant at the lowest simulated speed after it is reached [rad/s].
    """
    t = np.asarray(t, dtype=float)
    s_grid, W = unit_trajectory(friction, omega0, max(1e-3, 0.01 * omega0))
    return _w_of_s(s_grid, W, (t - T0) / J)


def fit_coastdown(t, omega, friction: FrictionModel, T0: float, *, J0: float, omega0: float,
                  omega_bottom: float) -> tuple[float, float, float]:
    """Least-squares fit of ``J`` and ``ω(T0)`` to a measured free deceleration.

    Parameters
    ----------
    t : array_like
        Sample times of the free deceleration, ``>= T0`` [s].
    omega : array_like
        Measured speed at ``t`` [rad/s].
    friction : callable
        Friction model of the same setup [N·m].
    T0 : float
        Start of the free deceleration [s].
    J0 : float
        Initial guess of the inertia (e.g. eq. 11) [kg·m²].
    omega0 : float
        Initial guess of ``ω(T0)`` [rad/s].
    omega_bottom : float
        Lowest speed in the data (positive) [rad/s].

    Returns
    -------
    J_fit : float
        Fitted inertia [kg·m²].
    omega0_fit : float
        Fitted speed at ``T0`` [rad/s].
    rmse : float
        RMS speed residual [rad/s].
    """
    t = np.asarray(t, dtype=float)
    w = np.asarray(omega, dtype=float)
    ok = np.isfinite(w)
    t, w = t[ok], w[ok]
    top = 1.05 * max(omega0, float(w.max()))
    bottom = max(0.5 * omega_bottom, 1e-3 * top)
    s_grid, W = unit_trajectory(friction, top, bottom)
    return _fit_unit(s_grid, W, t, w, T0, J0, omega0)


def _fit_unit(s_grid: np.ndarray, W: np.ndarray, t: np.ndarray, w: np.ndarray, T0: float,
              J0: float, omega0: float, with_std: bool = False):
    """:func:`fit_coastdown` on a precomputed unit trajectory (``with_std``: also the standard
    error of ``J_fit`` from the residual variance and the Jacobian at the solution)."""
    s0 = _s_of_w(s_grid, W, omega0)
    dt = t - T0

    def residual(p: np.ndarray) -> np.ndarray:
        return _w_of_s(s_grid, W, p[1] + dt / p[0]) - w

    sol = least_squares(residual, np.array([J0, s0]), bounds=([1e-9, 0.0], [np.inf, s_grid[-1]]),
                        x_scale=np.array([J0, max(s0, 1e-3 * s_grid[-1])]), method="trf")
    J_fit, s_fit = float(sol.x[0]), float(sol.x[1])
    rmse = float(np.sqrt(np.mean(sol.fun ** 2)))
    w0_fit = float(_w_of_s(s_grid, W, np.array([s_fit]))[0])
    if not with_std:
        return J_fit, w0_fit, rmse
    J_std = float("nan")
    jac = np.asarray(sol.jac, dtype=float)
    if jac.shape[0] > 2:
        s2 = float(np.sum(sol.fun ** 2)) / (jac.shape[0] - 2)
        try:
            J_std = float(np.sqrt(max(s2 * np.linalg.inv(jac.T @ jac)[0, 0], 0.0)))
        except np.linalg.LinAlgError:
            pass
    return J_fit, w0_fit, rmse, J_std


def _decimate(n: int, most: int) -> slice:
    return slice(None, None, max(1, int(np.ceil(n / most))))


def analyse_coastdowns(t, omega, friction: FrictionModel, *, torque=None,
                       omega_end: float = 0.0, t0: float | None = None, window: float = 0.05,
                       delay: float = 0.01, fit_span: float = 0.2,
                       friction_u: FrictionModel | None = None,
                       channel: str = "the torque") -> list[Coastdown]:
    """Every coast-down of a log (:func:`find_coastdowns`), each analysed as by
    :func:`analyse_coastdown`.

    Parameters
    ----------
    t, omega, friction, torque, omega_end, window, delay, fit_span
        As for :func:`analyse_coastdown`.
    t0 : float or None
        Given start of the free deceleration of the coast-down whose part of the log holds it
        (the others are detected) [s].
    friction_u : callable or None
        Standard uncertainty of the friction torque, ``u(omega)`` [N·m], taken as fully
        correlated along a coast-down (it comes from the same few coefficients) for ``J_u``.
    channel : str
        Name of the torque channel, for the release description.

    Returns
    -------
    list of Coastdown
        In time order.

    Raises
    ------
    ComputationError
        No coast-down (the speed never falls through the end speed), no release, or the
        friction model cannot decelerate.
    InputError
        ``t0`` outside the log.
    """
    t = np.asarray(t, dtype=float)
    w = np.asarray(omega, dtype=float)
    ws = smooth_speed(t, w, window)
    w_end = max(float(omega_end), 0.5)
    finite = ws[np.isfinite(ws)]
    if finite.size and not w_end < float(finite.max()):
        raise ComputationError(f"the end speed {w_end:.4g} rad/s (--omega-end) is not below the "
                               f"start speed {float(finite.max()):.4g} rad/s of the coast-down; "
                               "give an end speed below it")
    if t0 is not None and not (t[0] <= float(t0) < t[-1]):
        raise InputError(f"--t0 {float(t0):.6g} s is outside the log ({t[0]:.6g}..{t[-1]:.6g} s)")
    segments = find_coastdowns(t, ws, w_end, window=window)
    if not segments:
        if torque is not None and t0 is None:   # a drive that never lets go says so first
            find_release(t, ws, torque, window=window, omega_end=w_end, channel=channel)
        low = float(np.nanmin(ws)) if ws.size else float("nan")
        raise ComputationError(f"the coast-down never reaches the end speed {w_end:.4g} rad/s "
                               f"(lowest {low:.4g} rad/s)")
    out = []
    for k, seg in enumerate(segments):
        nxt = segments[k + 1][0] if k + 1 < len(segments) else t.size
        given = t0 is not None and t[seg[0]] <= float(t0) < t[min(seg[2], t.size - 1)]
        if t0 is not None and len(segments) == 1:
            given = True
        out.append(_analyse_segment(t, w, ws, friction, seg, nxt, torque=torque, w_end=w_end,
                                    t0=float(t0) if given else None, window=window, delay=delay,
                                    fit_span=fit_span, friction_u=friction_u, channel=channel))
    return out


def analyse_coastdown(t, omega, friction: FrictionModel, *, torque=None, omega_end: float = 0.0,
                      t0: float | None = None, window: float = 0.05, delay: float = 0.01,
                      fit_span: float = 0.2, friction_u: FrictionModel | None = None,
                      channel: str = "the torque") -> Coastdown:
    """Find the release and the end of a coast-down, and its inertia by eq. (11) and by a fit.

    The first coast-down of the log (:func:`analyse_coastdowns` gives them all).

    Parameters
    ----------
    t : array_like
        Sample times, strictly increasing [s].
    omega : array_like
        Speed of the drivetrain (encoder) [rad/s].
    friction : callable
        Friction model of the same setup, ``tau_f = friction(omega)`` [N·m].
    torque : array_like or None
        Drive torque setpoint (preferred) or sensor torque, for the release (:func:`find_release`)
        [N·m]; without it the release is taken from the deceleration.
    omega_end : float
        End speed: 35 rad/s for the emulator setup; 0 means standstill, taken as the smoothed
        speed falling to 0.5 rad/s [rad/s].
    t0 : float or None
        Start of the free deceleration given by the user (overrides the detection) [s].
    window : float
        Smoothing length of speed and torque [s].
    delay : float
        Time after a release found on the torque at which eq. (11) starts, so the decaying
        drive torque is left out [s].
    fit_span : float
        Length of the line fit after ``T0`` that gives ``ω(T0)`` [s]; ``ω(T)`` is the smoothed
        speed at ``T``.
    friction_u : callable or None
        Standard uncertainty of the friction torque ``u(omega)`` [N·m] (for ``J_u``).
    channel : str
        Name of the torque channel, for the release description.

    Returns
    -------
    Coastdown
        The analysis.

    Raises
    ------
    ComputationError
        No release, the end speed is never reached, or the friction model cannot decelerate.
    InputError
        ``t0`` outside the log.
    """
    return analyse_coastdowns(t, omega, friction, torque=torque, omega_end=omega_end, t0=t0,
                              window=window, delay=delay, fit_span=fit_span,
                              friction_u=friction_u, channel=channel)[0]


def _analyse_segment(t: np.ndarray, w: np.ndarray, ws: np.ndarray, friction: FrictionModel,
                     seg: tuple[int, int, int], nxt: int, *, torque, w_end: float,
                     t0: float | None, window: float, delay: float, fit_span: float,
                     friction_u: FrictionModel | None, channel: str) -> Coastdown:
    """One coast-down of a log: its part ``seg`` (:func:`find_coastdowns`)."""
    if t0 is None:
        rel = find_release(t, ws, torque, window=window, omega_end=w_end, friction=friction,
                           segment=seg, channel=channel)
        T0 = float(t[rel.index]) + (delay if rel.by == "torque" else 0.0)
        by, how = rel.by, rel.how
    else:
        T0, by, how = float(t0), "given", "given (--t0)"
    i0 = int(np.searchsorted(t, T0, side="left"))
    if i0 >= t.size - 2:
        raise ComputationError(f"no free deceleration after the release at t={T0:.6g} s")
    w_T0 = _local_value(t, w, T0, T0, T0 + fit_span)
    if not w_T0 > w_end:
        raise ComputationError(f"the speed at the release ({w_T0:.4g} rad/s at t={T0:.6g} s) is "
                               f"not above the end speed {w_end:.4g} rad/s")
    T, i_end = find_end(t, ws, i0, w_end)
    w_T = float(np.interp(T, t, ws))
    J, integral = inertia_eq11(t, ws, friction, T0, T, omega_T0=w_T0, omega_T=w_T)
    if not (np.isfinite(J) and J > 0.0):
        raise ComputationError(f"eq. (11) gives a non-positive inertia ({J:.4g} kg·m²)")

    sl = slice(i0, i_end + 1)
    ts, wm = t[sl], w[sl]
    ok = np.isfinite(wm)
    noise = float(1.4826 * np.median(np.abs((wm - ws[sl])[ok])))
    ts, wm = ts[ok], wm[ok]
    dec = _decimate(ts.size, _FIT_POINTS)
    s_grid, W = unit_trajectory(friction, 1.05 * max(w_T0, float(wm.max())), 0.5 * w_end)
    J_fit, w0_fit, rmse, J_fit_std = _fit_unit(s_grid, W, ts[dec], wm[dec], T0, J, w_T0,
                                               with_std=True)
    # J's uncertainty: ω(T0) from the line fit, ω(T) from the running mean, and the friction
    n0 = max(1, _window_samples(t, fit_span))
    u_dw = noise * np.sqrt(4.0 / n0 + 1.0 / _window_samples(t, window))
    dw = w_T0 - w_T
    u_int = 0.0
    if friction_u is not None:
        inside = (t > T0) & (t < T)
        tt = np.concatenate(([T0], t[inside], [T]))
        wt = np.concatenate(([w_T0], ws[inside], [w_T]))
        u_int = float(np.trapezoid(np.abs(np.asarray(friction_u(wt), dtype=float)), tt))
    J_u = float(np.hypot(u_int / dw, J * u_dw / dw))
    # is the deceleration the free one right from T0?
    span = 0.5
    lo = max(0, i0 - _window_samples(t, span))
    r = _deceleration_ratio(t[lo:i_end + 1], ws[lo:i_end + 1], friction, span)
    tr, wr = t[lo:i_end + 1], ws[lo:i_end + 1]
    band = (tr >= T0) & (wr >= w_end + 0.1 * (w_T0 - w_end)) & (wr <= w_end + 0.5 * (w_T0 - w_end))
    first = (tr >= T0 + 0.5 * span) & (tr <= T0 + 0.5 * span + 1.0)
    start_dev = float("nan")
    if np.isfinite(r[band]).sum() >= 10 and np.isfinite(r[first]).sum() >= 10:
        start_dev = float(np.nanmedian(r[first]) / np.nanmedian(r[band]) - 1.0)

    t_model = np.linspace(T0, T, min(_PLOT_POINTS, max(2, ts.size)))
    omega_model = _w_of_s(s_grid, W, _s_of_w(s_grid, W, w_T0) + (t_model - T0) / J)
    omega_model_fit = _w_of_s(s_grid, W, _s_of_w(s_grid, W, w0_fit) + (t_model - T0) / J_fit)
    part = slice(seg[0], nxt)
    tp, wp = t[part], w[part]
    pd_ = _decimate(tp.size, _PLOT_POINTS)
    return Coastdown(T0=T0, T=T, omega_T0=w_T0, omega_T=w_T, integral=integral, J=J,
                     J_fit=J_fit, omega0_fit=w0_fit, fit_rmse=rmse, release_by=by,
                     t_plot=tp[pd_].copy(), omega_plot=wp[pd_].copy(), t_model=t_model,
                     omega_model=omega_model, omega_model_fit=omega_model_fit,
                     release_how=how, noise=noise, J_fit_std=J_fit_std, J_u=J_u,
                     start_dev=start_dev)


#: Trajectory-fit RMS over the speed noise level above which a fit is marginal / bad [-].
RMSE_RATIO_LIMITS = (1.3, 2.0)
#: Relative difference of J_fit and eq. (11) J above which they are marginal / bad [-].
J_DIFF_LIMITS = (0.005, 0.02)
#: Deviation of the deceleration just after T0 from the friction-only one: marginal / bad [-].
START_DEV_LIMITS = (0.04, 0.12)


def coastdown_quality(cd: Coastdown) -> tuple[str, list[str]]:
    """Fit-quality gate of one coast-down: ``"good"``, ``"marginal"`` or ``"bad"`` and why.

    Three checks, each against what a correct analysis gives:

    * the deceleration in the first second after ``T0`` against the friction-only one
      (:attr:`Coastdown.start_dev`): a hold is −100 %, a torque ramp tens of %; a correct
      release with a friction model within 1 % stays within a few % (limits
      :data:`START_DEV_LIMITS`);

    * the trajectory fit's residual RMS against the speed noise level (:attr:`Coastdown.noise`):
      a free deceleration with the right friction leaves only the encoder noise, a ratio of
      1.0–1.1; a release taken in a hold or a driven ramp, or a wrong friction model, leaves a
      misfit of rad/s (limits :data:`RMSE_RATIO_LIMITS`);
    * eq. (11) J against the fit's J_fit: they weigh the deceleration differently (eq. 11 by the
      end points, the fit by the whole curve) and agree to ≤ 0.1 % on a correct coast-down
      (limits :data:`J_DIFF_LIMITS`).

    Parameters
    ----------
    cd : Coastdown
        The analysis.

    Returns
    -------
    level : str
        The worst of the checks.
    reasons : list of str
        What is off, one sentence per failed check (empty when good).
    """
    level, reasons = 0, []
    ratio = cd.rmse_ratio
    dev = cd.start_dev if np.isfinite(cd.start_dev) else 0.0
    for value, limits, text in (
            (abs(dev), START_DEV_LIMITS,
             f"the deceleration in the first second after T0 = {cd.T0:.4g} s is "
             f"{100 * dev:+.1f} % off the friction-only one (release too early?)"),
            (ratio, RMSE_RATIO_LIMITS,
             f"trajectory fit RMS {cd.fit_rmse:.3g} rad/s is {ratio:.2f} × the speed noise "
             f"{cd.noise:.2g} rad/s"),
            (abs(cd.J_diff), J_DIFF_LIMITS,
             f"J_fit {cd.J_fit:.5g} and eq. (11) J {cd.J:.5g} kg·m² differ by "
             f"{100 * cd.J_diff:+.2f} %")):
        k = 2 if not value <= limits[1] else 1 if value > limits[0] else 0
        if k:
            reasons.append(f"{text} (limit {limits[k - 1]:g})")
        level = max(level, k)
    return ("good", "marginal", "bad")[level], reasons


@dataclass(frozen=True)
class TorqueStepInertia:
    """Inertia from torque-step acceleration tests, ``J = Δτ / Δ(dω/dt)`` per step.

    Attributes
    ----------
    J : float
        Mean over the steps [kg·m²] (NaN without a usable step).
    J_u : float
        Its standard uncertainty: the step-to-step spread over √n (NaN with one step) [kg·m²].
    n_steps : int
        Steps used.
    J_steps : numpy.ndarray
        Inertia of each step [kg·m²].
    t_steps : numpy.ndarray
        Time of each step [s].
    """

    J: float
    J_u: float
    n_steps: int
    J_steps: np.ndarray
    t_steps: np.ndarray


def torque_step_inertia(t, omega, torque, *, guard: float = 0.05, span: float = 0.4,
                        min_step: float | None = None, steady: float = 0.1
                        ) -> TorqueStepInertia:
    """Inertia from steps of the drive torque while the drivetrain runs free of speed control.

    Just before and just after a step at ``ts`` the speed is the same, so is the friction —
    whatever its model: ``J·a(ts⁻) = τ⁻ − τ_f(ω(ts))`` and ``J·a(ts⁺) = τ⁺ − τ_f(ω(ts))``, hence
    ``J = (τ⁺ − τ⁻)/(a(ts⁺) − a(ts⁻))`` with the friction cancelling and a constant sensor
    offset too. ``a(ts±)``: the second derivative at ``ts`` of a cubic fitted to the angle (the
    integrated encoder speed, whose quantisation does not accumulate) over ``span`` on each
    side, ``guard`` away from the step (the drive's torque lag); ``τ±``: the mean torque over the
    same windows. A step counts only where the torque is steady on both sides (its standard
    deviation in each window at most ``steady`` × the step: a step is not a speed controller
    starting a ramp) and both windows are complete (:func:`rptcal.plateaus.window_ok`); torque
    outliers are replaced first (:func:`rptcal.plateaus.despike`), as in
    :func:`rptcal.friction.step_inertia`. With 3 steps or more, a step whose J lies beyond 5
    robust standard deviations (at least 2 %) of the steps' median is left out.

    Parameters
    ----------
    t : array_like
        Time, strictly increasing [s].
    omega : array_like
        Encoder speed [rad/s].
    torque : array_like
        The torque acting on the drivetrain from the drive: the hydraulic setup's sensor
        (between the air gap and the runner drivetrain), or a setpoint the drive follows
        exactly [N·m].
    guard : float
        Time left out on each side of a step [s].
    span : float
        Length of each fit window [s].
    min_step : float or None
        Smallest torque step used; default 20 × the torque noise of the 20-ms mean, at least
        1 % of the largest step [N·m].
    steady : float
        Largest torque standard deviation in a window, relative to the step [-].

    Returns
    -------
    TorqueStepInertia
    """
    t = np.asarray(t, dtype=float)
    w = np.asarray(omega, dtype=float)
    x = despike(np.nan_to_num(np.asarray(torque, dtype=float)))
    n = t.size
    empty = TorqueStepInertia(float("nan"), float("nan"), 0, np.empty(0), np.empty(0))
    if n < 10:
        return empty
    dt = float(np.median(np.diff(t)))
    theta = np.concatenate(([0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))))
    m = max(1, int(round(0.02 / dt)))
    xs = ndimage.uniform_filter1d(x, size=m, mode="nearest")
    d = np.zeros(n)
    d[m:n - m] = xs[2 * m:] - xs[:n - 2 * m]
    sigma = _noise_std(x) / np.sqrt(m)
    big = float(np.max(np.abs(d)))
    thr = max(20.0 * sigma, 0.01 * big) if min_step is None else float(min_step)
    if not big > thr:
        return empty
    # step times: the peaks of |d| above the threshold, one per stretch
    above = np.abs(d) > thr
    edges = np.flatnonzero(np.diff(above.astype(np.int8)))
    starts, stops = edges[::2] + 1, edges[1::2] + 1
    steps = [int(a + np.argmax(np.abs(d[a:b]))) for a, b in zip(starts, stops, strict=False)]
    ng, ns = int(round(guard / dt)), int(round(span / dt))
    J_k, t_k = [], []
    for k, i in enumerate(steps):
        lo, hi = i - ng - ns, i + ng + ns
        if lo < 0 or hi >= n:
            continue
        if (k > 0 and steps[k - 1] > lo - ng) or (k + 1 < len(steps) and steps[k + 1] < hi + ng):
            continue                                  # another step inside a window
        ts = t[i]
        acc, tau, sd = [], [], []
        for a, b in ((lo, i - ng), (i + ng, hi)):
            tt = t[a:b] - ts
            if not window_ok(t[a:b], w[a:b], dt=dt):
                break
            c = np.polyfit(tt, theta[a:b], 3)
            acc.append(2.0 * c[1])
            tau.append(float(np.mean(x[a:b])))
            sd.append(float(np.std(x[a:b])))
        if len(acc) != 2 or acc[1] == acc[0] or max(sd) > steady * abs(tau[1] - tau[0]):
            continue
        J = (tau[1] - tau[0]) / (acc[1] - acc[0])
        if np.isfinite(J) and J > 0.0:
            J_k.append(J)
            t_k.append(float(ts))
    if not J_k:
        return empty
    Js, ts_k = np.asarray(J_k), np.asarray(t_k)
    if Js.size >= 3:
        # a speed controller's smooth torque change can pass the step checks; its "J" is far
        # off the others: out beyond 5 robust standard deviations (at least 2 % of the median)
        med = float(np.median(Js))
        spread = 1.4826 * float(np.median(np.abs(Js - med)))
        keep = np.abs(Js - med) <= max(5.0 * spread, 0.02 * med)
        Js, ts_k = Js[keep], ts_k[keep]
    u = float(Js.std(ddof=1) / np.sqrt(Js.size)) if Js.size > 1 else float("nan")
    return TorqueStepInertia(float(Js.mean()), u, int(Js.size), Js, ts_k)


@dataclass(frozen=True)
class DriveResidual:
    """Torque left acting by an emulator drive during a coast-down (:func:`drive_residual`).

    Attributes
    ----------
    torque : float
        Median residual drive torque over the free deceleration, positive when it drives [N·m].
    u : float
        Its standard uncertainty (scatter over the deceleration, ``J_im`` and the IM friction)
        [N·m].
    J_effect : float
        What it does to eq. (11): ``J_eq11 − J_true = torque·(T − T0)/(ω(T0) − ω(T))``
        [kg·m²].
    """

    torque: float
    u: float
    J_effect: float


def drive_residual(t, omega, tau, T0: float, T: float, friction_im: FrictionModel,
                   J_im: float, *, u_J_im: float = 0.0, u_friction_im: float = 0.0,
                   span: float = 0.5, window: float = 0.05) -> DriveResidual:
    """The torque an emulator IM drive still applies during a coast-down, from its sensor.

    The sensor sits between the IM and the AF-PMSM (SPEC §3.3) and transmits
    ``τ_s = τ_IM − τ_f,IM(ω) − J_IM·dω/dt``, so the IM's own torque is
    ``τ_IM = τ_s + τ_f,IM(ω) + J_IM·dω/dt`` — zero for a drive that is switched off, its torque
    error ``e(0, ω)`` for one merely commanded to 0 N·m. The IM friction table of
    ``fit-friction --component im`` holds the sensor's zero offset with the same sign as the
    coast-down's sensor, so the offset cancels. ``dω/dt``: central differences of the smoothed
    speed over ``span``; the median over ``T0 + span`` … ``T`` is the estimate.

    Parameters
    ----------
    t : array_like
        Time [s].
    omega : array_like
        Encoder speed [rad/s].
    tau : array_like
        Sensor torque ``tauN`` of the coast-down [N·m].
    T0, T : float
        Start and end of the free deceleration [s].
    friction_im : callable
        The IM friction ``τ_f,IM(ω)`` as measured by ``fit-friction --component im`` [N·m].
    J_im : float
        Inertia of the IM side of the sensor [kg·m²].
    u_J_im : float
        Standard uncertainty of ``J_im`` [kg·m²].
    u_friction_im : float
        Standard uncertainty of the IM friction table [N·m].
    span : float
        Differentiation span [s].
    window : float
        Smoothing length of the speed [s].

    Returns
    -------
    DriveResidual
    """
    t = np.asarray(t, dtype=float)
    ws = smooth_speed(t, omega, window)
    x = despike(np.nan_to_num(np.asarray(tau, dtype=float)))
    m = max(1, _window_samples(t, span) // 2)
    i0, i1 = np.searchsorted(t, [T0 + span, T])
    i0, i1 = max(int(i0), m), min(int(i1), t.size - m)
    if i1 - i0 < 4 * m:
        return DriveResidual(float("nan"), float("nan"), float("nan"))
    idx = np.arange(i0, i1)
    a = (ws[idx + m] - ws[idx - m]) / (t[idx + m] - t[idx - m])
    r = x[idx] + np.asarray(friction_im(ws[idx]), dtype=float) + J_im * a
    res = float(np.median(r))
    n_eff = max(1.0, (t[i1 - 1] - t[i0]) / span)         # independent spans of the estimate
    scatter = 1.4826 * float(np.median(np.abs(r - res)))
    u = float(np.sqrt((scatter / np.sqrt(n_eff)) ** 2 + (u_J_im * float(np.median(a))) ** 2
                      + u_friction_im ** 2))
    w0 = float(np.interp(T0, t, ws))
    wT = float(np.interp(T, t, ws))
    effect = res * (T - T0) / (w0 - wT) if w0 > wT else float("nan")
    return DriveResidual(res, u, float(effect))
