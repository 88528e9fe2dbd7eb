"""C_h and η lookup tables of the CR RPT (paper §3.1, eq. 1–3, Fig. 4; SPEC §4.1).

The quasi-steady-state RPT model describes each runner i by its head coefficient C_hi (eq. 1) and
hydraulic efficiency η_i as functions of the runner's own tip speed ratio λ_i (eq. 2) and the speed
ratio ζ = ω2/ω1, stored as 2D lookup tables with linear interpolation (paper §3.1). This module
builds those tables from a set of steady CFD runs and looks them up.

Table layout (SPEC §4.1)
------------------------
Per mode and runner: breakpoints ``zeta`` (the ζ lines, strictly increasing) and ``lambda`` (one λ
grid common to every line), values ``Ch`` and ``eta`` of shape (n_zeta, n_lambda), NaN outside
the λ range of a line, and the stability limits ``lambda_min``, ``lambda_max`` (n_zeta), the λ
range of each line. The λ axis of runner i is that runner's own λ_i (λ2 = ζ·λ1), so the two
runners of a mode have different λ grids but the same ζ lines.

Building from ζ lines
---------------------
Runs are grouped into ζ lines by single linkage: sorted by ζ, a run joins the current line when its
ζ is within ``zeta_tol`` of the previous run's and the whole line stays within ``zeta_tol``
(max − min); the line's ζ is the mean of its runs' ζ, rounded to 12 significant digits. A set is
*on ζ lines* when at least :data:`LINED_FRACTION` of its runs lie on lines of at least
:data:`MIN_RUNS_PER_LINE` runs; then every other run is an error (a run on no line, a line with
too few runs, runs that chain into a line wider than ``zeta_tol``). Otherwise the set is
*scattered* and is resampled (below).

The common λ grid of a runner is the union of every measured λ_i of every line, so that a lookup on
a line reproduces the per-line piecewise-linear interpolant through the measured runs exactly
(not just within a tolerance): every kink of every line's interpolant is a breakpoint. Each line's
values are NaN outside its own measured λ range.

Duplicated operating points (same line and λ1 within a relative :data:`DUPLICATE_RTOL`; for a
scattered set the same λ1 and ζ within that relative tolerance) are averaged (all coefficients,
λ and ζ), or rejected with ``strict=True``.

Resampling a scattered set
--------------------------
A set that is not on ζ lines is triangulated (scipy Delaunay) in the (λ1, ζ) plane, with both
coordinates scaled by their range so that the triangles do not depend on the units' scale. Lines
are placed at the multiples of ``zeta_step`` inside the hull's ζ range; the default step is the
typical data spacing in ζ, ``(ζ_max − ζ_min)/√N``, rounded down to 1, 2, 2.5 or 5 × 10^k. On each
line the λ1 breakpoints are the points where the line crosses an edge of the triangulation, with
values interpolated linearly along that edge; between two crossings the line lies in one triangle,
where the Delaunay (LinearNDInterpolator) interpolant is linear, so each line reproduces that
interpolant exactly. The stability limits of a line are the hull's λ range on it (the outermost
crossings); λ2 = ζ·λ1 on the line.

Lookups
-------
:class:`Table2D` is the fast lookup object of the emulator runtime (a hand-written bilinear
interpolation on cached Python lists, about 1 µs per scalar call). Between two ζ lines the value
is the linear blend of both lines' values at λ; where one of the two lines is NaN at λ (outside
its λ range) the lookup is NaN and :meth:`Table2D.inside` is False: the usable region between two
lines is the intersection of their λ ranges. On a ζ line (or a λ breakpoint) only that line (node)
is used, so the neighbours' NaN do not spread onto it.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rptcal.conventions import MODES, RUNNERS
from rptcal.errors import BundleError, InputError
from rptcal.io.hdf5tree import Node, Tree, norm_path

__all__ = [
    "MODES",
    "RUNNERS",
    "QUANTITIES",
    "DEFAULT_ZETA_TOL",
    "MIN_RUNS_PER_LINE",
    "DUPLICATE_RTOL",
    "LINED_FRACTION",
    "Table2D",
    "RunnerTables",
    "ModeTables",
    "TableSet",
    "OperatingPoints",
    "ZetaLine",
    "ModeBuild",
    "group_zeta_lines",
    "nice_step",
    "auto_zeta_step",
    "line_tables",
    "resample_scattered",
    "build_mode_tables",
    "table_set",
]

QUANTITIES = ("Ch", "eta")

#: Default tolerance on ζ within one line [-]
DEFAULT_ZETA_TOL = 0.005
#: Fewest operating points on one ζ line
MIN_RUNS_PER_LINE = 3
#: Relative tolerance on λ1 (and ζ for scattered sets) under which two runs are the same point [-]
DUPLICATE_RTOL = 1e-6
#: Fraction of runs on valid ζ lines above which a set counts as "on ζ lines" [-]
LINED_FRACTION = 0.5

_NAN = math.nan


# =================================================================================================
# lookup objects
# =================================================================================================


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
        finite = np.isfinite(v)
        if lambda_min is None or lambda_max is None:
            lo_d = np.full(z.size, np.nan)
            hi_d = np.full(z.size, np.nan)
            for j in range(z.size):
                idx = np.flatnonzero(finite[j])
                if idx.size:
                    lo_d[j], hi_d[j] = x[idx[0]], x[idx[-1]]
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
        if not (self._x0 <= lam <= self._xn and self._z0 <= zeta <= self._zn):
            return _NAN
        x = self._x
        k = bisect_right(x, lam) - 1
        z = self._z
        j = bisect_right(z, zeta) - 1
        row = self._rows[j]
        d = lam - x[k]
        if d:
            u = d / self._dx[k]
            f0 = row[k]
            f0 = f0 + u * (row[k + 1] - f0)
        else:
            f0 = row[k]
        e = zeta - z[j]
        if not e:
            return f0
        row = self._rows[j + 1]
        if d:
            f1 = row[k]
            f1 = f1 + u * (row[k + 1] - f1)
        else:
            f1 = row[k]
        return f0 + (e / self._dz[j]) * (f1 - f0)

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
        if not (self._z0 <= zeta <= self._zn):
            return False
        z = self._z
        j = bisect_right(z, zeta) - 1
        if not (self._lo[j] <= lambda_ <= self._hi[j]):
            return False
        if zeta == z[j]:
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
        if not (self._z0 <= zeta <= self._zn):
            return _NAN, _NAN
        z = self._z
        j = bisect_right(z, zeta) - 1
        e = zeta - z[j]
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

    def _locate(self, lam, zeta):
        lam, zeta = np.broadcast_arrays(np.asarray(lam, dtype=float),
                                        np.asarray(zeta, dtype=float))
        x, z = self.lambda_, self.zeta
        ok = (lam >= x[0]) & (lam <= x[-1]) & (zeta >= z[0]) & (zeta <= z[-1])
        lam_c = np.where(ok, lam, x[0])
        zeta_c = np.where(ok, zeta, z[0])
        k = np.searchsorted(x, lam_c, side="right") - 1
        j = np.searchsorted(z, zeta_c, side="right") - 1
        return ok, lam_c, zeta_c, k, j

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
        ok, lam_c, zeta_c, k, j = self._locate(lam, zeta)
        x, z, v = self.lambda_, self.zeta, self.values
        nx, nz = x.size, z.size
        kp = np.minimum(k + 1, nx - 1)
        jp = np.minimum(j + 1, nz - 1)
        d = lam_c - x[k]
        e = zeta_c - z[j]
        with np.errstate(invalid="ignore"):
            u = d / self._dx_arr[k]
            a0, b0 = v[j, k], v[j, kp]
            f0 = np.where(d != 0.0, a0 + u * (b0 - a0), a0)
            a1, b1 = v[jp, k], v[jp, kp]
            f1 = np.where(d != 0.0, a1 + u * (b1 - a1), a1)
            t = e / self._dz_arr[j]
            out = np.where(e != 0.0, f0 + t * (f1 - f0), f0)
        out = np.where(ok, out, np.nan)
        return out if out.ndim else float(out)

    def inside_array(self, lam, zeta) -> np.ndarray:
        """Vectorised :meth:`inside`.

        Parameters
        ----------
        lam : array_like
            Tip speed ratios [-].
        zeta : array_like
            Speed ratios, broadcast against ``lam`` [-].

        Returns
        -------
        numpy.ndarray of bool
        """
        lam, zeta = np.broadcast_arrays(np.asarray(lam, dtype=float),
                                        np.asarray(zeta, dtype=float))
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
        t = self.Ch
        if not (t._x0 <= lam <= t._xn and t._z0 <= zeta <= t._zn):
            return _NAN, _NAN
        x = t._x
        k = bisect_right(x, lam) - 1
        z = t._z
        j = bisect_right(z, zeta) - 1
        rc = t._rows[j]
        re = self.eta._rows[j]
        d = lam - x[k]
        if d:
            u = d / t._dx[k]
            c0 = rc[k]
            c0 = c0 + u * (rc[k + 1] - c0)
            h0 = re[k]
            h0 = h0 + u * (re[k + 1] - h0)
        else:
            c0 = rc[k]
            h0 = re[k]
        e = zeta - z[j]
        if not e:
            return c0, h0
        rc = t._rows[j + 1]
        re = self.eta._rows[j + 1]
        if d:
            c1 = rc[k]
            c1 = c1 + u * (rc[k + 1] - c1)
            h1 = re[k]
            h1 = h1 + u * (re[k + 1] - h1)
        else:
            c1 = rc[k]
            h1 = re[k]
        s = e / t._dz[j]
        return c0 + s * (c1 - c0), h0 + s * (h1 - h0)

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
    """

    mode: str
    runner1: RunnerTables
    runner2: RunnerTables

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


class TableSet(Mapping):
    """All C_h, η tables of a fragment or bundle: ``table_set[mode].runner1.Ch`` …

    A read-only mapping mode → :class:`ModeTables` holding the modes present.

    Parameters
    ----------
    modes : mapping
        mode → ModeTables.
    """

    def __init__(self, modes: Mapping[str, ModeTables]) -> None:
        for mode in modes:
            if mode not in MODES:
                raise InputError(f"table set: unknown mode {mode!r} (expected pump or turbine)")
        self._modes = {m: modes[m] for m in MODES if m in modes}

    def __getitem__(self, mode: str) -> ModeTables:
        try:
            return self._modes[mode]
        except KeyError:
            have = ", ".join(self._modes) or "none"
            raise KeyError(f"no {mode!r} tables (modes: {have})") from None

    def __iter__(self):
        return iter(self._modes)

    def __len__(self) -> int:
        return len(self._modes)

    def table(self, mode: str, runner: int | str, quantity: str) -> Table2D:
        """One table, e.g. ``table("pump", 1, "Ch")``."""
        return self[mode].runner(runner)[quantity]

    @classmethod
    def from_fragment_tree(cls, groups: Mapping[str, Node], *, source: str = "") -> TableSet:
        """Build the lookup objects from the groups of a fragment or bundle.

        Parameters
        ----------
        groups : mapping
            ``{group path: Node}`` as read by :func:`rptcal.io.hdf5tree.read_tree` or in
            :attr:`rptcal.io.fragment.Fragment.groups`; the groups
            ``/tables/{pump,turbine}/runner{1,2}`` are used, other groups are ignored.
        source : str
            The file the groups came from (for error messages).

        Returns
        -------
        TableSet

        Raises
        ------
        BundleError
            No table group at all, a mode with only one runner, or a group that lacks a dataset
            or holds an invalid table.
        """
        where = source or "tables"
        norm = {norm_path(k): v for k, v in groups.items()}
        modes: dict[str, ModeTables] = {}
        for mode in MODES:
            present = [r for r in RUNNERS if f"/tables/{mode}/{r}" in norm]
            if not present:
                continue
            if len(present) != 2:
                missing = next(r for r in RUNNERS if r not in present)
                raise BundleError(f"{where}: /tables/{mode}/{missing} is missing "
                                  f"(/tables/{mode}/{present[0]} is present)")
            runners = []
            for r in RUNNERS:
                path = f"/tables/{mode}/{r}"
                node = norm[path]
                need = ("lambda", "zeta", "Ch", "eta", "lambda_min", "lambda_max")
                lacking = [n for n in need if n not in node.datasets]
                if lacking:
                    raise BundleError(f"{where}: {path} lacks the dataset(s) {', '.join(lacking)}")
                ds = node.datasets
                try:
                    tabs = [Table2D(ds["lambda"], ds["zeta"], ds[q], ds["lambda_min"],
                                    ds["lambda_max"], name=f"{mode} {r} {q}")
                            for q in QUANTITIES]
                except InputError as exc:
                    raise BundleError(f"{where}: {path}: {exc}") from None
                runners.append(RunnerTables(tabs[0], tabs[1], attrs=node.attrs))
            modes[mode] = ModeTables(mode, runners[0], runners[1])
        if not modes:
            raise BundleError(f"{where}: no /tables/{{pump,turbine}}/runner{{1,2}} groups")
        return cls(modes)

    def to_tree(self) -> Tree:
        """The groups ``/tables/<mode>/<runner>`` (datasets of SPEC §4.1, the stored attrs)."""
        tree: Tree = {}
        for mode, mt in self._modes.items():
            for r in RUNNERS:
                rt = mt.runner(r)
                tree[f"/tables/{mode}/{r}"] = Node(
                    attrs=dict(rt.attrs),
                    datasets={"lambda": np.array(rt.Ch.lambda_), "zeta": np.array(rt.Ch.zeta),
                              "Ch": np.array(rt.Ch.values), "eta": np.array(rt.eta.values),
                              "lambda_min": np.array(rt.Ch.lambda_min),
                              "lambda_max": np.array(rt.Ch.lambda_max)})
        return tree

    def __repr__(self) -> str:
        return f"TableSet({', '.join(self._modes) or 'empty'})"


# =================================================================================================
# building tables from operating points
# =================================================================================================

_VALUE_NAMES = ("Ch1", "Ch2", "eta1", "eta2")


@dataclass(frozen=True)
class OperatingPoints:
    """Dimensionless operating points of one mode, one per run (eq. 1–2).

    Attributes
    ----------
    lambda1, lambda2 : numpy.ndarray
        Tip speed ratios of runner 1 and 2 [-].
    zeta : numpy.ndarray
        Speed ratio ω2/ω1 [-].
    Ch1, Ch2 : numpy.ndarray
        Head coefficients [-].
    eta1, eta2 : numpy.ndarray
        Hydraulic efficiencies [-].
    labels : tuple of str
        One description per run for messages (``"cfd.csv: row 7 (run_id P-07)"``).
    """

    lambda1: np.ndarray
    lambda2: np.ndarray
    zeta: np.ndarray
    Ch1: np.ndarray
    Ch2: np.ndarray
    eta1: np.ndarray
    eta2: np.ndarray
    labels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = None
        for name in ("lambda1", "lambda2", "zeta", *_VALUE_NAMES):
            arr = np.asarray(getattr(self, name), dtype=float).ravel()
            object.__setattr__(self, name, arr)
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise ValueError(f"operating points: '{name}' has {arr.size} values, expected {n}")
        labels = tuple(self.labels) if self.labels else tuple(f"run {i + 1}" for i in range(n))
        if len(labels) != n:
            raise ValueError(f"operating points: {len(labels)} labels for {n} runs")
        object.__setattr__(self, "labels", labels)

    def __len__(self) -> int:
        return int(self.zeta.size)

    def lam(self, runner: int) -> np.ndarray:
        """λ of runner 1 or 2 [-]."""
        return self.lambda1 if runner == 1 else self.lambda2

    def value(self, runner: int, quantity: str) -> np.ndarray:
        """``Ch`` or ``eta`` of runner 1 or 2 [-]."""
        return getattr(self, f"{quantity}{runner}")

    def subset(self, index) -> OperatingPoints:
        """The runs at ``index`` (integer array or boolean mask)."""
        idx = np.asarray(index)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        return OperatingPoints(*(getattr(self, n)[idx] for n in
                                 ("lambda1", "lambda2", "zeta", *_VALUE_NAMES)),
                               labels=tuple(self.labels[i] for i in idx))

    def as_dict(self) -> dict[str, np.ndarray]:
        """The arrays by name (``lambda1`` … ``eta2``)."""
        return {n: getattr(self, n) for n in ("lambda1", "lambda2", "zeta", *_VALUE_NAMES)}


@dataclass(frozen=True)
class ZetaLine:
    """One ζ line: its speed ratio and its points, sorted by λ1.

    Attributes
    ----------
    zeta : float
        The line's speed ratio [-].
    points : OperatingPoints
        The points of the line (after averaging duplicates), sorted by λ1.
    """

    zeta: float
    points: OperatingPoints


@dataclass
class ModeBuild:
    """The result of building one mode's tables.

    Attributes
    ----------
    mode : str
        ``pump`` or ``turbine``.
    tables : ModeTables
        The lookup tables of both runners (with their group attributes).
    lines : list of ZetaLine
        The ζ lines the tables were built from (resampled lines for a scattered set).
    points : OperatingPoints
        The measured (converged) runs, as given.
    resampled : bool
        Whether the set was scattered and resampled onto ζ lines.
    zeta_step : float or None
        The ζ step of the resampled lines [-].
    duplicates : list of tuple of str
        Labels of each group of runs averaged into one operating point.
    fit_rmse : dict
        ``{runner: {"Ch": rms, "eta": rms}}``, see :func:`build_mode_tables`.
    n_compared : int
        Number of runs in the fit RMS of each table.
    """

    mode: str
    tables: ModeTables
    lines: list[ZetaLine]
    points: OperatingPoints
    resampled: bool
    zeta_step: float | None = None
    duplicates: list[tuple[str, ...]] = field(default_factory=list)
    fit_rmse: dict[str, dict[str, float]] = field(default_factory=dict)
    n_compared: int = 0

    @property
    def n_runs(self) -> int:
        return len(self.points)


def group_zeta_lines(zeta: np.ndarray, tol: float) -> list[np.ndarray]:
    """Group runs by speed ratio: single linkage within ``tol``, in increasing ζ.

    Parameters
    ----------
    zeta : array_like
        Speed ratio of each run [-].
    tol : float
        Largest ζ gap between neighbouring runs of one group [-].

    Returns
    -------
    list of numpy.ndarray
        Indices of the runs of each group, groups in increasing ζ, members in increasing ζ.
        A group may be wider than ``tol`` (chained); callers check the span.
    """
    z = np.asarray(zeta, dtype=float)
    if z.size == 0:
        return []
    order = np.argsort(z, kind="stable")
    breaks = np.flatnonzero(np.diff(z[order]) > tol) + 1
    return [g for g in np.split(order, breaks)]


def nice_step(x: float) -> float:
    """The largest of 1, 2, 2.5, 5 × 10^k that is ≤ ``x`` (``x`` > 0)."""
    if not (x > 0.0 and math.isfinite(x)):
        raise ValueError(f"nice_step: need a positive finite value, got {x!r}")
    exponent = math.floor(math.log10(x))
    for mantissa in (5.0, 2.5, 2.0, 1.0):
        step = mantissa * 10.0**exponent
        if step <= x * (1.0 + 1e-12):
            return float(f"{step:.12g}")
    return float(f"{10.0 ** (exponent - 1) * 5.0:.12g}")  # pragma: no cover - x in [1, 10)·10^k


def auto_zeta_step(zeta: np.ndarray) -> float:
    """Default ζ step for resampling a scattered set: the typical data spacing in ζ.

    ``nice_step((ζ_max − ζ_min)/√N)``: with N points filling the (λ1, ζ) plane, about √N of them
    lie across the ζ range, so lines at that spacing keep the resolution of the data.

    Parameters
    ----------
    zeta : array_like
        Speed ratios of the runs [-].

    Returns
    -------
    float
        The step [-].
    """
    z = np.asarray(zeta, dtype=float)
    span = float(np.max(z) - np.min(z))
    return nice_step(span / math.sqrt(max(z.size, 1)))


def _mean(values: np.ndarray) -> float:
    """Mean that is exact when all values are equal (``x0 + mean(x − x0)``)."""
    v = np.asarray(values, dtype=float)
    return float(v[0] + np.mean(v - v[0]))


class _UnionFind:
    def __init__(self, n: int) -> None:
        self.parent = list(range(n))

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def union(self, a: int, b: int) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[max(ra, rb)] = min(ra, rb)

    def groups(self) -> list[list[int]]:
        out: dict[int, list[int]] = {}
        for i in range(len(self.parent)):
            out.setdefault(self.find(i), []).append(i)
        return list(out.values())


def _merge_duplicates(points: OperatingPoints, clusters: list[list[int]], *, strict: bool,
                      where: str) -> tuple[OperatingPoints, list[tuple[str, ...]]]:
    """Average each cluster of duplicate runs into one point (or raise with ``strict``)."""
    dups = [sorted(c) for c in clusters if len(c) > 1]
    if dups and strict:
        first = dups[0]
        names = " and ".join(points.labels[i] for i in first[:2])
        more = f" ({len(dups)} such groups)" if len(dups) > 1 else ""
        raise InputError(f"{names}: duplicated operating point {where}(λ1 = "
                         f"{points.lambda1[first[0]]:.6g}, ζ = {points.zeta[first[0]]:.6g}){more}; "
                         "without --strict duplicates are averaged")
    if not dups:
        return points, []
    arrays = points.as_dict()
    out: dict[str, list[float]] = {n: [] for n in arrays}
    labels: list[str] = []
    for c in sorted(clusters, key=min):
        for n, arr in arrays.items():
            out[n].append(_mean(arr[c]))
        labels.append(points.labels[c[0]] if len(c) == 1
                      else " + ".join(points.labels[i] for i in sorted(c)))
    merged = OperatingPoints(**{n: np.array(v) for n, v in out.items()}, labels=tuple(labels))
    return merged, [tuple(points.labels[i] for i in c) for c in dups]


def _line_duplicates(lam1: np.ndarray) -> list[list[int]]:
    """Clusters of runs of one line whose λ1 agree within DUPLICATE_RTOL (chained)."""
    order = np.argsort(lam1, kind="stable")
    uf = _UnionFind(lam1.size)
    s = lam1[order]
    close = np.abs(np.diff(s)) <= DUPLICATE_RTOL * np.maximum(np.abs(s[1:]), np.abs(s[:-1]))
    for i in np.flatnonzero(close):
        uf.union(int(order[i]), int(order[i + 1]))
    return uf.groups()


def _scattered_duplicates(lam1: np.ndarray, zeta: np.ndarray) -> list[list[int]]:
    """Clusters of runs whose λ1 and ζ both agree within DUPLICATE_RTOL (relative)."""
    from scipy.spatial import cKDTree

    uf = _UnionFind(lam1.size)
    with np.errstate(divide="ignore", invalid="ignore"):
        coords = np.column_stack([np.log(lam1), np.log(zeta)])
    # |Δ ln x| ≈ relative difference; Chebyshev distance bounds both coordinates at once
    for a, b in cKDTree(coords).query_pairs(DUPLICATE_RTOL, p=np.inf):
        uf.union(int(a), int(b))
    return uf.groups()


def _describe_group(points: OperatingPoints, idx: np.ndarray, limit: int = 3) -> str:
    names = [points.labels[i] for i in idx[:limit]]
    more = f" and {idx.size - limit} more" if idx.size > limit else ""
    return ", ".join(names) + more


def _split_lines(points: OperatingPoints, tol: float, mode: str
                 ) -> tuple[bool, list[np.ndarray]]:
    """Decide whether a set is on ζ lines; return (lined, the valid groups)."""
    groups = group_zeta_lines(points.zeta, tol)
    z = points.zeta
    valid = [g for g in groups if g.size >= MIN_RUNS_PER_LINE and np.ptp(z[g]) <= tol]
    on_lines = sum(g.size for g in valid)
    if on_lines < LINED_FRACTION * len(points):
        return False, groups
    centres = np.array([_mean(z[g]) for g in valid])
    for g in groups:
        if g.size >= MIN_RUNS_PER_LINE and np.ptp(z[g]) <= tol:
            continue
        if np.ptp(z[g]) > tol:
            lo, hi = g[0], g[-1]
            raise InputError(
                f"{mode} mode: runs from ζ = {z[lo]:.6g} ({points.labels[lo]}) to ζ = "
                f"{z[hi]:.6g} ({points.labels[hi]}) chain into one ζ line {np.ptp(z[g]):.3g} wide, "
                f"more than --zeta-tol {tol:g}; they are on no ζ line")
        if g.size == 1:
            i = int(g[0])
            near = centres[np.argmin(np.abs(centres - z[i]))]
            raise InputError(
                f"{points.labels[i]}: speed ratio ζ = {z[i]:.6g} is on no ζ line (nearest line "
                f"ζ = {near:.6g}, --zeta-tol {tol:g}); the {mode} runs lie on ζ lines, so a stray "
                "run cannot be resampled")
        raise InputError(
            f"{mode} mode: the ζ line at ζ = {_mean(z[g]):.6g} has only {g.size} runs "
            f"({_describe_group(points, g)}); a line needs at least {MIN_RUNS_PER_LINE}")
    return True, valid


def line_tables(lines: Sequence[ZetaLine], runner: int
                ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Tables of one runner from ζ lines: the common λ grid and each line's interpolant on it.

    Parameters
    ----------
    lines : sequence of ZetaLine
        The lines, in increasing ζ, each with at least 2 distinct λ.
    runner : {1, 2}
        The runner; its own λ_i is the table axis.

    Returns
    -------
    lambda_ : numpy.ndarray
        The common grid: the union of every measured λ_i of every line [-].
    zeta : numpy.ndarray
        The lines' ζ [-].
    values : dict
        ``{"Ch": (n_zeta, n_lambda), "eta": ...}``: each line's piecewise-linear interpolant
        through its points, evaluated on the grid, NaN outside the line's λ range [-].
    lambda_min, lambda_max : numpy.ndarray
        Each line's λ_i range (the stability limits) [-].

    Notes
    -----
    Because every λ of every line is a breakpoint, the bilinear lookup on a line equals the line's
    interpolant exactly: the kinks of the interpolant are nodes of the grid.
    """
    zeta = np.array([ln.zeta for ln in lines], dtype=float)
    grid = np.unique(np.concatenate([ln.points.lam(runner) for ln in lines]))
    values = {q: np.full((zeta.size, grid.size), np.nan) for q in QUANTITIES}
    lo = np.empty(zeta.size)
    hi = np.empty(zeta.size)
    for j, ln in enumerate(lines):
        lam = ln.points.lam(runner)
        order = np.argsort(lam, kind="stable")
        lam = lam[order]
        lo[j], hi[j] = lam[0], lam[-1]
        sel = (grid >= lam[0]) & (grid <= lam[-1])
        for q in QUANTITIES:
            f = ln.points.value(runner, q)[order]
            values[q][j, sel] = np.interp(grid[sel], lam, f)
            # the measured nodes themselves, exactly as measured
            values[q][j, np.searchsorted(grid, lam)] = f
    return grid, zeta, values, lo, hi


def _edges(simplices: np.ndarray) -> np.ndarray:
    e = np.concatenate([simplices[:, [0, 1]], simplices[:, [1, 2]], simplices[:, [0, 2]]])
    e.sort(axis=1)
    return np.unique(e, axis=0)


def resample_scattered(points: OperatingPoints, zeta_step: float | None = None, *,
                       mode: str = "") -> tuple[list[ZetaLine], float]:
    """Resample a scattered set onto ζ lines by linear Delaunay interpolation in (λ1, ζ).

    Parameters
    ----------
    points : OperatingPoints
        The runs (duplicates already averaged), not on ζ lines.
    zeta_step : float, optional
        Spacing of the lines; lines lie at the multiples of the step inside the hull's ζ range.
        Default: :func:`auto_zeta_step` [-].
    mode : str
        For messages.

    Returns
    -------
    lines : list of ZetaLine
        The resampled lines (at least 2, each with at least 3 λ points) [-].
    step : float
        The ζ step used [-].

    Raises
    ------
    InputError
        Fewer than 3 runs, runs that are collinear (no 2D hull), or fewer than 2 lines inside
        the hull at this step.

    Notes
    -----
    See the module documentation: the λ1 points of a line are its crossings with the edges of the
    triangulation, so each line holds the Delaunay interpolant exactly; the λ range of a line is the
    hull's. λ2 = ζ·λ1 on each line.
    """
    from scipy.spatial import Delaunay, QhullError

    n = len(points)
    who = f"{mode} mode: " if mode else ""
    if n < 3:
        raise InputError(f"{who}{n} run{'' if n == 1 else 's'}, neither on ζ lines nor "
                         "resamplable (a scattered set needs at least 3 runs)")
    lam1, zeta = points.lambda1, points.zeta
    span_l, span_z = float(np.ptp(lam1)), float(np.ptp(zeta))
    if not (span_l > 0.0 and span_z > 0.0):
        raise InputError(f"{who}the {n} runs are neither on ζ lines nor resamplable (all at one "
                         f"{'λ1' if span_l == 0 else 'ζ'}; no 2D hull)")
    scaled = np.column_stack([(lam1 - lam1.min()) / span_l, (zeta - zeta.min()) / span_z])
    try:
        tri = Delaunay(scaled)
    except QhullError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "qhull failed"
        raise InputError(f"{who}the {n} runs are neither on ζ lines nor resamplable "
                         f"(Delaunay triangulation failed: {first})") from None
    edges = _edges(tri.simplices)
    step = float(zeta_step) if zeta_step is not None else auto_zeta_step(zeta)
    if not (step > 0.0 and math.isfinite(step)):
        raise InputError(f"--zeta-step must be a positive number, got {zeta_step!r}")
    z_lo, z_hi = float(zeta.min()), float(zeta.max())
    k0 = math.ceil(z_lo / step - 1e-9)
    k1 = math.floor(z_hi / step + 1e-9)
    za, zb = zeta[edges[:, 0]], zeta[edges[:, 1]]
    la, lb = lam1[edges[:, 0]], lam1[edges[:, 1]]
    vals = {name: points.as_dict()[name] for name in _VALUE_NAMES}
    lines: list[ZetaLine] = []
    for k in range(k0, k1 + 1):
        zl = float(f"{k * step:.12g}")
        if not (z_lo <= zl <= z_hi):
            continue
        crossing = (np.minimum(za, zb) <= zl) & (np.maximum(za, zb) >= zl) & (za != zb)
        w = (zl - za[crossing]) / (zb[crossing] - za[crossing])
        lam = la[crossing] + w * (lb[crossing] - la[crossing])
        cols = {}
        for name, v in vals.items():
            va, vb = v[edges[crossing, 0]], v[edges[crossing, 1]]
            cols[name] = va + w * (vb - va)
        flat = (za == zl) & (zb == zl)           # an edge lying on the line: its two vertices
        if np.any(flat):
            ends = np.unique(edges[flat].ravel())
            lam = np.concatenate([lam, lam1[ends]])
            for name, v in vals.items():
                cols[name] = np.concatenate([cols[name], v[ends]])
        if lam.size == 0:
            continue
        order = np.argsort(lam, kind="stable")
        lam = lam[order]
        cols = {name: c[order] for name, c in cols.items()}
        keep = np.concatenate([[True], np.diff(lam) > 1e-12 * span_l])
        lam = lam[keep]
        cols = {name: c[keep] for name, c in cols.items()}
        if lam[-1] - lam[0] <= 1e-9 * span_l:
            continue                              # the line only touches the hull
        while lam.size < MIN_RUNS_PER_LINE:       # a line across one triangle: add midpoints
            i = int(np.argmax(np.diff(lam)))
            mid = 0.5 * (lam[i] + lam[i + 1])
            lam = np.insert(lam, i + 1, mid)
            cols = {name: np.insert(c, i + 1, 0.5 * (c[i] + c[i + 1])) for name, c in cols.items()}
        pts = OperatingPoints(lambda1=lam, lambda2=zl * lam, zeta=np.full(lam.size, zl),
                              labels=tuple(f"resampled ζ={zl:g} #{i + 1}" for i in range(lam.size)),
                              **cols)
        lines.append(ZetaLine(zl, pts))
    if len(lines) < 2:
        raise InputError(f"{who}the scattered runs span ζ = {z_lo:.6g}…{z_hi:.6g}, which holds "
                         f"fewer than 2 lines at the ζ step {step:g}; give a smaller --zeta-step")
    return lines, step


def _rms(residual: np.ndarray) -> float:
    r = residual[np.isfinite(residual)]
    return float(np.sqrt(np.mean(r**2))) if r.size else math.nan


def build_mode_tables(points: OperatingPoints, *, mode: str, zeta_tol: float = DEFAULT_ZETA_TOL,
                      strict: bool = False, zeta_step: float | None = None,
                      n_excluded: int = 0) -> ModeBuild:
    """Build the C_h and η tables of both runners of one mode (SPEC §4.1, paper §3.1).

    Parameters
    ----------
    points : OperatingPoints
        The converged runs of the mode, already checked (0 < η ≤ 1, C_h > 0, λ > 0, ζ > 0).
    mode : {"pump", "turbine"}
        The mode.
    zeta_tol : float
        ζ tolerance of a line (see :func:`group_zeta_lines` and the module notes) [-].
    strict : bool
        Reject duplicated operating points instead of averaging them.
    zeta_step : float, optional
        ζ step of the lines if the set is scattered and resampled [-].
    n_excluded : int
        Runs of this mode excluded before (not converged), stored in the group attributes.

    Returns
    -------
    ModeBuild
        The tables, the lines, and the fit statistics.

    Raises
    ------
    InputError
        A run on no line, a line with fewer than 3 (distinct) runs, lines chained wider than
        ``zeta_tol``, duplicates with ``strict``, fewer than 2 ζ lines, or a scattered set that
        cannot be resampled. The message names the runs.

    Notes
    -----
    ``fit_rmse`` (per runner, ``Ch`` and ``eta``) is the root mean square of
    ``table(λ_i, ζ) − measured`` over the measured runs of the mode, each run counted once
    (duplicates individually). For a set on ζ lines the lookup is at the run's λ_i and the ζ of its
    line, so the RMS measures only what the table loses on the lines: 0 to round-off since every
    measured λ is a breakpoint, and the scatter of averaged duplicates about their mean. For a
    resampled set the lookup is at the run's own (λ_i, ζ), over the runs where the table is
    defined, so it measures the interpolation error of the ζ lines between the data.
    """
    if mode not in MODES:
        raise InputError(f"unknown mode {mode!r} (expected pump or turbine)")
    if not (zeta_tol > 0.0 and math.isfinite(zeta_tol)):
        raise InputError(f"--zeta-tol must be a positive number, got {zeta_tol!r}")
    if len(points) == 0:
        raise InputError(f"{mode} mode: no runs")
    lined, groups = _split_lines(points, zeta_tol, mode)
    duplicates: list[tuple[str, ...]] = []
    lines: list[ZetaLine] = []
    step: float | None = None
    if lined:
        run_line = np.full(len(points), -1)
        for g in groups:
            sub = points.subset(g)
            merged, dups = _merge_duplicates(sub, [[int(i) for i in c] for c in
                                                   _line_duplicates(sub.lambda1)],
                                             strict=strict, where=f"on the {mode} ζ line ")
            duplicates += dups
            if len(merged) < MIN_RUNS_PER_LINE:
                raise InputError(
                    f"{mode} mode: the ζ line at ζ = {_mean(sub.zeta):.6g} has only "
                    f"{len(merged)} distinct operating points after averaging duplicates "
                    f"({_describe_group(sub, np.arange(len(sub)))}); a line needs at least "
                    f"{MIN_RUNS_PER_LINE}")
            order = np.argsort(merged.lambda1, kind="stable")
            # the mean ζ to 12 significant digits, so that round-off of ω2/ω1 (0.7000000000000001)
            # does not move a line off its nominal value
            lines.append(ZetaLine(float(f"{_mean(sub.zeta):.12g}"), merged.subset(order)))
            run_line[g] = len(lines) - 1
        if len(lines) < 2:
            raise InputError(f"{mode} mode: all runs lie on one ζ line (ζ = {lines[0].zeta:.6g}); "
                             "a 2D table needs at least 2 ζ lines")
    else:
        merged, duplicates = _merge_duplicates(
            points, _scattered_duplicates(points.lambda1, points.zeta), strict=strict,
            where=f"in the {mode} runs ")
        lines, step = resample_scattered(merged, zeta_step, mode=mode)

    runners: list[RunnerTables] = []
    fit: dict[str, dict[str, float]] = {}
    n_compared = 0
    for i, rname in zip((1, 2), RUNNERS, strict=True):
        grid, zl, vals, lo, hi = line_tables(lines, i)
        tabs = {q: Table2D(grid, zl, vals[q], lo, hi, name=f"{mode} {rname} {q}")
                for q in QUANTITIES}
        lam = points.lam(i)
        zeta_at = np.array([lines[j].zeta for j in run_line]) if lined else points.zeta
        fit[rname] = {}
        for q in QUANTITIES:
            resid = tabs[q].lookup(lam, zeta_at) - points.value(i, q)
            fit[rname][q] = _rms(resid)
            n_compared = int(np.count_nonzero(np.isfinite(resid)))
        attrs = {"n_runs": len(points), "fit_rmse_Ch": fit[rname]["Ch"],
                 "fit_rmse_eta": fit[rname]["eta"], "n_excluded": int(n_excluded),
                 "resampled": not lined, "n_duplicates": len(duplicates)}
        runners.append(RunnerTables(tabs["Ch"], tabs["eta"], attrs=attrs))
    return ModeBuild(mode=mode, tables=ModeTables(mode, runners[0], runners[1]), lines=lines,
                     points=points, resampled=not lined, zeta_step=step, duplicates=duplicates,
                     fit_rmse=fit, n_compared=n_compared)


def table_set(builds: Iterable[ModeBuild]) -> TableSet:
    """A :class:`TableSet` of the built modes."""
    return TableSet({b.mode: b.tables for b in builds})
