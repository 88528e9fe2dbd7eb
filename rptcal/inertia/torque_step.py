"""Inertia from torque steps, ``J = Δτ / Δ(dω/dt)``, independent of the friction model."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rptcal.inertia.signals import _noise_std
from rptcal.plateaus import despike, window_ok

__all__ = ["TorqueStepInertia", "torque_step_inertia"]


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
    from scipy import ndimage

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
