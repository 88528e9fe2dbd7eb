"""Inertia from one coast-down: eq. (11) and the trajectory fit as a cross-check (SPEC §4.2).

With no hydraulic or machine torque, eq. (7) reduces to ``J·dω/dt = −τ_f(ω)`` and its integral
from ``T0`` to ``T`` is eq. (11) (:func:`inertia_eq11`). :func:`analyse_coastdowns` finds every
coast-down of a log (:mod:`rptcal.inertia.release`), evaluates eq. (11) and fits the measured
``ω(t)`` with the simulated deceleration (:mod:`rptcal.inertia.trajectory`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rptcal.errors import ComputationError, InputError
from rptcal.inertia.eq11 import inertia_eq11
from rptcal.inertia.release import find_coastdowns, find_end, find_release
from rptcal.inertia.signals import FrictionModel, _deceleration_ratio, _window_samples, smooth_speed
from rptcal.inertia.trajectory import _fit_unit, _s_of_w, _w_of_s, unit_trajectory

__all__ = ["Coastdown", "inertia_eq11", "analyse_coastdown", "analyse_coastdowns"]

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



def _local_value(t: np.ndarray, w: np.ndarray, at: float, lo: float, hi: float) -> float:
    """Value at ``at`` of a straight line fitted to the samples in ``[lo, hi]``."""
    sel = (t >= lo) & (t <= hi) & np.isfinite(w)
    if np.count_nonzero(sel) < 3:
        return float(np.interp(at, t[np.isfinite(w)], w[np.isfinite(w)]))
    tt = t[sel] - at
    coef = np.polyfit(tt, w[sel], 1)
    return float(coef[1])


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
