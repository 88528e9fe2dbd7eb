"""Building the C_h and η tables of one mode from its operating points (SPEC §4.1, paper §3.1).

:func:`build_mode_tables` decides whether the runs lie on ζ lines (:mod:`rptcal.tables.lines`),
averages duplicates, resamples a scattered set (:mod:`rptcal.tables.resample`), puts both runners'
tables on the lines and measures what the tables lose against the runs (``fit_rmse``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from rptcal.conventions import MODES, RUNNERS
from rptcal.errors import InputError
from rptcal.tables.lines import (
    DEFAULT_ZETA_TOL,
    MIN_RUNS_PER_LINE,
    describe_group,
    line_duplicates,
    line_tables,
    mean,
    merge_duplicates,
    scattered_duplicates,
    split_lines,
)
from rptcal.tables.lookup import QUANTITIES, ModeTables, RunnerTables, Table2D
from rptcal.tables.points import OperatingPoints, ZetaLine
from rptcal.tables.resample import resample_scattered
from rptcal.tables.tableset import TableSet

__all__ = ["ModeBuild", "build_mode_tables", "table_set"]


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
        ζ tolerance of a line (see :mod:`rptcal.tables.lines`) [-].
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
    lined, groups = split_lines(points, zeta_tol, mode)
    duplicates: list[tuple[str, ...]] = []
    lines: list[ZetaLine] = []
    step: float | None = None
    if lined:
        run_line = np.full(len(points), -1)
        for g in groups:
            sub = points.subset(g)
            merged, dups = merge_duplicates(sub, [[int(i) for i in c] for c in
                                                  line_duplicates(sub.lambda1)],
                                            strict=strict, where=f"on the {mode} ζ line ")
            duplicates += dups
            if len(merged) < MIN_RUNS_PER_LINE:
                raise InputError(
                    f"{mode} mode: the ζ line at ζ = {mean(sub.zeta):.6g} has only "
                    f"{len(merged)} distinct operating points after averaging duplicates "
                    f"({describe_group(sub, np.arange(len(sub)))}); a line needs at least "
                    f"{MIN_RUNS_PER_LINE}")
            order = np.argsort(merged.lambda1, kind="stable")
            # the mean ζ to 12 significant digits, so that round-off of ω2/ω1 (0.7000000000000001)
            # does not move a line off its nominal value
            lines.append(ZetaLine(float(f"{mean(sub.zeta):.12g}"), merged.subset(order)))
            run_line[g] = len(lines) - 1
        if len(lines) < 2:
            raise InputError(f"{mode} mode: all runs lie on one ζ line (ζ = {lines[0].zeta:.6g}); "
                             "a 2D table needs at least 2 ζ lines")
    else:
        merged, duplicates = merge_duplicates(
            points, scattered_duplicates(points.lambda1, points.zeta), strict=strict,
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
