"""The NaN-free form of a C_h/η table: the one rule for its cells outside the stability limits.

A table holds NaN outside each ζ line's measured λ range (SPEC §4.1). Where a consumer needs a
value everywhere — the runtime's lookups held at the stability limits
(:mod:`rptcal.runtime.rpt`) and the Simulink/MATLAB export (``Ch_filled``, ``eta_filled`` of
:mod:`rptcal.bundle.export`) — each line's NaN nodes are filled by the *linear continuation* of the
line's finite part (:func:`rptcal.interp.interp_linear` through its finite nodes: the end segments
extended, interior gaps interpolated; a line with a single finite node is constant). The finite
nodes are kept exactly, so inside the stability limits the filled table equals the table.
"""

from __future__ import annotations

import numpy as np

from rptcal.interp import interp_linear

__all__ = ["empty_line", "fill_lines"]


def empty_line(values) -> int | None:
    """Index of the first line (row) without a finite value, or None.

    Parameters
    ----------
    values : array_like
        n_zeta × n_lambda table [unit of the table].

    Returns
    -------
    int or None
    """
    empty = ~np.isfinite(np.asarray(values, dtype=float)).any(axis=1)
    return int(np.flatnonzero(empty)[0]) if empty.any() else None


def fill_lines(values, lambda_) -> np.ndarray:
    """The table with each line's NaN nodes filled by the linear continuation of its finite part.

    Parameters
    ----------
    values : array_like
        n_zeta × n_lambda table, NaN outside each line's range; every line has a finite value
        (see :func:`empty_line`) [unit of the table].
    lambda_ : array_like
        The λ breakpoints (n_lambda), strictly increasing [-].

    Returns
    -------
    numpy.ndarray
        The filled table, equal to ``values`` where that is finite [unit of the table].

    Raises
    ------
    ValueError
        A line without a finite value.
    """
    a = np.asarray(values, dtype=float)
    x = np.asarray(lambda_, dtype=float)
    out = np.array(a, dtype=float, copy=True)
    for j, row in enumerate(a):
        fin = np.isfinite(row)
        if fin.all():
            continue
        if not fin.any():
            raise ValueError(f"line [{j}] has no finite value to fill from")
        gap = ~fin
        out[j, gap] = row[fin][0] if fin.sum() == 1 else interp_linear(x[gap], x[fin], row[fin])
    return out
