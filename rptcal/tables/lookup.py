"""The lookup objects of the C_h and η tables: Table2D, RunnerTables, ModeTables (SPEC §4.1).

:class:`Table2D` is the lookup object of the tables (a hand-written bilinear interpolation on
cached Python lists for scalar calls, two ``bisect`` calls and a few float operations, and a
vectorised form; the emulator's per-step lookups are the compiled kernels of
:mod:`rptcal.runtime.rpt`, on the same nodes and weights). Between two ζ lines the value
is the linear blend of both lines' values at λ; where one of the two lines is NaN at λ (outside
its λ range) the lookup is NaN and :meth:`Table2D.inside` is False: the usable region between two
lines is the intersection of their λ ranges. On a ζ line (or a λ breakpoint) only that line (node)
is used, so the neighbours' NaN do not spread onto it.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rptcal.errors import InputError

if TYPE_CHECKING:
    from rptcal.tables.four_quadrant import FourQuadrant

__all__ = ["QUANTITIES", "Table2D", "RunnerTables", "ModeTables"]

#: The two tables of a runner: head coefficient and efficiency
QUANTITIES = ("Ch", "eta")

_NAN = math.nan


def _breakpoints(name: str, values: Any, minimum: int) -> np.ndarray:
    arr = np.array(values, dtype=float, copy=True).ravel()
    if arr.size < minimum:
        raise InputError(f"table: '{name}' needs at least {minimum} breakpoints, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"table: '{name}' breakpoints must be finite")
    if arr.size > 1 and not np.all(np.diff(arr) > 0.0):
        i = int(np.flatnonzero(np.diff(arr) <= 0.0)[0])
        raise InputError(f"table: '{name}' breakpoints must be strictly increasing "
                         f"({arr[i]!r} then {arr[i + 1]!r} at index {i + 1})")
    return arr


def _broadcast(lam, zeta) -> tuple[np.ndarray, np.ndarray]:
    return np.broadcast_arrays(np.asarray(lam, dtype=float), np.asarray(zeta, dtype=float))


def _finite_range(x: np.ndarray, finite: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last breakpoint where each line is finite (NaN for a line without a value)."""
    lo = np.full(finite.shape[0], np.nan)
    hi = np.full(finite.shape[0], np.nan)
    for j in range(finite.shape[0]):
        idx = np.flatnonzero(finite[j])
        if idx.size:
            lo[j], hi[j] = x[idx[0]], x[idx[-1]]
    return lo, hi


class Table2D:
    """A 2D lookup table f(λ, ζ) with bilinear interpolation and stability limits (SPEC §4.1).

    Parameters
    ----------
    lambda_ : array_like
        λ breakpoints, strictly increasing, at least 2 [-].
    zeta : array_like
        ζ breakpoints (the ζ lines), strictly increasing, at least 2 [-].
    values : array_like
        Table values of shape (n_zeta, n_lambda); NaN where a line is not defined [unit of f].
    lambda_min, lambda_max : array_like, optional
        Stability limits, the λ range of each ζ line (n_zeta) [-]. Default: the first and last
        λ breakpoint where the line is finite.
    name : str
        What the table holds (for messages and ``repr``).

    Notes
    -----
    ``table(lam, zeta)`` is the scalar lookup: NaN outside the breakpoint ranges; inside, the
    bilinear interpolation of the four surrounding nodes, where a node with zero weight (the point
    lies on its neighbour's breakpoint) is not used, so a lookup on a node returns the node value
    exactly and a NaN node does not spread onto its neighbours. Between two ζ lines the result is
    NaN where either line is NaN at λ. The scalar path is pure Python on cached lists (two
    ``bisect`` calls and a few float operations); pass Python floats for the best speed.
    :meth:`lookup` is the vectorised equivalent and returns bit-identical values.
    """

    __slots__ = ("name", "lambda_", "zeta", "values", "lambda_min", "lambda_max",
                 "_x", "_z", "_dx", "_dz", "_rows", "_lo", "_hi", "_x0", "_xn", "_z0", "_zn",
                 "_dx_arr", "_dz_arr")

    def __init__(self, lambda_, zeta, values, lambda_min=None, lambda_max=None, *,
                 name: str = "") -> None:
        x = _breakpoints("lambda", lambda_, 2)
        z = _breakpoints("zeta", zeta, 2)
        v = np.array(values, dtype=float, copy=True)
        if v.shape != (z.size, x.size):
            raise InputError(f"table {name or ''}: values have shape {v.shape}, expected "
                             f"(n_zeta, n_lambda) = ({z.size}, {x.size})".replace("  ", " "))
        if np.any(np.isinf(v)):
            raise InputError(f"table {name}: values must be finite or NaN, not infinite")
        if lambda_min is None or lambda_max is None:
            lo_d, hi_d = _finite_range(x, np.isfinite(v))
        lo = lo_d if lambda_min is None else np.array(lambda_min, dtype=float).ravel()
        hi = hi_d if lambda_max is None else np.array(lambda_max, dtype=float).ravel()
        for label, arr in (("lambda_min", lo), ("lambda_max", hi)):
            if arr.size != z.size:
                raise InputError(f"table {name}: '{label}' has {arr.size} values, expected "
                                 f"n_zeta = {z.size}")
        ok = np.isfinite(lo) & np.isfinite(hi)
        if not np.all(ok):
            j = int(np.flatnonzero(~ok)[0])
            raise InputError(f"table {name}: ζ line {z[j]:g} has no finite value (no λ range)")
        if not np.all(lo <= hi):
            j = int(np.flatnonzero(lo > hi)[0])
            raise InputError(f"table {name}: ζ line {z[j]:g}: lambda_min {lo[j]:g} > "
                             f"lambda_max {hi[j]:g}")
        for arr in (x, z, v, lo, hi):
            arr.setflags(write=False)
        self.name = str(name)
        self.lambda_ = x
        self.zeta = z
        self.values = v
        self.lambda_min = lo
        self.lambda_max = hi
        # cached Python lists for the scalar path
        self._x = x.tolist()
        self._z = z.tolist()
        self._dx = np.diff(x).tolist()
        self._dz = np.diff(z).tolist()
        self._rows = [row.tolist() for row in v]
        self._lo = lo.tolist()
        self._hi = hi.tolist()
        self._x0, self._xn = self._x[0], self._x[-1]
        self._z0, self._zn = self._z[0], self._z[-1]
        # padded spacings for the vectorised path (the pad is never used with a non-zero offset)
        self._dx_arr = np.append(np.diff(x), 1.0)
        self._dz_arr = np.append(np.diff(z), 1.0)

    # -- scalar lookups ------------------------------------------------------------------------

    def _cell(self, lam: float, zeta: float):
        """Where (λ, ζ) lies: ``(j, k, d, u, e)`` or None outside the breakpoint ranges.

        j, k: the ζ line and λ interval; d = λ − λ_k and u = d/Δλ_k (0 when d is 0); e = ζ − ζ_j.
        Tables on the same breakpoints share it (:class:`RunnerTables`).
        """
        if not (self._x0 <= lam <= self._xn and self._z0 <= zeta <= self._zn):
            return None
        x = self._x
        k = bisect_right(x, lam) - 1
        j = bisect_right(self._z, zeta) - 1
        d = lam - x[k]
        return j, k, d, (d / self._dx[k] if d else 0.0), zeta - self._z[j]

    def _blend(self, cell) -> float:
        """The bilinear interpolation at a :meth:`_cell` (zero-weight nodes unused)."""
        j, k, d, u, e = cell
        row = self._rows[j]
        f0 = row[k] + u * (row[k + 1] - row[k]) if d else row[k]
        if not e:
            return f0
        row = self._rows[j + 1]
        f1 = row[k] + u * (row[k + 1] - row[k]) if d else row[k]
        return f0 + (e / self._dz[j]) * (f1 - f0)

    def __call__(self, lam: float, zeta: float) -> float:
        """The interpolated value at (λ, ζ), NaN outside the table or where a line is undefined.

        Parameters
        ----------
        lam : float
            Tip speed ratio of the table's runner [-].
        zeta : float
            Speed ratio ω2/ω1 [-].

        Returns
        -------
        float
            The bilinear interpolation [unit of the table].
        """
        cell = self._cell(lam, zeta)
        return _NAN if cell is None else self._blend(cell)

    def _line(self, zeta: float) -> int:
        """Index j of the ζ line at or below ``zeta``; -1 outside [zeta_min, zeta_max]."""
        if not (self._z0 <= zeta <= self._zn):
            return -1
        return bisect_right(self._z, zeta) - 1

    def inside(self, lambda_: float, zeta: float) -> bool:
        """Whether (λ, ζ) lies inside the stability limits, where the table is defined.

        True when ζ lies in [zeta_min, zeta_max] and λ lies within the stability limits linearly
        interpolated in ζ between the two neighbouring lines *and* within the λ range of each of
        those lines that has a non-zero weight at ζ (so :meth:`__call__` is finite there for a
        table whose lines are finite on their limits). Because the interpolated limits always
        enclose the intersection of the two lines' ranges, the test is equivalent to
        ``max(lo_j, lo_j+1) ≤ λ ≤ min(hi_j, hi_j+1)`` between lines and ``lo_j ≤ λ ≤ hi_j`` on
        line j.

        Parameters
        ----------
        lambda_ : float
            Tip speed ratio of the table's runner [-].
        zeta : float
            Speed ratio ω2/ω1 [-].

        Returns
        -------
        bool
        """
        j = self._line(zeta)
        if j < 0 or not (self._lo[j] <= lambda_ <= self._hi[j]):
            return False
        if zeta == self._z[j]:
            return True
        return self._lo[j + 1] <= lambda_ <= self._hi[j + 1]

    def limits(self, zeta: float) -> tuple[float, float]:
        """The stability limits at ζ, linearly interpolated between the lines.

        Parameters
        ----------
        zeta : float
            Speed ratio [-].

        Returns
        -------
        (float, float)
            ``(lambda_min, lambda_max)`` [-]; NaN outside [zeta_min, zeta_max]. Note that between
            two lines the table is defined only on the intersection of their ranges, a subset of
            this interval (see :meth:`inside`).
        """
        j = self._line(zeta)
        if j < 0:
            return _NAN, _NAN
        e = zeta - self._z[j]
        lo, hi = self._lo[j], self._hi[j]
        if not e:
            return lo, hi
        t = e / self._dz[j]
        return lo + t * (self._lo[j + 1] - lo), hi + t * (self._hi[j + 1] - hi)

    def disjoint_lines(self) -> list[tuple[int, int]]:
        """Neighbouring ζ lines whose measured λ ranges do not overlap.

        Between two such lines no λ lies inside both stability ranges, so every lookup there is
        NaN (see :meth:`inside`).

        Returns
        -------
        list of (int, int)
            Index pairs ``(j, j + 1)`` into :attr:`zeta`, in order.
        """
        lo, hi = self.lambda_min, self.lambda_max
        return [(j, j + 1) for j in range(len(self.zeta) - 1)
                if hi[j] < lo[j + 1] or hi[j + 1] < lo[j]]

    # -- vectorised ------------------------------------------------------------------------------

    def lookup(self, lam, zeta) -> np.ndarray:
        """Vectorised :meth:`__call__` (the same arithmetic, bit-identical results).

        Parameters
        ----------
        lam : array_like
            Tip speed ratios [-].
        zeta : array_like
            Speed ratios, broadcast against ``lam`` [-].

        Returns
        -------
        numpy.ndarray
            Interpolated values, NaN outside the table [unit of the table].
        """
        lam, zeta = _broadcast(lam, zeta)
        x, z, v = self.lambda_, self.zeta, self.values
        ok = (lam >= x[0]) & (lam <= x[-1]) & (zeta >= z[0]) & (zeta <= z[-1])
        lam_c = np.where(ok, lam, x[0])
        zeta_c = np.where(ok, zeta, z[0])
        k = np.searchsorted(x, lam_c, side="right") - 1
        j = np.searchsorted(z, zeta_c, side="right") - 1
        kp = np.minimum(k + 1, x.size - 1)
        jp = np.minimum(j + 1, z.size - 1)
        d = lam_c - x[k]
        e = zeta_c - z[j]
        with np.errstate(invalid="ignore"):
            u = d / self._dx_arr[k]
            f0 = np.where(d != 0.0, v[j, k] + u * (v[j, kp] - v[j, k]), v[j, k])
            f1 = np.where(d != 0.0, v[jp, k] + u * (v[jp, kp] - v[jp, k]), v[jp, k])
            t = e / self._dz_arr[j]
            out = np.where(e != 0.0, f0 + t * (f1 - f0), f0)
        out = np.where(ok, out, np.nan)
        return out if out.ndim else float(out)

    def inside_array(self, lam, zeta) -> np.ndarray:
        """Vectorised :meth:`inside`.

        Parameters
        ----------
        lam, zeta : array_like
            Tip speed ratios and speed ratios, broadcast against each other [-].

        Returns
        -------
        numpy.ndarray of bool
        """
        lam, zeta = _broadcast(lam, zeta)
        z = self.zeta
        okz = (zeta >= z[0]) & (zeta <= z[-1])
        zeta_c = np.where(okz, zeta, z[0])
        j = np.searchsorted(z, zeta_c, side="right") - 1
        jp = np.minimum(j + 1, z.size - 1)
        lo, hi = self.lambda_min, self.lambda_max
        in0 = (lam >= lo[j]) & (lam <= hi[j])
        in1 = (lam >= lo[jp]) & (lam <= hi[jp])
        on_line = zeta_c == z[j]
        return okz & in0 & (on_line | in1)

    # -- misc ------------------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        """(n_zeta, n_lambda)."""
        return self.values.shape

    def same_grid(self, other: Table2D) -> bool:
        """Whether ``other`` has the same breakpoints and stability limits."""
        return (np.array_equal(self.lambda_, other.lambda_) and np.array_equal(self.zeta, other.zeta)
                and np.array_equal(self.lambda_min, other.lambda_min)
                and np.array_equal(self.lambda_max, other.lambda_max))

    def __repr__(self) -> str:
        return (f"Table2D({self.name or 'f'}: {self.zeta.size} ζ lines {self._z0:g}…{self._zn:g}, "
                f"{self.lambda_.size} λ breakpoints {self._x0:g}…{self._xn:g})")


class RunnerTables:
    """C_h and η tables of one runner in one mode, on the same breakpoints.

    Parameters
    ----------
    Ch : Table2D
        Head coefficient C_h(λ_i, ζ), eq. (1) [-].
    eta : Table2D
        Hydraulic efficiency η(λ_i, ζ) [-].
    attrs : dict, optional
        Metadata of the table group (``n_runs``, ``fit_rmse_Ch``…).

    Notes
    -----
    Calling the object, ``runner_tables(lam, zeta) -> (Ch, eta)``, looks both tables up with one
    pair of ``bisect`` calls (the emulator's per-step path).
    """

    __slots__ = ("Ch", "eta", "attrs", "_shared")

    def __init__(self, Ch: Table2D, eta: Table2D, attrs: Mapping[str, Any] | None = None) -> None:
        self.Ch = Ch
        self.eta = eta
        self.attrs = dict(attrs or {})
        self._shared = Ch.same_grid(eta)

    def __call__(self, lam: float, zeta: float) -> tuple[float, float]:
        """``(C_h, η)`` at (λ, ζ); NaN where the tables are undefined (see :class:`Table2D`).

        Parameters
        ----------
        lam : float
            Tip speed ratio of this runner [-].
        zeta : float
            Speed ratio ω2/ω1 [-].

        Returns
        -------
        (float, float)
            Head coefficient [-] and efficiency [-].
        """
        if not self._shared:
            return self.Ch(lam, zeta), self.eta(lam, zeta)
        cell = self.Ch._cell(lam, zeta)
        if cell is None:
            return _NAN, _NAN
        return self.Ch._blend(cell), self.eta._blend(cell)

    def inside(self, lam: float, zeta: float) -> bool:
        """Stability-limit test of this runner (see :meth:`Table2D.inside`)."""
        return self.Ch.inside(lam, zeta)

    def __getitem__(self, quantity: str) -> Table2D:
        if quantity == "Ch":
            return self.Ch
        if quantity == "eta":
            return self.eta
        raise KeyError(quantity)

    def __repr__(self) -> str:
        return f"RunnerTables(Ch={self.Ch!r}, eta={self.eta!r})"


@dataclass
class ModeTables:
    """The tables of both runners in one mode.

    Attributes
    ----------
    mode : str
        ``pump`` or ``turbine``.
    runner1, runner2 : RunnerTables
        Runner 1 (axis λ1) and runner 2 (axis λ2 = ζ·λ1).
    four_quadrant : FourQuadrant or None
        The four-quadrant tables WH, WB of both runners in this mode's frame
        (:mod:`rptcal.tables.four_quadrant`), or None (a table set or bundle without them,
        e.g. of schema 1.0).
    """

    mode: str
    runner1: RunnerTables
    runner2: RunnerTables
    four_quadrant: FourQuadrant | None = None

    def runner(self, i: int | str) -> RunnerTables:
        """The tables of runner ``i`` (1, 2, ``"runner1"`` or ``"runner2"``)."""
        key = f"runner{i}" if isinstance(i, int) else str(i)
        if key == "runner1":
            return self.runner1
        if key == "runner2":
            return self.runner2
        raise KeyError(i)

    def inside(self, lambda1: float, lambda2: float, zeta: float) -> bool:
        """Both runners inside their stability limits (λ_i on runner i's axis)."""
        return self.runner1.Ch.inside(lambda1, zeta) and self.runner2.Ch.inside(lambda2, zeta)
