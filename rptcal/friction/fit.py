"""Identification of friction from speed plateaus (SPEC §4.2, paper §4.1, Fig. 6).

:func:`friction_plateaus` finds the steady part of each speed step of a friction staircase and its
mean speed and torque (the block detector of :mod:`rptcal.plateaus`); :func:`fit_linear_friction`
fits eq. (10) to the plateau means; :func:`table_from_plateaus` makes the table breakpoints.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rptcal.errors import ComputationError, InputError
from rptcal.friction.models import LinearFriction
from rptcal.options.stages import ROBUST_LOSSES
from rptcal.plateaus import Plateau, as_samples
from rptcal.plateaus.blocks import _detect_with_stats, _plateau_list

__all__ = ["ROBUST_LOSSES", "FrictionPlateaus", "friction_plateaus", "friction_plateau_means",
           "FrictionFit", "fit_linear_friction", "table_from_plateaus"]

# the loss functions accepted by fit_linear_friction are the options' ROBUST_LOSSES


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
    means, det, idx = _plateau_means(t, omega, tau, omega_min=omega_min, settle=settle,
                                     min_duration=min_duration, window=window, block=block,
                                     trim=trim, omega_tol=omega_tol, tau_tol=tau_tol,
                                     max_gap=max_gap, reject=reject)
    if det is None:
        return means, []
    return means, _plateau_list(det.start[idx], det.stop[idx], det.t_start[idx], det.t_stop[idx])


def friction_plateau_means(t, omega, tau, **options) -> FrictionPlateaus:
    """:func:`friction_plateaus` without the sample ranges: the plateaus' means only.

    The same :class:`FrictionPlateaus`, without making a :class:`~rptcal.plateaus.Plateau` per
    plateau (thousands on an hour-long log). ``options`` are those of
    :func:`friction_plateaus`.
    """
    return _plateau_means(t, omega, tau, **options)[0]


def _plateau_means(t, omega, tau, *, omega_min: float = 1.0, settle: float = 0.5,
                   min_duration: float = 1.0, window: float = 0.1, block: float = 0.05,
                   trim: float = 0.1, omega_tol: float | None = None, tau_tol: float | None = None,
                   max_gap: float | None = None, reject: float = 6.0):
    """:func:`friction_plateaus`' means, its detection (None without a plateau) and the indices
    of the plateaus kept in it."""
    t = np.asarray(t, dtype=float)
    omega, tau = as_samples(omega), as_samples(tau)  # float32 logs stay float32 (no copy)
    det, (sw, st) = _detect_with_stats(
        t, (omega, tau), tol=(omega_tol, tau_tol), min_tol=(0.01, 0.01), tol_factor=8.0,
        window=window, block=block, min_duration=min_duration, settle=settle, trim=trim,
        max_gap=max_gap, reject=reject, std=(False, True))
    if det is None:
        empty = np.empty(0)
        return FrictionPlateaus(empty, empty, empty, empty, np.empty(0, dtype=np.int64),
                                empty, empty), None, None
    ok = np.isfinite(sw.mean) & np.isfinite(st.mean)
    fast = ok & (np.abs(sw.mean) >= omega_min)
    n_slow = int(np.count_nonzero(ok & ~fast))
    idx = np.flatnonzero(fast)
    result = FrictionPlateaus(
        omega=sw.mean[idx], tau=st.mean[idx], std=st.std[idx], duration=st.duration[idx],
        n=st.n[idx], t_start=det.t_start[idx], t_stop=det.t_stop[idx],
        n_rejected=int(st.n_rejected[idx].sum()), n_slow=n_slow)
    return result, det, idx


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
