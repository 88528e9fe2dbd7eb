"""The drive's torque lag T_d from the setpoint steps of a DTC-map log."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rptcal.plateaus.filters import running_median5

__all__ = ["DriveLag", "identify_drive_lag"]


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
    from scipy.optimize import minimize_scalar

    t = np.asarray(t, dtype=float)
    u = np.asarray(tau_set, dtype=float)
    y = np.asarray(tau, dtype=float)
    w = np.asarray(omega, dtype=float)
    nan = DriveLag(float("nan"), float("nan"), float("nan"), 0)
    if t.size < 10 or not np.all(np.isfinite(t)):
        return nan
    jumps = np.flatnonzero(np.abs(np.diff(u)) >= min_step) + 1
    spikes = np.abs(y - running_median5(np.nan_to_num(y))) > 5.0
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
