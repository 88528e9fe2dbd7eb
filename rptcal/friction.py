"""Friction of a drivetrain: eq. (10), friction tables, and their identification from speed plateaus.

Two friction models, both callables ``tau_f = model(omega)`` that accept a float (fast scalar path
for the 1 ms emulator loop) or an array (vectorised):

* :class:`LinearFriction` — eq. (10) of the paper, ``tau_f = alpha·omega + sign(omega)·beta``
  (the hydraulic setup, Table 2);
* :class:`FrictionTable` — a 1-D table with linear inter- and extrapolation (the emulator setup:
  one table per machine, and the drivetrain table, their sum, from :func:`drivetrain_table`).

Identification (SPEC §4.2, paper §4.1): :func:`friction_plateaus` finds the steady part of each
speed step of a friction staircase and its mean speed and torque; :func:`fit_linear_friction`
fits eq. (10) to the plateau means; :func:`table_from_plateaus` makes the table breakpoints.

Sign convention (SPEC §1): τ_f is positive when it brakes, i.e. it has the sign of ω.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from rptcal.errors import ComputationError, InputError
from rptcal.plateaus import Plateau, as_samples, despike, find_plateaus_with_stats, window_ok

__all__ = [
    "ROBUST_LOSSES",
    "friction_torque",
    "LinearFriction",
    "FrictionTable",
    "drivetrain_table",
    "FrictionPlateaus",
    "friction_plateaus",
    "FrictionFit",
    "fit_linear_friction",
    "table_from_plateaus",
    "StepInertia",
    "step_inertia",
]

#: Loss functions accepted by :func:`fit_linear_friction` (``linear`` is ordinary least squares).
ROBUST_LOSSES = ("linear", "soft_l1", "huber", "cauchy")


def friction_torque(omega, alpha: float, beta: float):
    """Friction torque of eq. (10): viscous plus static (Coulomb) friction.

    Parameters
    ----------
    omega : float or array_like
        Rotational speed [rad/s].
    alpha : float
        Viscous friction coefficient [N·m·s].
    beta : float
        Static friction coefficient [N·m].

    Returns
    -------
    float or numpy.ndarray
        ``alpha·omega + sign(omega)·beta``, positive when braking (SPEC §1) [N·m].

    Notes
    -----
    Eq. (10) of Truijen et al.: τ_f = α·ω + sign(ω)·β; sign(0) = 0.

    Examples
    --------
    >>> round(friction_torque(100.0, 2.57e-2, 2.49), 6)
    5.06
    """
    if isinstance(omega, (float, int)):
        w = float(omega)
        return alpha * w + (beta if w > 0.0 else -beta if w < 0.0 else 0.0)
    w = np.asarray(omega, dtype=float)
    return alpha * w + np.sign(w) * beta


@dataclass(frozen=True)
class LinearFriction:
    """Eq. (10) as a callable: ``tau_f = alpha·omega + sign(omega)·beta``.

    Parameters
    ----------
    alpha : float
        Viscous friction coefficient [N·m·s].
    beta : float
        Static friction coefficient [N·m].
    """

    alpha: float
    beta: float

    def __call__(self, omega):
        """Friction torque at ``omega`` [rad/s] → [N·m] (float in, float out; array in, array out)."""
        return friction_torque(omega, self.alpha, self.beta)

    def at(self, omega: float) -> float:
        """Scalar friction torque [N·m] at ``omega`` [rad/s] (no numpy overhead)."""
        w = float(omega)
        return self.alpha * w + (self.beta if w > 0.0 else -self.beta if w < 0.0 else 0.0)


class FrictionTable:
    """A 1-D friction table τ_f(ω) with linear interpolation and linear extrapolation.

    Outside the breakpoints the first (last) segment is continued, so the table is defined for
    every speed, as the emulator runtime needs (SPEC §4.2).

    Parameters
    ----------
    omega : array_like
        Breakpoints, strictly increasing, at least two [rad/s].
    tau : array_like
        Friction torque at the breakpoints [N·m].

    Raises
    ------
    InputError
        Fewer than two breakpoints, different lengths, non-finite values, or breakpoints not
        strictly increasing.

    Examples
    --------
    >>> f = FrictionTable([10.0, 20.0, 40.0], [2.0, 2.2, 2.8])
    >>> round(f(15.0), 6), round(f(50.0), 6)
    (2.1, 3.1)
    >>> f(np.array([0.0, 30.0]))
    array([1.8, 2.5])
    """

    __slots__ = ("omega", "tau", "slope", "_w", "_t", "_s")

    def __init__(self, omega, tau) -> None:
        w = np.array(omega, dtype=float).ravel()
        t = np.array(tau, dtype=float).ravel()
        if w.size != t.size:
            raise InputError(f"friction table: {w.size} speeds but {t.size} torques")
        if w.size < 2:
            raise InputError(f"friction table: needs at least 2 breakpoints, got {w.size}")
        if not (np.isfinite(w).all() and np.isfinite(t).all()):
            raise InputError("friction table: non-finite breakpoint or torque")
        if not np.all(np.diff(w) > 0.0):
            i = int(np.flatnonzero(np.diff(w) <= 0.0)[0])
            raise InputError(f"friction table: breakpoints not strictly increasing at index "
                             f"{i + 1} ({w[i + 1]!r} after {w[i]!r})")
        w.flags.writeable = False
        t.flags.writeable = False
        self.omega = w
        self.tau = t
        s = np.diff(t) / np.diff(w)
        s.flags.writeable = False
        self.slope = s
        self._w = w.tolist()
        self._t = t.tolist()
        self._s = s.tolist()

    def __repr__(self) -> str:
        return (f"FrictionTable({self.omega.size} breakpoints, "
                f"{self.omega[0]:.4g}..{self.omega[-1]:.4g} rad/s)")

    def __len__(self) -> int:
        return int(self.omega.size)

    def at(self, omega: float) -> float:
        """Scalar friction torque [N·m] at ``omega`` [rad/s] (bisection on Python floats)."""
        w = float(omega)
        i = bisect.bisect_right(self._w, w) - 1
        last = len(self._s) - 1
        if i < 0:
            i = 0
        elif i > last:
            i = last
        return self._t[i] + self._s[i] * (w - self._w[i])

    def __call__(self, omega):
        """Friction torque at ``omega`` [rad/s] → [N·m] (float in, float out; array in, array out)."""
        if isinstance(omega, (float, int)):
            return self.at(omega)
        w = np.asarray(omega, dtype=float)
        i = np.searchsorted(self.omega, w, side="right") - 1
        np.clip(i, 0, self.slope.size - 1, out=i)
        return self.tau[i] + self.slope[i] * (w - self.omega[i])


def drivetrain_table(omega_im, tau_im, omega_pmsm, tau_pmsm) -> tuple[np.ndarray, np.ndarray]:
    """The friction table of an emulator drivetrain: the sum of its two machines' tables.

    Parameters
    ----------
    omega_im, tau_im : array_like
        Induction machine table: breakpoints [rad/s] and friction torque [N·m].
    omega_pmsm, tau_pmsm : array_like
        AF-PMSM table: breakpoints [rad/s] and friction torque [N·m].

    Returns
    -------
    omega : numpy.ndarray
        The union of both sets of breakpoints, sorted [rad/s].
    tau : numpy.ndarray
        ``tau_im(omega) + tau_pmsm(omega)``, each table linearly inter-/extrapolated [N·m].

    Notes
    -----
    Each table is piecewise linear, so their sum is piecewise linear with breakpoints at the union:
    the returned table reproduces the sum exactly at every speed, extrapolation included.
    """
    im = FrictionTable(omega_im, tau_im)
    pm = FrictionTable(omega_pmsm, tau_pmsm)
    omega = np.union1d(im.omega, pm.omega)
    return omega, im(omega) + pm(omega)


@dataclass(frozen=True)
class FrictionPlateaus:
    """Plateaus of a friction staircase: per plateau mean speed, mean torque, spread, duration.

    Attributes
    ----------
    omega : numpy.ndarray
        Mean speed of each plateau [rad/s].
    tau : numpy.ndarray
        Mean friction torque (outliers rejected) [N·m].
    std : numpy.ndarray
        Standard deviation of the torque samples kept [N·m].
    duration : numpy.ndarray
        Length of the steady part used [s].
    n : numpy.ndarray
        Torque samples used per plateau.
    t_start, t_stop : numpy.ndarray
        Time of the first and last sample used [s].
    n_rejected : int
        Torque samples left out (the blocks that hold outliers or missing values), over all
        plateaus kept.
    n_slow : int
        Plateaus dropped because ``|omega| < omega_min`` (friction undefined at standstill).
    """

    omega: np.ndarray
    tau: np.ndarray
    std: np.ndarray
    duration: np.ndarray
    n: np.ndarray
    t_start: np.ndarray
    t_stop: np.ndarray
    n_rejected: int = 0
    n_slow: int = 0

    def __len__(self) -> int:
        return int(self.omega.size)

    @staticmethod
    def concatenate(parts: list[FrictionPlateaus]) -> FrictionPlateaus:
        """Pool the plateaus of several logs (in the order given)."""
        cat = {name: np.concatenate([getattr(p, name) for p in parts]) if parts else np.empty(0)
               for name in ("omega", "tau", "std", "duration", "n", "t_start", "t_stop")}
        return FrictionPlateaus(**cat, n_rejected=sum(p.n_rejected for p in parts),
                                n_slow=sum(p.n_slow for p in parts))


def friction_plateaus(t, omega, tau, *, omega_min: float = 1.0, settle: float = 0.5,
                      min_duration: float = 1.0, window: float = 0.1, block: float = 0.05,
                      trim: float = 0.1,
                      omega_tol: float | None = None, tau_tol: float | None = None,
                      max_gap: float | None = None, reject: float = 6.0
                      ) -> tuple[FrictionPlateaus, list[Plateau]]:
    """Find the speed plateaus of a friction staircase and their mean speed and friction torque.

    A plateau must be steady in both speed and torque (see :func:`rptcal.plateaus.find_plateaus`),
    so the inertia torque spikes of the speed steps and their decay are left out. The speed and
    torque means leave out the blocks that hold outliers or missing values (see
    :func:`rptcal.plateaus.find_plateaus_with_stats`).

    Parameters
    ----------
    t : array_like
        Sample times, strictly increasing [s].
    omega : array_like
        Speed of the drivetrain, float64 or float32 [rad/s].
    tau : array_like
        Torque sensor, positive braking on a plateau with ω > 0 (SPEC §3.3), float64 or
        float32 [N·m].
    omega_min : float
        Plateaus with ``|mean omega| < omega_min`` are dropped (friction is undefined at
        standstill) [rad/s].
    settle : float
        Time dropped at the start of each steady stretch [s].
    min_duration : float
        Shortest steady part used [s].
    window : float
        Smoothing and steadiness window of the detector [s].
    block : float
        Averaging block of the detector, its time resolution [s]. Friction plateaus last
        seconds: 50-ms blocks (2.5 × the detector's default) find the same plateaus, keep more
        of each (their means are less noisy, so fewer steady stretches break) and take half
        the time on an hour-long log.
    trim : float
        Time dropped at the end of each steady stretch [s].
    omega_tol, tau_tol : float or None
        Steadiness tolerances (range of the smoothed signal over ``window``); ``None`` estimates
        them from the noise (at least 0.01 rad/s and 0.01 N·m) [rad/s], [N·m].
    max_gap : float or None
        Step in time that counts as a gap; default 5 × the median step [s].
    reject : float
        Outlier rejection threshold in robust standard deviations [-].

    Returns
    -------
    FrictionPlateaus
        Per-plateau means (plateaus with ``|omega| >= omega_min`` only), in time order.
    list of Plateau
        The corresponding sample ranges.
    """
    t = np.asarray(t, dtype=float)
    omega, tau = as_samples(omega), as_samples(tau)  # float32 logs stay float32 (no copy)
    plats, (sw, st) = find_plateaus_with_stats(
        t, (omega, tau), tol=(omega_tol, tau_tol), min_tol=(0.01, 0.01), window=window,
        block=block, min_duration=min_duration, settle=settle, trim=trim, max_gap=max_gap, reject=reject,
        std=(False, True))
    if not plats:
        empty = np.empty(0)
        return FrictionPlateaus(empty, empty, empty, empty, np.empty(0, dtype=np.int64),
                                empty, empty), []
    ok = np.isfinite(sw.mean) & np.isfinite(st.mean)
    fast = ok & (np.abs(sw.mean) >= omega_min)
    n_slow = int(np.count_nonzero(ok & ~fast))
    idx = np.flatnonzero(fast)
    kept = [plats[i] for i in idx]
    result = FrictionPlateaus(
        omega=sw.mean[idx], tau=st.mean[idx], std=st.std[idx], duration=st.duration[idx],
        n=st.n[idx], t_start=np.array([p.t_start for p in kept]),
        t_stop=np.array([p.t_stop for p in kept]),
        n_rejected=int(st.n_rejected[idx].sum()), n_slow=n_slow)
    return result, kept


@dataclass(frozen=True)
class FrictionFit:
    """Eq. (10) fitted to plateau means.

    Attributes
    ----------
    alpha, beta : float
        Viscous [N·m·s] and static [N·m] friction coefficients.
    alpha_std, beta_std : float
        Standard errors of ``alpha`` [N·m·s] and ``beta`` [N·m].
    rmse : float
        Root mean square of the residuals over the plateaus [N·m].
    n : int
        Number of plateaus.
    loss : str
        ``linear`` (ordinary least squares) or the robust loss used.
    f_scale : float
        Residual at which the robust loss turns from quadratic to linear (NaN for ``linear``) [N·m].
    residuals : numpy.ndarray
        ``tau - model(omega) - offset`` per plateau [N·m].
    offset : float
        Fitted constant torque (a zero offset of the sensor, or an asymmetry between the
        directions); 0 unless fitted [N·m].
    offset_std : float
        Its standard error (NaN unless fitted) [N·m].
    """

    alpha: float
    beta: float
    alpha_std: float
    beta_std: float
    rmse: float
    n: int
    loss: str = "linear"
    f_scale: float = float("nan")
    residuals: np.ndarray = field(default_factory=lambda: np.empty(0))
    offset: float = 0.0
    offset_std: float = float("nan")

    @property
    def model(self) -> LinearFriction:
        """The fitted eq. (10) as a callable."""
        return LinearFriction(self.alpha, self.beta)


def fit_linear_friction(omega, tau, *, loss: str = "linear", f_scale: float | None = None,
                        offset: bool = False) -> FrictionFit:
    """Least-squares fit of eq. (10), ``tau = alpha·omega + sign(omega)·beta``, to plateau means.

    With ``offset`` a constant ``c`` is fitted too, ``tau = alpha·omega + sign(omega)·beta + c``:
    friction is odd in ω and a zero offset of the torque sensor even, so with plateaus in both
    directions the offset no longer biases β (with one direction only, c and β cannot be told
    apart).

    Parameters
    ----------
    omega : array_like
        Plateau mean speeds, ``|omega| > 0``, either or both directions [rad/s].
    tau : array_like
        Plateau mean friction torques [N·m].
    loss : str
        ``linear`` for ordinary least squares, or a robust loss of
        :func:`scipy.optimize.least_squares` (``soft_l1``, ``huber``, ``cauchy``) that limits the
        pull of plateaus that do not fit.
    f_scale : float or None
        Robust loss only: the residual at which the loss turns from quadratic to linear. Default:
        two robust standard deviations of the ordinary least-squares residuals,
        2·1.4826·MAD (so plateaus within the normal scatter count fully) [N·m].
    offset : bool
        Fit a constant torque ``c`` too (needs plateaus in both directions).

    Returns
    -------
    FrictionFit
        Coefficients with standard errors ``sqrt(diag(s²·(XᵀX)⁻¹))``, ``s² = Σr²/(n − 2)``
        (the classical formula, also used at the robust solution).

    Raises
    ------
    ComputationError
        Fewer than 3 plateaus (4 with ``offset``), all at the same speed (α and β cannot be
        separated), ``offset`` with plateaus in one direction only, or a fit whose coefficients,
        standard errors or rmse are not finite (torques so large that the sums overflow).
    InputError
        Unknown loss, or non-finite values.
    """
    if loss not in ROBUST_LOSSES:
        raise InputError(f"unknown loss '{loss}' (use one of {', '.join(ROBUST_LOSSES)})")
    w = np.asarray(omega, dtype=float).ravel()
    y = np.asarray(tau, dtype=float).ravel()
    if w.size != y.size:
        raise InputError(f"fit_linear_friction: {w.size} speeds but {y.size} torques")
    if not (np.isfinite(w).all() and np.isfinite(y).all()):
        raise InputError("fit_linear_friction: non-finite plateau mean")
    n = w.size
    npar = 3 if offset else 2
    if n < npar + 1:
        raise ComputationError(f"only {n} plateau{'s' if n != 1 else ''} found, at least "
                               f"{npar + 1} are needed to fit alpha, beta"
                               f"{', offset' if offset else ''} with an error")
    cols = [w, np.sign(w)] + ([np.ones_like(w)] if offset else [])
    X = np.column_stack(cols)
    xtx = X.T @ X
    if np.linalg.cond(xtx) > 1e12:
        if offset:
            raise ComputationError("an offset needs plateaus in both directions of rotation "
                                   "at two speeds at least")
        raise ComputationError(f"the {n} plateaus are all at the same speed "
                               f"({w[0]:.4g} rad/s): alpha and beta cannot be separated")
    p, *_ = np.linalg.lstsq(X, y, rcond=None)
    scale = float("nan")
    if loss != "linear":
        r0 = y - X @ p
        if f_scale is None:
            mad = float(np.median(np.abs(r0 - np.median(r0))))
            scale = max(2.0 * 1.4826 * mad, 1e-9 * max(1.0, float(np.abs(y).max())))
        else:
            scale = float(f_scale)
            if not (scale > 0.0 and np.isfinite(scale)):
                raise InputError(f"f_scale must be a positive number, got {f_scale!r}")
        from scipy.optimize import least_squares  # only for a robust loss (slow to import)

        sol = least_squares(lambda q: X @ q - y, p, loss=loss, f_scale=scale, method="trf",
                            x_scale="jac")
        p = sol.x
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported below
        r = y - X @ p
        dof = n - npar
        s2 = float(r @ r) / dof
        cov = s2 * np.linalg.inv(xtx)
        std = np.sqrt(np.maximum(np.diag(cov), 0.0))
        rmse = float(np.sqrt(np.mean(r * r)))
    values = [*p, *std, rmse]
    if not np.isfinite(values).all():
        raise ComputationError(
            f"the fit is not finite (alpha = {p[0]:.4g} ± {std[0]:.2g}, beta = {p[1]:.4g} ± "
            f"{std[1]:.2g}, rmse {rmse:.3g}): plateau torques up to "
            f"{float(np.abs(y).max()):.3g} N·m are implausible; check the torque channel and "
            "its unit")
    return FrictionFit(alpha=float(p[0]), beta=float(p[1]), alpha_std=float(std[0]),
                       beta_std=float(std[1]), rmse=rmse, n=n,
                       loss=loss, f_scale=scale, residuals=r,
                       offset=float(p[2]) if offset else 0.0,
                       offset_std=float(std[2]) if offset else float("nan"))


def table_from_plateaus(omega, tau, weight=None, *, merge_tol: float = 0.5
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints of a friction table: the plateau means, sorted, near-equal speeds merged.

    Plateaus whose mean speeds lie closer than ``merge_tol`` (the same speed step visited twice,
    e.g. on the way up and down, or in two logs) become one breakpoint: the ``weight``-weighted
    mean of their speeds and torques. The plateau means themselves are used, not a smoothed
    curve: each averages thousands of samples, so its noise is far below the table's accuracy,
    and a smoother would bend the measured shape (the paper stores the characterisation as is).

    Parameters
    ----------
    omega : array_like
        Plateau mean speeds [rad/s].
    tau : array_like
        Plateau mean friction torques [N·m].
    weight : array_like or None
        Weight of each plateau (e.g. its number of samples); equal weights by default [-].
    merge_tol : float
        Speeds closer than this are merged [rad/s].

    Returns
    -------
    omega : numpy.ndarray
        Strictly increasing breakpoints [rad/s].
    tau : numpy.ndarray
        Friction torque at the breakpoints [N·m].
    """
    w = np.asarray(omega, dtype=float).ravel()
    y = np.asarray(tau, dtype=float).ravel()
    wt = np.ones_like(w) if weight is None else np.asarray(weight, dtype=float).ravel()
    if not (w.size == y.size == wt.size):
        raise InputError("table_from_plateaus: omega, tau and weight differ in length")
    if w.size == 0:
        return w.copy(), y.copy()
    order = np.argsort(w, kind="stable")
    w, y, wt = w[order], y[order], wt[order]
    cluster = np.concatenate(([0], np.cumsum(np.diff(w) >= merge_tol)))
    total = np.bincount(cluster, weights=wt)
    return (np.bincount(cluster, weights=wt * w) / total,
            np.bincount(cluster, weights=wt * y) / total)


@dataclass(frozen=True)
class StepInertia:
    """The inertia of what a friction staircase characterises, from its speed steps.

    Attributes
    ----------
    J : float
        Least-squares inertia over the steps [kg·m²] (NaN without a usable step).
    J_std : float
        Its standard error from the scatter of the steps [kg·m²].
    n_steps : int
        Steps used.
    """

    J: float
    J_std: float
    n_steps: int


def step_inertia(t, omega, tau, plateaus: FrictionPlateaus, friction) -> StepInertia:
    """Inertia from the speed steps between the plateaus of a friction staircase.

    Between two plateaus the characterised machine is accelerated by the other one, and the sensor
    reads its friction plus its inertia torque, τ = τ_f(ω) + J·dω/dt (SPEC §3.3). Integrated over
    the step, ``∫(τ − τ_f(ω)) dt = J·Δω`` with Δω the difference of the plateau means, so each step
    gives J without differentiating the speed; the friction integral is small next to the inertia
    impulse (a 5.24 rad/s step on 0.5 kg·m² is 2.6 N·m·s, the friction over its ≈ 0.3 s is 1 N·m·s
    and known to a few hundredths). Single-sample torque outliers are replaced by the median of
    their neighbours first (:func:`rptcal.plateaus.despike`, departures above 1 N·m and 8 robust
    standard deviations); a step with a gap or a missing value is left out
    (:func:`rptcal.plateaus.window_ok`) — the same cleaning as the torque-step method
    :func:`rptcal.inertia.torque_step_inertia`, which differentiates where this integrates.

    Parameters
    ----------
    t : array_like
        Time [s].
    omega : array_like
        Speed [rad/s].
    tau : array_like
        Sensor torque, the friction of what is characterised (> 0 for ω > 0) [N·m].
    plateaus : FrictionPlateaus
        The plateaus of this log (:func:`friction_plateaus`), in time order.
    friction : callable
        τ_f(ω) of what is characterised (its fitted table) [N·m].

    Returns
    -------
    StepInertia
    """
    t = np.asarray(t, dtype=float)
    w = np.asarray(omega, dtype=float)
    y = np.asarray(tau, dtype=float)
    order = np.argsort(plateaus.t_start)
    num, den = [], []
    for a, b in zip(order[:-1], order[1:], strict=True):
        t0, t1 = float(plateaus.t_stop[a]), float(plateaus.t_start[b])
        i0, i1 = np.searchsorted(t, [t0, t1])
        if i1 - i0 < 20:
            continue
        ts, ws, ys = t[i0:i1 + 1], w[i0:i1 + 1], y[i0:i1 + 1]
        if not window_ok(ts, ws, ys):
            continue                                   # a gap or a missing value in the step
        dts = np.diff(ts)
        ys = despike(ys, floor=1.0)
        dw = float(plateaus.omega[b] - plateaus.omega[a])
        if abs(dw) < 1.0:
            continue
        excess = ys - np.asarray(friction(ws), dtype=float)
        impulse = float(np.sum(0.5 * (excess[1:] + excess[:-1]) * dts))
        num.append(impulse)
        den.append(dw)
    if len(num) < 2:
        return StepInertia(float("nan"), float("nan"), len(num))
    I = np.asarray(num)
    D = np.asarray(den)
    J = float(np.dot(I, D) / np.dot(D, D))
    res = I - J * D
    J_std = float(np.sqrt(np.sum(res**2) / (len(num) - 1) / np.dot(D, D)))
    return StepInertia(J, J_std, len(num))
