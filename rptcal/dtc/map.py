"""The drive's measured torque error map ε(τ̂, ω) = τ − τ̂ on the grid of setpoints × speeds.

Steps 2 of the DTC calibration (paper §4.2, Fig. 8): the steady-segment means of a DTC-map log
(:func:`rptcal.plateaus.steady_segments`) are clustered onto the grid of held speeds and the grid
of setpoints, each cell averages its segments and is resampled onto the grid values, and cells
without a measurement are filled (:func:`build_error_map`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rptcal.dtc.lookup import DTCErrorMap
from rptcal.errors import InputError
from rptcal.interp import interp_linear
from rptcal.plateaus.steps import DEFAULT_OMEGA_TOL, DEFAULT_TAU_TOL

__all__ = ["MeasuredErrorMap", "build_error_map", "cluster_values", "torque_error",
           "interp_linear"]


def cluster_values(values, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Group 1-D values into clusters separated by gaps larger than ``tol``.

    Parameters
    ----------
    values : array_like
        The values (finite) [any].
    tol : float
        Sorted neighbours closer than or equal to this belong to the same cluster [unit of values].

    Returns
    -------
    labels : numpy.ndarray of int
        Cluster index of each value; clusters are numbered in increasing order of value.
    centers : numpy.ndarray
        Mean of each cluster, strictly increasing.
    """
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return np.zeros(0, dtype=int), np.zeros(0)
    order = np.argsort(v, kind="stable")
    sv = v[order]
    lab_sorted = np.cumsum(np.concatenate(([True], np.diff(sv) > tol))) - 1
    labels = np.empty(v.size, dtype=int)
    labels[order] = lab_sorted
    centers = np.bincount(lab_sorted, sv) / np.bincount(lab_sorted)
    return labels, centers


def torque_error(tau, tau_set) -> np.ndarray:
    """The drive's torque error ε = τ − τ̂ (paper Fig. 8).

    Parameters
    ----------
    tau : array_like
        Measured (sensor) torque [N·m].
    tau_set : array_like
        Torque setpoint sent to the drive [N·m].

    Returns
    -------
    numpy.ndarray
        ε [N·m].
    """
    return np.asarray(tau, dtype=float) - np.asarray(tau_set, dtype=float)



@dataclass
class MeasuredErrorMap:
    """The drive's torque error ε = τ − τ̂ on the grid of setpoints × held speeds (paper Fig. 8).

    Attributes
    ----------
    omega : numpy.ndarray
        Held speeds, strictly increasing (n_omega) [rad/s].
    tau_set : numpy.ndarray
        Setpoints, strictly increasing (n_tau) [N·m].
    error : numpy.ndarray
        ε at each (setpoint, speed), shape (n_tau, n_omega) [N·m].
    count : numpy.ndarray of int
        Segments averaged per cell (0 where the cell was filled).
    spread : numpy.ndarray
        Standard deviation of the segment errors of a cell (NaN with fewer than two) [N·m].
    filled : numpy.ndarray of bool
        Cells without a measurement, filled by linear inter/extrapolation along τ̂ (or along ω
        where a speed has fewer than two setpoints).
    set_label, omega_label : numpy.ndarray of int
        Grid row and column of each input point.
    """

    omega: np.ndarray
    tau_set: np.ndarray
    error: np.ndarray
    count: np.ndarray
    spread: np.ndarray
    filled: np.ndarray
    set_label: np.ndarray
    omega_label: np.ndarray

    def to_error_map(self) -> DTCErrorMap:
        """The runtime lookup object of this map."""
        return DTCErrorMap(self.omega, self.tau_set, self.error)


def build_error_map(omega, tau_set, error, *, omega_tol: float = DEFAULT_OMEGA_TOL,
                    tau_tol: float = DEFAULT_TAU_TOL, label: str = "DTC map") -> MeasuredErrorMap:
    """Form the measured error map on the grid of held speeds and setpoints.

    Segment speeds are clustered to the hold grid and setpoints to the setpoint grid (gaps larger
    than the tolerances separate grid values; a grid value is the mean of its cluster). The cells
    average their segments; because a segment's speed and setpoint differ slightly from the grid
    values, each cell is then resampled onto the grid by linear interpolation along ω (within its
    setpoint row) and along τ̂ (within its speed column). Cells without a measurement are filled by
    linear inter/extrapolation along τ̂, or along ω for a speed with fewer than two setpoints.

    Parameters
    ----------
    omega : array_like
        Segment speeds [rad/s].
    tau_set : array_like
        Segment setpoints [N·m].
    error : array_like
        Segment errors ε = τ − τ̂ [N·m].
    omega_tol : float
        Clustering tolerance of the speeds [rad/s].
    tau_tol : float
        Clustering tolerance of the setpoints [N·m].
    label : str
        What the points are (e.g. ``"runner1"``), for messages.

    Returns
    -------
    MeasuredErrorMap
        The map.

    Raises
    ------
    InputError
        Fewer than two setpoints or fewer than two speeds, or a cell that cannot be filled.
    """
    w = np.asarray(omega, dtype=float)
    s = np.asarray(tau_set, dtype=float)
    e = np.asarray(error, dtype=float)
    if not (np.isfinite(w).all() and np.isfinite(s).all() and np.isfinite(e).all()):
        raise InputError(f"{label}: non-finite segment mean in the DTC map")
    jl, W = cluster_values(w, omega_tol)
    il, S = cluster_values(s, tau_tol)
    if S.size < 2:
        raise InputError(f"{label}: only one torque setpoint ({_fmt(S)} N·m); a DTC map needs "
                         f"a staircase of at least two setpoints at each speed")
    if W.size < 2:
        raise InputError(f"{label}: only one held speed ({_fmt(W)} rad/s); a DTC map needs at "
                         f"least two speeds to interpolate between")
    shape = (S.size, W.size)
    flat = il * W.size + jl
    cnt = np.bincount(flat, minlength=S.size * W.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        mw = (np.bincount(flat, w, cnt.size) / cnt).reshape(shape)
        ms = (np.bincount(flat, s, cnt.size) / cnt).reshape(shape)
        me = (np.bincount(flat, e, cnt.size) / cnt).reshape(shape)
        ms2 = (np.bincount(flat, e * e, cnt.size) / cnt).reshape(shape)
    cnt = cnt.reshape(shape)
    spread = np.where(cnt > 1, np.sqrt(np.maximum(ms2 - me * me, 0.0) * cnt
                                       / np.maximum(cnt - 1, 1)), np.nan)
    meas = cnt > 0
    E = np.where(meas, me, np.nan)
    # Resample the cells from their own (ω, τ̂) onto the grid values.
    for i in range(S.size):
        j = np.flatnonzero(meas[i])
        if j.size >= 2:
            E[i, j] = interp_linear(W[j], mw[i, j], E[i, j])
    for j in range(W.size):
        i = np.flatnonzero(meas[:, j])
        if i.size >= 2:
            E[i, j] = interp_linear(S[i], ms[i, j], E[i, j])
    # Fill the cells without a measurement.
    filled = ~meas
    if filled.any():
        ok_col = meas.sum(axis=0) >= 2
        for j in np.flatnonzero(ok_col):
            i = np.flatnonzero(meas[:, j])
            miss = np.flatnonzero(~meas[:, j])
            if miss.size:
                E[miss, j] = interp_linear(S[miss], S[i], E[i, j])
        bad_cols = np.flatnonzero(~ok_col)
        if bad_cols.size:
            good = np.flatnonzero(ok_col)
            if good.size < 2:
                raise InputError(f"{label}: too few speeds with two or more setpoints to fill "
                                 f"the DTC map at ω = {_fmt(W[bad_cols])} rad/s")
            for j in bad_cols:
                for i in np.flatnonzero(~meas[:, j]):
                    E[i, j] = interp_linear(W[j], W[good], E[i, good])
    return MeasuredErrorMap(omega=W, tau_set=S, error=E, count=cnt, spread=spread,
                            filled=filled, set_label=il, omega_label=jl)



def _fmt(values) -> str:
    v = np.atleast_1d(np.asarray(values, dtype=float))
    v = np.where(np.abs(v) < 1e-9, 0.0, v)     # round-off of a ramp that ends at 0
    return ", ".join(f"{x:.4g}" for x in v)

