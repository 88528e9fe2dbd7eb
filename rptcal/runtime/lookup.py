"""Flat parameter buffers and the table lookups of the runtime kernels.

The emulator's per-step path (rptcal.runtime) is written as *kernels* (see
:func:`rptcal.integrator.kernel`): functions on floats and one flat float buffer ``P`` of
parameters, compiled by numba when it is present and plain Python otherwise. This module packs
tables into such a buffer (:class:`Pack`) and looks them up:

* an *axis* block: breakpoints plus a uniform acceleration grid, so that :func:`locate` finds the
  interval of a value in O(1) (a cell index and at most a step or two) instead of a bisection;
* :func:`lookup1d`: a 1-D table with linear inter- and extrapolation (the friction tables of SPEC
  §4.2, :class:`rptcal.friction.FrictionTable`);
* :func:`lookup2d`: a 2-D table with bilinear inter- and extrapolation in both axes (the DTC
  calibration and error maps of SPEC §4.3, :class:`rptcal.dtc.DTCCalibration` and
  :class:`rptcal.dtc.DTCErrorMap`), the same arithmetic as those classes.

The C_h, η tables with stability limits are packed and looked up in :mod:`rptcal.runtime.rpt`.

Block layouts (offsets relative to the block's own offset ``o`` in ``P``; offsets of appended
arrays are stored as floats):

* axis: ``[n, x0, 1/h, m, off_x, off_acc, off_inv]`` with ``x`` the n breakpoints, ``inv`` the
  n − 1 inverse interval lengths and ``acc`` the m acceleration cells of width h;
* 1-D table: ``[off_axis, off_y, off_slope, odd]``;
* 2-D table: ``[off_axis_x, off_axis_y, off_v, odd]``, ``v`` row-major (n_x × n_y).
"""

from __future__ import annotations

from bisect import bisect_right

import numpy as np

from rptcal.errors import InputError
from rptcal.integrator import kernel, kernel_buffer

__all__ = ["Pack", "pack_axis", "pack_table1d", "pack_table2d", "locate", "lookup1d", "lookup2d",
           "lookup2d_odd"]

# axis block
A_N = 0
A_X0 = 1
A_INVH = 2
A_M = 3
A_XS = 4
A_ACC = 5
A_INV = 6
AXIS_SIZE = 7


class Pack:
    """A flat float buffer under construction: ``size`` fixed slots, then appended arrays.

    The values are kept as the float64 arrays appended (a list of floats converted back into
    one array cost some 12 ms per closed-loop buffer of 246 000 values, a third of a run's set-up);
    :meth:`buffer` joins them.

    Parameters
    ----------
    size : int
        Number of fixed slots (zero-initialised).
    """

    def __init__(self, size: int) -> None:
        n = int(size)
        self._chunks: list[np.ndarray] = [np.zeros(n)] if n else []
        self._starts: list[int] = [0] if n else []
        self._n = n

    @classmethod
    def of(cls, values) -> Pack:
        """A pack that starts with ``values`` (a copy), e.g. a packed part kept for reuse."""
        pack = cls(0)
        pack.append(values)
        return pack

    def __len__(self) -> int:
        return self._n

    def _where(self, slot: int) -> tuple[np.ndarray, int]:
        slot = int(slot)
        if not 0 <= slot < self._n:
            raise IndexError(f"pack slot {slot} outside 0..{self._n - 1}")
        k = bisect_right(self._starts, slot) - 1
        return self._chunks[k], slot - self._starts[k]

    def set(self, slot: int, value: float) -> None:
        """Set a fixed slot (or any earlier position) to ``value``."""
        chunk, i = self._where(slot)
        chunk[i] = float(value)

    def get(self, slot: int) -> float:
        """The value at position ``slot``."""
        chunk, i = self._where(slot)
        return float(chunk[i])

    def append(self, values) -> int:
        """Append values; returns the offset of the first one."""
        off = self._n
        arr = np.array(values, dtype=float).ravel()       # a copy: later changes stay outside
        if arr.size:
            self._chunks.append(arr)
            self._starts.append(off)
            self._n += arr.size
        return off

    def values(self) -> np.ndarray:
        """Every value so far, as one new float64 array."""
        return np.concatenate(self._chunks) if self._chunks else np.zeros(0)

    @property
    def data(self) -> list[float]:
        """Every value so far as a list of floats (a copy; :meth:`values` is faster)."""
        return self.values().tolist()

    def buffer(self):
        """The kernel buffer (float64 array or list, see :func:`rptcal.integrator.kernel_buffer`)."""
        return kernel_buffer(self.values())


def _axis_values(name: str, x) -> np.ndarray:
    xs = np.asarray(x, dtype=float).ravel()
    if xs.size < 2:
        raise InputError(f"{name}: needs at least 2 breakpoints, got {xs.size}")
    if not np.all(np.isfinite(xs)) or not np.all(np.diff(xs) > 0.0):
        raise InputError(f"{name}: breakpoints must be finite and strictly increasing")
    return xs


def pack_axis(pack: Pack, x, name: str = "axis") -> int:
    """Append an axis block for the breakpoints ``x``; returns its offset.

    Parameters
    ----------
    pack : Pack
        The buffer under construction.
    x : array_like
        Breakpoints, finite and strictly increasing, at least 2 [unit of the axis].
    name : str
        For error messages.

    Returns
    -------
    int
        Offset of the axis block.
    """
    xs = _axis_values(name, x)
    n = xs.size
    m = 4 * (n - 1)
    h = (xs[-1] - xs[0]) / m
    starts = xs[0] + h * np.arange(m)
    acc = np.clip(np.searchsorted(xs, starts, side="right") - 1, 0, n - 2)
    o = pack.append(np.zeros(AXIS_SIZE))
    pack.set(o + A_N, n)
    pack.set(o + A_X0, xs[0])
    pack.set(o + A_INVH, 1.0 / h)
    pack.set(o + A_M, m)
    pack.set(o + A_XS, pack.append(xs))
    pack.set(o + A_ACC, pack.append(acc))
    pack.set(o + A_INV, pack.append(1.0 / np.diff(xs)))
    return o


def pack_table1d(pack: Pack, x, y, name: str = "table", *, odd: bool = False) -> int:
    """Append a 1-D table (linear inter- and extrapolation); returns its block offset.

    Parameters
    ----------
    pack : Pack
        The buffer under construction.
    x : array_like
        Breakpoints [unit of x].
    y : array_like
        Values at the breakpoints, finite [unit of y].
    name : str
        For error messages.
    odd : bool
        Stored in the block for callers that extend the table as an odd function
        (:func:`rptcal.runtime.correction.friction_table_torque`); :func:`lookup1d` ignores it.
    """
    xs = _axis_values(name, x)
    ys = np.asarray(y, dtype=float).ravel()
    if ys.shape != xs.shape or not np.all(np.isfinite(ys)):
        raise InputError(f"{name}: needs one finite value per breakpoint")
    o = pack.append(np.zeros(4))
    pack.set(o, pack_axis(pack, xs, name))
    pack.set(o + 1, pack.append(ys))
    pack.set(o + 2, pack.append(np.diff(ys) / np.diff(xs)))
    pack.set(o + 3, 1.0 if odd else 0.0)
    return o


def pack_table2d(pack: Pack, x, y, values, name: str = "table", *, odd: bool = False) -> int:
    """Append a 2-D table (bilinear inter- and extrapolation); returns its block offset.

    With ``odd`` the block is flagged for :func:`lookup2d_odd`: a map measured in one rotation
    direction (second axis ≥ 0) that is odd, ``v(x, −y) = −v(−x, y)`` (the DTC error and
    calibration maps, issue #16).

    Parameters
    ----------
    pack : Pack
        The buffer under construction.
    x, y : array_like
        Breakpoints of the first (row) and second (column) axis.
    values : array_like
        Finite values, shape (n_x, n_y).
    name : str
        For error messages.
    """
    xs = _axis_values(f"{name} (first axis)", x)
    ys = _axis_values(f"{name} (second axis)", y)
    v = np.asarray(values, dtype=float)
    if v.shape != (xs.size, ys.size) or not np.all(np.isfinite(v)):
        raise InputError(f"{name}: values must be finite with shape ({xs.size}, {ys.size})")
    o = pack.append(np.zeros(4))
    pack.set(o + 3, 1.0 if odd else 0.0)
    pack.set(o, pack_axis(pack, xs, name))
    pack.set(o + 1, pack_axis(pack, ys, name))
    pack.set(o + 2, pack.append(v))
    return o


@kernel
def locate(P, oa, x):
    """Index k of the interval [x_k, x_k+1] holding ``x``, clamped to [0, n − 2].

    Below the first breakpoint (or for NaN) k = 0, above the last k = n − 2, so the callers'
    linear formulas extrapolate from the end intervals.

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    oa : int
        Offset of the axis block.
    x : float
        The value [unit of the axis].

    Returns
    -------
    int
    """
    n = int(P[oa + A_N])
    c = (x - P[oa + A_X0]) * P[oa + A_INVH]
    if not c >= 0.0:
        return 0
    m = P[oa + A_M]
    if c >= m:
        return n - 2
    xs = int(P[oa + A_XS])
    k = int(P[int(P[oa + A_ACC]) + int(c)])
    while k < n - 2 and P[xs + k + 1] <= x:
        k += 1
    while k > 0 and P[xs + k] > x:
        k -= 1
    return k


@kernel
def lookup1d(P, o, x):
    """Value of the 1-D table at ``o`` for ``x`` (linear inter- and extrapolation).

    Parameters
    ----------
    P : buffer
        Parameter buffer.
    o : int
        Offset of the table block.
    x : float
        Abscissa [unit of x].

    Returns
    -------
    float
        [unit of y].
    """
    oa = int(P[o])
    k = locate(P, oa, x)
    xk = P[int(P[oa + A_XS]) + k]
    return P[int(P[o + 1]) + k] + P[int(P[o + 2]) + k] * (x - xk)


@kernel
def lookup2d(P, o, x, y):
    """Value of the 2-D table at ``o`` for (x, y) (bilinear inter- and extrapolation).

    Parameters
    ----------
    P, o : buffer, int
        Parameter buffer and the offset of the table block in it.
    x, y : float
        Coordinates on the first and second axis.

    Returns
    -------
    float
    """
    ax = int(P[o])
    ay = int(P[o + 1])
    i = locate(P, ax, x)
    j = locate(P, ay, y)
    fx = (x - P[int(P[ax + A_XS]) + i]) * P[int(P[ax + A_INV]) + i]
    fy = (y - P[int(P[ay + A_XS]) + j]) * P[int(P[ay + A_INV]) + j]
    ny = int(P[ay + A_N])
    v = int(P[o + 2]) + i * ny + j
    a = P[v] + (P[v + 1] - P[v]) * fy
    b = P[v + ny] + (P[v + ny + 1] - P[v + ny]) * fy
    return a + (b - a) * fx


@kernel
def lookup2d_odd(P, o, x, y):
    """:func:`lookup2d`, mirrored for y < 0 when the block is flagged odd: ``−v(−x, −y)``.

    A map measured at y ≥ 0 only (the rotation speed of a DTC map) is continued into the other
    direction by its symmetry, not extrapolated across zero.
    """
    if y < 0.0 and P[o + 3] > 0.5:
        return -lookup2d(P, o, -x, -y)
    return lookup2d(P, o, x, y)
