"""One-dimensional piecewise-linear interpolation with linear extrapolation (numpy).

The one numpy implementation of "interpolate linearly between breakpoints, continue the first and
last segment beyond the ends" of rptcal: the NaN fill of the C_h/η tables outside the stability
limits (:func:`rptcal.tables.fill_lines`), the DTC maps (:mod:`rptcal.dtc`) and the plant's filled
error map (:mod:`rptcal.runtime.plant_params`). The per-step kernels of the runtime have their own
(compiled) form on flat buffers, :func:`rptcal.runtime.lookup.lookup1d`.

Unlike :func:`numpy.interp`, which holds the end values constant beyond the ends, this continues
the end segments.
"""

from __future__ import annotations

import numpy as np

__all__ = ["interp_linear"]


def interp_linear(x, xp, fp) -> np.ndarray:
    """Piecewise-linear interpolation with linear extrapolation beyond both ends.

    Parameters
    ----------
    x : array_like
        Where to evaluate [unit of ``xp``].
    xp : array_like
        Breakpoints, strictly increasing, at least two [any].
    fp : array_like
        Values at the breakpoints [any].

    Returns
    -------
    numpy.ndarray
        The values at ``x``; beyond the ends the first / last segment is extended.

    Raises
    ------
    ValueError
        Fewer than two breakpoints.

    Examples
    --------
    >>> interp_linear([0.0, 1.5, 3.0], [1.0, 2.0], [10.0, 20.0]).tolist()
    [0.0, 15.0, 30.0]
    """
    x = np.asarray(x, dtype=float)
    xp = np.asarray(xp, dtype=float)
    fp = np.asarray(fp, dtype=float)
    if xp.size < 2:
        raise ValueError("interp_linear needs at least two breakpoints")
    i = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, xp.size - 2)
    frac = (x - xp[i]) / (xp[i + 1] - xp[i])
    return fp[i] + (fp[i + 1] - fp[i]) * frac
