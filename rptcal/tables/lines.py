"""ζ lines: grouping runs into lines, duplicates, and the tables of a runner on the lines.

Grouping
--------
Runs are grouped into ζ lines by single linkage: sorted by ζ, a run joins the current line when its
ζ is within ``zeta_tol`` of the previous run's and the whole line stays within ``zeta_tol``
(max − min); the line's ζ is the mean of its runs' ζ, rounded to 12 significant digits. A set is
*on ζ lines* when at least :data:`LINED_FRACTION` of its runs lie on lines of at least
:data:`MIN_RUNS_PER_LINE` runs; then every other run is an error (a run on no line, a line with
too few runs, runs that chain into a line wider than ``zeta_tol``). Otherwise the set is
*scattered* and is resampled (:mod:`rptcal.tables.resample`).

Duplicates
----------
Duplicated operating points (same line and λ1 within a relative :data:`DUPLICATE_RTOL`; for a
scattered set the same λ1 and ζ within that relative tolerance) are averaged (all coefficients,
λ and ζ), or rejected with ``strict=True``.

The tables on the lines
-----------------------
The common λ grid of a runner is the union of every measured λ_i of every line, so that a lookup on
a line reproduces the per-line piecewise-linear interpolant through the measured runs exactly
(not just within a tolerance): every kink of every line's interpolant is a breakpoint. Each line's
values are NaN outside its own measured λ range; that range is the line's stability limits.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rptcal.errors import InputError
from rptcal.tables.lookup import QUANTITIES
from rptcal.tables.points import OperatingPoints, ZetaLine

__all__ = [
    "DEFAULT_ZETA_TOL",
    "MIN_RUNS_PER_LINE",
    "DUPLICATE_RTOL",
    "LINED_FRACTION",
    "group_zeta_lines",
    "line_tables",
]

#: Default tolerance on ζ within one line [-]
DEFAULT_ZETA_TOL = 0.005
#: Fewest operating points on one ζ line
MIN_RUNS_PER_LINE = 3
#: Relative tolerance on λ1 (and ζ for scattered sets) under which two runs are the same point [-]
DUPLICATE_RTOL = 1e-6
#: Fraction of runs on valid ζ lines above which a set counts as "on ζ lines" [-]
LINED_FRACTION = 0.5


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


def mean(values: np.ndarray) -> float:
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


def merge_duplicates(points: OperatingPoints, clusters: list[list[int]], *, strict: bool,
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
            out[n].append(mean(arr[c]))
        labels.append(points.labels[c[0]] if len(c) == 1
                      else " + ".join(points.labels[i] for i in sorted(c)))
    merged = OperatingPoints(**{n: np.array(v) for n, v in out.items()}, labels=tuple(labels))
    return merged, [tuple(points.labels[i] for i in c) for c in dups]


def line_duplicates(lam1: np.ndarray) -> list[list[int]]:
    """Clusters of runs of one line whose λ1 agree within DUPLICATE_RTOL (chained)."""
    order = np.argsort(lam1, kind="stable")
    uf = _UnionFind(lam1.size)
    s = lam1[order]
    close = np.abs(np.diff(s)) <= DUPLICATE_RTOL * np.maximum(np.abs(s[1:]), np.abs(s[:-1]))
    for i in np.flatnonzero(close):
        uf.union(int(order[i]), int(order[i + 1]))
    return uf.groups()


def scattered_duplicates(lam1: np.ndarray, zeta: np.ndarray) -> list[list[int]]:
    """Clusters of runs whose λ1 and ζ both agree within DUPLICATE_RTOL (relative)."""
    from scipy.spatial import cKDTree

    uf = _UnionFind(lam1.size)
    with np.errstate(divide="ignore", invalid="ignore"):
        coords = np.column_stack([np.log(lam1), np.log(zeta)])
    # |Δ ln x| ≈ relative difference; Chebyshev distance bounds both coordinates at once
    for a, b in cKDTree(coords).query_pairs(DUPLICATE_RTOL, p=np.inf):
        uf.union(int(a), int(b))
    return uf.groups()


def describe_group(points: OperatingPoints, idx: np.ndarray, limit: int = 3) -> str:
    """The labels of the runs ``idx`` for a message (at most ``limit`` of them named)."""
    names = [points.labels[i] for i in idx[:limit]]
    more = f" and {idx.size - limit} more" if idx.size > limit else ""
    return ", ".join(names) + more


def split_lines(points: OperatingPoints, tol: float, mode: str
                ) -> tuple[bool, list[np.ndarray]]:
    """Decide whether a set is on ζ lines; return (lined, the valid groups)."""
    groups = group_zeta_lines(points.zeta, tol)
    z = points.zeta
    valid = [g for g in groups if g.size >= MIN_RUNS_PER_LINE and np.ptp(z[g]) <= tol]
    on_lines = sum(g.size for g in valid)
    if on_lines < LINED_FRACTION * len(points):
        return False, groups
    centres = np.array([mean(z[g]) for g in valid])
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
            f"{mode} mode: the ζ line at ζ = {mean(z[g]):.6g} has only {g.size} runs "
            f"({describe_group(points, g)}); a line needs at least {MIN_RUNS_PER_LINE}")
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
            # inside the measured range only (np.interp interpolates; outside stays NaN)
            values[q][j, sel] = np.interp(grid[sel], lam, f)
            # the measured nodes themselves, exactly as measured
            values[q][j, np.searchsorted(grid, lam)] = f
    return grid, zeta, values, lo, hi
