"""The whole DTC fit of one drive with its cross-validation, leaving one setpoint out.

:func:`fit_dtc` drops the speed holds with a single setpoint, builds the measured error map
(:func:`rptcal.dtc.build_error_map`), inverts it (:func:`rptcal.dtc.invert_error_map`) and
estimates the calibrated error by rebuilding the table without each grid setpoint in turn
(paper §4.2, SPEC §4.3).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rptcal.conventions import REFERENCES
from rptcal.dtc.inversion import invert_error_map
from rptcal.dtc.lookup import DTCCalibration
from rptcal.dtc.map import MeasuredErrorMap, _fmt, build_error_map, cluster_values
from rptcal.errors import InputError
from rptcal.io.hdf5tree import Node
from rptcal.plateaus.steps import DEFAULT_OMEGA_TOL, DEFAULT_TAU_TOL, SteadySegments

__all__ = ["DTCFit", "fit_dtc"]


@dataclass
class DTCFit:
    """The DTC calibration of one drivetrain and its validation.

    Attributes
    ----------
    reference : str
        ``shaft`` or ``airgap``.
    error_map : MeasuredErrorMap
        The measured error map (grid, cells).
    tau_target, tau_setpoint : numpy.ndarray
        The calibration table (n_tau), (n_tau, n_omega) [N·m].
    calibration : DTCCalibration
        The runtime lookup of the table.
    offset : numpy.ndarray
        τ_f,IM at the held speeds for ``airgap``, zeros for ``shaft`` [N·m].
    segments : SteadySegments
        The measured points.
    desired : numpy.ndarray
        Desired torque reached at each point: τ, or τ + τ_f,IM(ω) [N·m].
    raw_error : numpy.ndarray
        Uncalibrated error at each point, desired − τ̂ [N·m].
    cv_setpoint : numpy.ndarray
        τ̂* the calibration built without the point's setpoint would send for its desired
        torque (NaN where that fold could not be built) [N·m].
    cv_error : numpy.ndarray
        The calibrated error this setpoint would give, (∂d/∂τ̂)·(τ̂* − τ̂) [N·m].
    raw_rmse, calibrated_rmse : float
        RMS of ``raw_error`` and of the finite ``cv_error`` (NaN with fewer than three
        setpoints) [N·m].
    notes : list of str
        What the fit left out and why (e.g. a speed hold with a single setpoint).
    """

    reference: str
    error_map: MeasuredErrorMap
    tau_target: np.ndarray
    tau_setpoint: np.ndarray
    calibration: DTCCalibration
    offset: np.ndarray
    segments: SteadySegments
    desired: np.ndarray
    raw_error: np.ndarray
    cv_setpoint: np.ndarray
    cv_error: np.ndarray
    raw_rmse: float
    calibrated_rmse: float
    notes: list[str] = field(default_factory=list)

    @property
    def omega_range(self) -> list[float]:
        """[min, max] of the held speeds [rad/s]."""
        return [float(self.error_map.omega[0]), float(self.error_map.omega[-1])]

    @property
    def tau_range(self) -> list[float]:
        """[min, max] of the desired torque the table covers by interpolation [N·m]."""
        return [float(self.tau_target[0]), float(self.tau_target[-1])]

    def summary(self) -> dict:
        """The ``--json`` entry of this drivetrain (SPEC §4)."""
        cal = self.calibrated_rmse
        return {"omega_range": self.omega_range, "tau_range": self.tau_range,
                "raw_rmse": float(self.raw_rmse),
                "calibrated_rmse": float(cal) if np.isfinite(cal) else None}

    def to_node(self) -> Node:
        """Deprecated alias of :func:`rptcal.bundle.layout.dtc_node` (the ``/dtc/runnerN``
        group of SPEC §5)."""
        from rptcal.bundle.layout import dtc_node

        return dtc_node(self)


def _fit_table(omega, tau_set, error, friction_im, *, omega_tol, tau_tol, label, desired):
    emap = build_error_map(omega, tau_set, error, omega_tol=omega_tol, tau_tol=tau_tol,
                           label=label)
    offset = (np.zeros(emap.omega.size) if friction_im is None
              else np.asarray(friction_im(emap.omega), dtype=float).reshape(emap.omega.shape))
    if not np.isfinite(offset).all():
        raise InputError(f"{label}: the IM friction is not finite at the held speeds")
    target, table = invert_error_map(emap, offset, label=label, desired=desired)
    return emap, offset, target, table


def _sparse_holds(omega, tau_set, omega_tol, tau_tol) -> tuple[np.ndarray, list[str]]:
    """Mask of the points in speed holds with at least two setpoints, and notes on the rest.

    A hold with a single setpoint (e.g. the standstill before the first speed, or the zero-torque
    settling at a new speed) says nothing about the setpoint dependence; it is dropped as long
    as at least two holds with two or more setpoints remain.
    """
    jl, W = cluster_values(omega, omega_tol)
    sparse = []
    for j in range(W.size):
        _, S = cluster_values(tau_set[jl == j], tau_tol)
        if S.size < 2:
            sparse.append((j, S))
    keep = np.ones(omega.size, dtype=bool)
    if W.size - len(sparse) < 2:
        return keep, []
    notes = []
    for j, S in sparse:
        keep[jl == j] = False
        notes.append(f"dropped the hold at {_fmt(W[j])} rad/s: only one setpoint "
                     f"({_fmt(S)} N·m)")
    return keep, notes


def fit_dtc(segments: SteadySegments, *, reference: str = "shaft",
            friction_im: Callable[[np.ndarray], np.ndarray] | None = None,
            omega_tol: float = DEFAULT_OMEGA_TOL, tau_tol: float = DEFAULT_TAU_TOL,
            label: str = "DTC map") -> DTCFit:
    """Calibrate one drive from its steady segments (paper §4.2, SPEC §4.3).

    Drops speed holds with a single setpoint (see ``notes``), builds the measured error map,
    inverts it into the calibration table and estimates the calibrated error by
    cross-validation: for each grid setpoint, the table is rebuilt without the segments of that
    setpoint and asked for the setpoint that gives each left-out segment's desired torque; the
    torque error it would make is (∂d/∂τ̂)·(τ̂* − τ̂), with the slope of the full map.

    Parameters
    ----------
    segments : SteadySegments
        Steady-segment means of the drive.
    reference : {"shaft", "airgap"}
        Desired torque: the sensor torque τ, or the air-gap torque τ + τ_f,IM(ω).
    friction_im : callable, optional
        τ_f,IM(ω) of the induction machine (vectorised, positive when braking); required for
        ``airgap`` [rad/s → N·m].
    omega_tol : float
        Clustering tolerance of the held speeds [rad/s].
    tau_tol : float
        Clustering tolerance of the setpoints [N·m].
    label : str
        Name of the drive for messages (``runner1``).

    Returns
    -------
    DTCFit
        The calibration and its validation.

    Raises
    ------
    InputError
        One setpoint or one speed only, a non-monotonic response, or ``airgap`` without the IM
        friction.
    """
    if reference not in REFERENCES:
        raise InputError(f"{label}: unknown reference {reference!r} (use shaft or airgap)")
    if reference == "airgap" and friction_im is None:
        raise InputError(f"{label}: --reference airgap needs the IM friction (--friction)")
    fric = friction_im if reference == "airgap" else None
    desired_name = "τ + τ_f,IM" if fric is not None else "τ"
    keep, notes = _sparse_holds(segments.omega, segments.tau_set, omega_tol, tau_tol)
    if not keep.all():
        segments = segments.take(keep)
    w, s, e = segments.omega, segments.tau_set, segments.error
    try:
        emap, offset, target, table = _fit_table(w, s, e, fric, omega_tol=omega_tol,
                                                 tau_tol=tau_tol, label=label,
                                                 desired=desired_name)
    except InputError as exc:
        short = int(segments.dropped.get("short_segments", 0))
        if short and "only one" in str(exc):
            raise InputError(f"{exc} ({short} segments were too short after the settling "
                             f"time: is it longer than the steps?)") from None
        raise
    f_pts = np.zeros(w.size) if fric is None else np.asarray(fric(w), dtype=float)
    desired = segments.tau + f_pts
    raw = desired - s

    # Slope of the response ∂d/∂τ̂ = 1 + ∂ε/∂τ̂ at each point, from the full map.
    full = emap.to_error_map()
    h = 1e-3 * float(np.min(np.diff(emap.tau_set)))
    slope = 1.0 + (full.evaluate(s + h, w) - full.evaluate(s - h, w)) / (2.0 * h)

    cv_set = np.full(w.size, np.nan)
    if emap.tau_set.size >= 3:
        for i in range(emap.tau_set.size):
            out = emap.set_label == i
            try:
                em_i, _, tg, tb = _fit_table(w[~out], s[~out], e[~out], fric,
                                             omega_tol=omega_tol, tau_tol=tau_tol, label=label,
                                             desired=desired_name)
            except InputError:
                continue
            cal_i = DTCCalibration(em_i.omega, tg, tb)
            cv_set[out] = cal_i.evaluate(desired[out], w[out])
    cv_err = slope * (cv_set - s)
    fin = np.isfinite(cv_err)
    return DTCFit(
        reference=reference, error_map=emap, tau_target=target, tau_setpoint=table,
        calibration=DTCCalibration(emap.omega, target, table), offset=offset,
        segments=segments, desired=desired, raw_error=raw, cv_setpoint=cv_set, cv_error=cv_err,
        raw_rmse=float(np.sqrt(np.mean(raw ** 2))),
        calibrated_rmse=float(np.sqrt(np.mean(cv_err[fin] ** 2))) if fin.any() else float("nan"),
        notes=notes)
