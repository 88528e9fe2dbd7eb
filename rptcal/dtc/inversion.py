"""Inversion of the measured error map into the DTC calibration table (SPEC §4.3)."""

from __future__ import annotations

import numpy as np

from rptcal.dtc.map import MeasuredErrorMap, _fmt
from rptcal.errors import InputError
from rptcal.interp import interp_linear

__all__ = ["invert_error_map"]

_MAX_TARGETS = 4001       # cap on the length of the tau_target grid


def invert_error_map(emap: MeasuredErrorMap, offset=None, *, tau_step: float | None = None,
                     label: str = "DTC map", desired: str = "τ") -> tuple[np.ndarray, np.ndarray]:
    """Invert the drive's response per speed into the calibration table (SPEC §4.3).

    At each held speed ω_j the desired torque reached with setpoint τ̂_i is
    ``d_ij = τ̂_i + ε_ij + offset_j`` (offset 0 for the shaft reference, τ_f,IM(ω_j) for the
    air-gap reference). It must be strictly increasing in τ̂; the table holds, on a regular grid
    of desired torques spanning all speeds, the setpoint τ̂* with ``d(τ̂*) = d``, linear between
    the measured setpoints and linearly extrapolated beyond them.

    Parameters
    ----------
    emap : MeasuredErrorMap
        The measured error map.
    offset : array_like, optional
        Added to the sensor torque at each held speed (n_omega) [N·m].
    tau_step : float, optional
        Step of the ``tau_target`` grid (default a quarter of the smallest setpoint step) [N·m].
    label : str
        Name for messages.
    desired : str
        How the desired torque is written in messages.

    Returns
    -------
    tau_target : numpy.ndarray
        Desired torques, regular (n_tau) [N·m].
    tau_setpoint : numpy.ndarray
        Setpoint τ̂* to send, shape (n_tau, n_omega) [N·m].

    Raises
    ------
    InputError
        The response is not strictly increasing at some speed (naming the speed and the two
        setpoints).
    """
    S, W = emap.tau_set, emap.omega
    off = np.zeros(W.size) if offset is None else np.broadcast_to(
        np.asarray(offset, dtype=float), W.shape)
    D = S[:, None] + emap.error + off[None, :]
    bad = np.argwhere(np.diff(D, axis=0) <= 0.0)
    if bad.size:
        i, j = (int(v) for v in bad[bad[:, 1].argsort(kind="stable")][0])
        note = " (filled cell)" if emap.filled[i, j] or emap.filled[i + 1, j] else ""
        raise InputError(
            f"{label}: the drive's response is not strictly increasing at ω = {_fmt(W[j])} rad/s "
            f"between the setpoints {_fmt(S[i])} and {_fmt(S[i + 1])} N·m ({desired} = "
            f"{D[i, j]:.4g} and {D[i + 1, j]:.4g} N·m){note}; the DTC map cannot be inverted "
            f"(drop these setpoints or repeat the test)")
    step = float(np.min(np.diff(S))) / 4.0 if tau_step is None else float(tau_step)
    lo, hi = float(D[0].min()), float(D[-1].max())
    n = int(np.clip(np.ceil((hi - lo) / step) + 1, 2, _MAX_TARGETS))
    target = np.linspace(lo, hi, n)
    table = np.empty((n, W.size))
    for j in range(W.size):
        table[:, j] = interp_linear(target, D[:, j], S)
    return target, table
