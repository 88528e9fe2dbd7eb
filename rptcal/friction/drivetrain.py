"""The friction of an emulator drivetrain: IM + AF-PMSM, and eq. (10) fitted to it (SPEC §4.2).

The emulator's drivetrain friction is the sum of its two machines' friction tables
(:func:`drivetrain_table`). For information (and for a model that needs the coefficients) eq. (10)
is fitted to that table where both machines were measured (:func:`drivetrain_friction`): the one
place that resolves it for ``fit-friction`` (both machines in one call), ``bundle build`` (one
fragment per machine) and ``identify-inertia`` (the table of two fragments).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rptcal.errors import ComputationError, InputError
from rptcal.friction.fit import fit_linear_friction
from rptcal.friction.models import FrictionTable

__all__ = ["drivetrain_table", "DrivetrainFit", "DrivetrainFitError", "DrivetrainFriction",
           "drivetrain_friction"]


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
    the returned table reproduces the sum exactly at every speed, extrapolation included. When one
    table covers both rotation directions and the other only ω ≥ 0, the one-sided table is
    continued as an odd function, τ_f(−ω) = −τ_f(ω) (friction brakes in both directions, eq. 10;
    issue #16), not extrapolated linearly across zero.
    """
    im = FrictionTable(omega_im, tau_im)
    pm = FrictionTable(omega_pmsm, tau_pmsm)
    omega = np.union1d(im.omega, pm.omega)
    if omega[0] < 0.0:
        # one table measured in both directions, the other in one: the one-sided table is
        # continued as an odd function (eq. 10 brakes in both directions, as the runtime reads a
        # one-sided table), with its mirrored breakpoints so the sum stays exact
        for t in (im, pm):
            if t.omega[0] >= 0.0:
                omega = np.union1d(omega, -t.omega[t.omega > 0.0])
    return omega, _odd_continued(im, omega) + _odd_continued(pm, omega)


def _odd_continued(table: FrictionTable, omega: np.ndarray) -> np.ndarray:
    """``table(ω)``, and for a table measured at ω ≥ 0 only ``−table(−ω)`` at ω < 0 [N·m]."""
    if table.omega[0] >= 0.0 and omega[0] < 0.0:
        return np.where(omega < 0.0, -table(-omega), table(omega))
    return table(omega)


class DrivetrainFitError(ComputationError):
    """Eq. (10) cannot be fitted over the speeds both machine tables cover.

    Attributes
    ----------
    lo, hi : float
        The overlap of the two tables' speed ranges [rad/s].
    reason : str
        Why (the message of :func:`rptcal.friction.fit_linear_friction`).
    """

    def __init__(self, lo: float, hi: float, reason: str) -> None:
        super().__init__(f"cannot fit eq. (10) to the drivetrain table over "
                         f"{lo:.4g}..{hi:.4g} rad/s: {reason}")
        self.lo, self.hi, self.reason = lo, hi, reason


@dataclass(frozen=True)
class DrivetrainFit:
    """Eq. (10) fitted to a drivetrain friction table, with α, β ≥ 0 (SPEC §5).

    Attributes
    ----------
    alpha, beta : float
        Viscous [N·m·s] and static [N·m] friction coefficients, both ≥ 0 when ``constrained``.
    alpha_std, beta_std : float
        Their standard errors (NaN for the constrained fit) [N·m·s], [N·m].
    rmse : float
        RMS of the residuals over the breakpoints fitted [N·m].
    offset : float
        Fitted constant torque (breakpoints in both directions), else 0 [N·m].
    lo, hi : float
        The speeds both machine tables cover, where the fit is made [rad/s].
    constrained : bool
        The least-squares fit gave a negative coefficient and the non-negative one is used.
    alpha_ls, beta_ls : float
        The least-squares (unconstrained) coefficients [N·m·s], [N·m].
    """

    alpha: float
    beta: float
    alpha_std: float
    beta_std: float
    rmse: float
    offset: float
    lo: float
    hi: float
    constrained: bool = False
    alpha_ls: float = math.nan
    beta_ls: float = math.nan

    def attrs(self) -> dict[str, float]:
        """The attributes of ``/friction/emulator/runnerN`` this fit sets (SPEC §5)."""
        return {"alpha": self.alpha, "beta": self.beta, "alpha_std": self.alpha_std,
                "beta_std": self.beta_std, "rmse": self.rmse, "fit_offset": self.offset}

    def constraint_note(self, where: str) -> str:
        """The warning that the constrained fit was used (empty when it was not)."""
        if not self.constrained:
            return ""
        return (f"{where}: the least-squares eq. (10) fit of the drivetrain table gave a negative "
                f"coefficient (alpha {self.alpha_ls:.4g}, beta {self.beta_ls:.4g}); used the fit "
                f"constrained to alpha, beta >= 0 (alpha {self.alpha:.4g} N·m·s, beta "
                f"{self.beta:.4g} N·m)")


@dataclass(frozen=True)
class DrivetrainFriction:
    """The friction of one emulator drivetrain, from its IM and AF-PMSM tables.

    Attributes
    ----------
    omega, tau : numpy.ndarray
        The drivetrain table (:func:`drivetrain_table`) [rad/s], [N·m].
    fit : DrivetrainFit or None
        Eq. (10) fitted to it (None when not asked for).
    """

    omega: np.ndarray
    tau: np.ndarray
    fit: DrivetrainFit | None = None

    @property
    def table(self) -> FrictionTable:
        """The drivetrain table as a friction model."""
        return FrictionTable(self.omega, self.tau)


def _fit_drivetrain(omega: np.ndarray, tau: np.ndarray, lo: float, hi: float,
                    omega_min: float) -> DrivetrainFit:
    """Eq. (10) over the breakpoints in ``[lo, hi]`` with ``|ω| ≥ omega_min``, α, β ≥ 0."""
    sel = (omega >= lo) & (omega <= hi) & (np.abs(omega) >= omega_min)
    w, t = omega[sel], tau[sel]
    both = min(np.count_nonzero(w > 0), np.count_nonzero(w < 0)) >= 2
    try:
        fit = fit_linear_friction(w, t, offset=both)
    except (ComputationError, InputError) as exc:
        raise DrivetrainFitError(lo, hi, str(exc)) from None
    if not (fit.alpha < 0.0 or fit.beta < 0.0):
        return DrivetrainFit(fit.alpha, fit.beta, fit.alpha_std, fit.beta_std, fit.rmse,
                             fit.offset, lo, hi, False, fit.alpha, fit.beta)
    from scipy.optimize import nnls

    X = np.column_stack([w, np.sign(w)] + ([np.ones_like(w)] if both else []))
    if both:  # the offset may take either sign: split it into two non-negative columns
        X = np.column_stack([X, -np.ones_like(w)])
    q, _ = nnls(X, t)
    offset = float(q[2] - q[3]) if both else 0.0
    r = t - (q[0] * w + q[1] * np.sign(w) + offset)
    return DrivetrainFit(float(q[0]), float(q[1]), math.nan, math.nan,
                         float(np.sqrt(np.mean(r * r))), offset, lo, hi, True, fit.alpha, fit.beta)


def drivetrain_friction(omega_im, tau_im, omega_pmsm, tau_pmsm, *, omega_min: float = 1.0,
                        fit: bool = True) -> DrivetrainFriction:
    """The friction of an emulator drivetrain: the table IM + AF-PMSM and its eq. (10) fit.

    The table is the sum of the two machine tables (:func:`drivetrain_table`). Eq. (10) is fitted
    by least squares to its breakpoints where both machine tables are measured (the overlap of
    their speed ranges, ``|ω| ≥ omega_min``), with a constant sensor offset when there are at least
    two such breakpoints in each direction. Should a least-squares coefficient come out negative,
    the fit constrained to α, β ≥ 0 (SPEC §5; non-negative least squares, the offset free in sign)
    is used instead: its standard errors are NaN and :meth:`DrivetrainFit.constraint_note` says
    so.

    Parameters
    ----------
    omega_im, tau_im : array_like
        Induction machine table: breakpoints [rad/s] and friction torque [N·m].
    omega_pmsm, tau_pmsm : array_like
        AF-PMSM table: breakpoints [rad/s] and friction torque [N·m].
    omega_min : float
        Breakpoints slower than this are left out of the fit [rad/s].
    fit : bool
        Fit eq. (10) (else only the table; :attr:`DrivetrainFriction.fit` is None).

    Returns
    -------
    DrivetrainFriction

    Raises
    ------
    InputError
        A machine table is invalid (:class:`rptcal.friction.FrictionTable`).
    DrivetrainFitError
        Too few breakpoints in the overlap to fit eq. (10).
    """
    omega, tau = drivetrain_table(omega_im, tau_im, omega_pmsm, tau_pmsm)
    if not fit:
        return DrivetrainFriction(omega, tau)
    w_im, w_pm = np.asarray(omega_im, dtype=float), np.asarray(omega_pmsm, dtype=float)
    lo = max(float(w_im[0]), float(w_pm[0]))
    hi = min(float(w_im[-1]), float(w_pm[-1]))
    return DrivetrainFriction(omega, tau, _fit_drivetrain(omega, tau, lo, hi, omega_min))
