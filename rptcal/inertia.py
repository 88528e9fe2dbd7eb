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
from rptcal.plateaus import despike, resolution

__all__ = [
    "Coastdown",
    "smooth_speed",
    "find_release",
    "find_end",
    "inertia_eq11",
    "unit_trajectory",
    "fit_coastdown",
    "coastdown_trajectory",
    "analyse_coastdown",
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
        What marked the release: the torque channel's name, ``"speed"`` or ``"given"``.
    t_plot, omega_plot : numpy.ndarray
        The measured speed, decimated for plotting [s], [rad/s].
    t_model, omega_model, omega_model_fit : numpy.ndarray
        Model trajectories from ``T0`` to ``T``: with ``J`` from ``omega_T0``, and with ``J_fit``
        from ``omega0_fit`` [s], [rad/s].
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


def find_release(t, omega_s, torque=None, *, window: float = 0.05, off_fraction: float = 0.2,
                 drop: float = 0.3, omega_end: float = 0.0) -> tuple[int, str]:
    """Index of the release: where the drive torque falls to about zero before free deceleration.

    With a torque channel (setpoint or sensor) the release is the end of the last stretch in
    which the smoothed ``|torque|`` exceeds ``off_fraction`` × its level while holding the top
    speed, before the speed reaches ``omega_end``. Without one, it is the first sample after the
    top speed at which the smoothed speed has fallen ``drop`` below its maximum (eq. 11 holds on
    any part of the free deceleration, so starting a little late costs nothing).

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
    off_fraction : float
        Torque below this fraction of its level at the top speed counts as released [-].
    drop : float
        Speed drop below the maximum that marks free deceleration without a torque channel [rad/s].
    omega_end : float
        End speed of the coast-down [rad/s].

    Returns
    -------
    index : int
        First sample of the free deceleration.
    by : str
        ``"torque"`` or ``"speed"``.

    Raises
    ------
    ComputationError
        No release: the torque never falls to about zero after the top speed, or the speed never
        falls below its maximum.
    """
    t = np.asarray(t, dtype=float)
    ws = np.asarray(omega_s, dtype=float)
    # the top speed, away from the ends where the running mean extends the first/last sample
    edge = _window_samples(t, window)
    inner = ws[edge: ws.size - edge] if ws.size > 2 * edge + 1 else ws
    i_peak = int(np.nanargmax(inner)) + (edge if inner is not ws else 0)
    below = np.flatnonzero(ws[i_peak:] <= omega_end)
    i_stop = i_peak + int(below[0]) if below.size else ws.size
    if torque is not None:
        tau_s = _smooth_abs(t, torque, window)
        hold = tau_s[max(0, i_peak - _window_samples(t, 0.2)): i_peak + 1]
        level = float(np.median(hold))
        thr = off_fraction * level
        if not level > 0.0:
            raise ComputationError(f"no release found: the torque is about zero already at the "
                                   f"top speed ({ws[i_peak]:.4g} rad/s at t={t[i_peak]:.6g} s)")
        on = np.flatnonzero(tau_s[:i_stop] > thr)
        if on.size == 0 or on[-1] + 1 >= i_stop:
            raise ComputationError(f"no release found: the torque never falls to about zero "
                                   f"after the top speed ({ws[i_peak]:.4g} rad/s at "
                                   f"t={t[i_peak]:.6g} s)")
        i0 = int(on[-1]) + 1
        # The running mean lags a step by up to half its window: go back to the last raw
        # sample (Hampel-filtered against spikes) above the threshold.
        w = _window_samples(t, window)
        lo = max(0, i0 - w)
        raw = np.abs(despike(np.nan_to_num(np.asarray(torque, dtype=float)[lo:i0 + 1])))
        above = np.flatnonzero(raw > thr)
        if above.size:
            i0 = lo + int(above[-1]) + 1
        by = "torque"
    else:
        fall = np.flatnonzero(ws[i_peak:] < ws[i_peak] - drop)
        if fall.size == 0:
            raise ComputationError(f"no release found: the speed never falls below its maximum "
                                   f"{ws[i_peak]:.4g} rad/s (t={t[i_peak]:.6g} s)")
        i0 = i_peak + int(fall[0])
        by = "speed"
    return i0, by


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
              J0: float, omega0: float) -> tuple[float, float, float]:
    """:func:`fit_coastdown` on a precomputed unit trajectory."""
    s0 = _s_of_w(s_grid, W, omega0)
    dt = t - T0

    def residual(p: np.ndarray) -> np.ndarray:
        return _w_of_s(s_grid, W, p[1] + dt / p[0]) - w

    sol = least_squares(residual, np.array([J0, s0]), bounds=([1e-9, 0.0], [np.inf, s_grid[-1]]),
                        x_scale=np.array([J0, max(s0, 1e-3 * s_grid[-1])]), method="trf")
    J_fit, s_fit = float(sol.x[0]), float(sol.x[1])
    rmse = float(np.sqrt(np.mean(sol.fun ** 2)))
    return J_fit, float(_w_of_s(s_grid, W, np.array([s_fit]))[0]), rmse


def _decimate(n: int, most: int) -> slice:
    return slice(None, None, max(1, int(np.ceil(n / most))))


def analyse_coastdown(t, omega, friction: FrictionModel, *, torque=None, omega_end: float = 0.0,
                      t0: float | None = None, window: float = 0.05, delay: float = 0.01,
                      fit_span: float = 0.2, off_fraction: float = 0.2) -> Coastdown:
    """Find the release and the end of a coast-down, and its inertia by eq. (11) and by a fit.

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
        [N·m].
    omega_end : float
        End speed: 35 rad/s for the emulator setup; 0 means standstill, taken as the smoothed
        speed falling to 0.5 rad/s [rad/s].
    t0 : float or None
        Start of the free deceleration given by the user (overrides the detection) [s].
    window : float
        Smoothing length of speed and torque [s].
    delay : float
        Time after the detected release at which eq. (11) starts, so the decaying drive torque
        is left out [s].
    fit_span : float
        Length of the line fit after ``T0`` that gives ``ω(T0)`` [s]; ``ω(T)`` is the smoothed
        speed at ``T``.
    off_fraction : float
        See :func:`find_release` [-].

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
    t = np.asarray(t, dtype=float)
    w = np.asarray(omega, dtype=float)
    ws = smooth_speed(t, w, window)
    w_end = max(float(omega_end), 0.5)
    finite = ws[np.isfinite(ws)]
    if finite.size and not w_end < float(finite.max()):
        raise ComputationError(f"the end speed {w_end:.4g} rad/s (--omega-end) is not below the "
                               f"start speed {float(finite.max()):.4g} rad/s of the coast-down; "
                               "give an end speed below it")
    if t0 is None:
        i_rel, by = find_release(t, ws, torque, window=window, off_fraction=off_fraction,
                                 omega_end=w_end)
        T0 = float(t[i_rel]) + (delay if by == "torque" else 0.0)
    else:
        T0 = float(t0)
        by = "given"
        if not (t[0] <= T0 < t[-1]):
            raise InputError(f"--t0 {T0:.6g} s is outside the log ({t[0]:.6g}..{t[-1]:.6g} s)")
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

    seg = slice(i0, i_end + 1)
    ts, wm = t[seg], w[seg]
    ok = np.isfinite(wm)
    ts, wm = ts[ok], wm[ok]
    dec = _decimate(ts.size, _FIT_POINTS)
    s_grid, W = unit_trajectory(friction, 1.05 * max(w_T0, float(wm.max())), 0.5 * w_end)
    J_fit, w0_fit, rmse = _fit_unit(s_grid, W, ts[dec], wm[dec], T0, J, w_T0)

    t_model = np.linspace(T0, T, min(_PLOT_POINTS, max(2, ts.size)))
    omega_model = _w_of_s(s_grid, W, _s_of_w(s_grid, W, w_T0) + (t_model - T0) / J)
    omega_model_fit = _w_of_s(s_grid, W, _s_of_w(s_grid, W, w0_fit) + (t_model - T0) / J_fit)
    pd_ = _decimate(t.size, _PLOT_POINTS)
    return Coastdown(T0=T0, T=T, omega_T0=w_T0, omega_T=w_T, integral=integral, J=J,
                     J_fit=J_fit, omega0_fit=w0_fit, fit_rmse=rmse, release_by=by,
                     t_plot=t[pd_].copy(), omega_plot=w[pd_].copy(), t_model=t_model,
                     omega_model=omega_model, omega_model_fit=omega_model_fit)
