"""C_h and η lookup tables of the CR RPT (paper §3.1, eq. 1–3, Fig. 4; SPEC §4.1).

The quasi-steady-state RPT model describes each runner i by its head coefficient C_hi (eq. 1) and
hydraulic efficiency η_i as functions of the runner's own tip speed ratio λ_i (eq. 2) and the speed
ratio ζ = ω2/ω1, stored as 2D lookup tables with linear interpolation (paper §3.1). This package
builds those tables from a set of steady CFD runs and looks them up.

Table layout (SPEC §4.1)
------------------------
Per mode and runner: breakpoints ``zeta`` (the ζ lines, strictly increasing) and ``lambda`` (one λ
grid common to every line), values ``Ch`` and ``eta`` of shape (n_zeta, n_lambda), NaN outside
the λ range of a line, and the stability limits ``lambda_min``, ``lambda_max`` (n_zeta), the λ
range of each line. The λ axis of runner i is that runner's own λ_i (λ2 = ζ·λ1), so the two
runners of a mode have different λ grids but the same ζ lines.

Modules
-------
* :mod:`~rptcal.tables.lookup` — :class:`Table2D` (the bilinear lookup with stability limits),
  :class:`RunnerTables`, :class:`ModeTables`;
* :mod:`~rptcal.tables.tableset` — :class:`TableSet` and its fragment groups;
* :mod:`~rptcal.tables.points` — :class:`OperatingPoints` (one per run) and :class:`ZetaLine`;
* :mod:`~rptcal.tables.lines` — grouping runs into ζ lines, duplicates, a runner's tables on the
  lines (the rules of a set *on ζ lines*);
* :mod:`~rptcal.tables.resample` — resampling a *scattered* set onto ζ lines (Delaunay);
* :mod:`~rptcal.tables.build` — :func:`build_mode_tables`, the tables of one mode;
* :mod:`~rptcal.tables.fill` — the NaN-free table used outside the stability limits (runtime and
  export).

Four-quadrant tables (issue #16): WH(x, ψ), WB(x, ψ) per mode and runner over every direction of
(Q/A, R·ω1, R·ω2), finite at standstill, zero flow and in reverse flow and rotation
(:mod:`rptcal.four_quadrant` for the conventions), attached to :class:`ModeTables` as
``four_quadrant``:

* :mod:`~rptcal.tables.four_quadrant` — :class:`FourQuadrantTable`, :class:`FourQuadrant`, the
  checks of the arrays;
* :mod:`~rptcal.tables.four_quadrant_runs` — CFD runs as directions and coefficients
  (:class:`DirectionPoints`), runs at the same direction (merged or contradicting);
* :mod:`~rptcal.tables.four_quadrant_build` — one mode's tables: C_h/η tables, the other mode's
  mirrored, Delaunay on the runs, the extension; the grid;
* :mod:`~rptcal.tables.harmonic_fill` — the harmonic fill on the sphere of directions;
* :mod:`~rptcal.tables.four_quadrant_set` — both modes of a table set, the warnings.
"""

from __future__ import annotations

from rptcal.lazy import lazy_exports

#: name → the module that defines it (imported when the name is first asked for).
_EXPORTS = {
    "MODES": "rptcal.conventions",
    "RUNNERS": "rptcal.conventions",
    "ModeBuild": "rptcal.tables.build",
    "build_mode_tables": "rptcal.tables.build",
    "table_set": "rptcal.tables.build",
    "empty_line": "rptcal.tables.fill",
    "fill_lines": "rptcal.tables.fill",
    "FourQuadrant": "rptcal.tables.four_quadrant",
    "FourQuadrantTable": "rptcal.tables.four_quadrant",
    "FourQuadrantBuild": "rptcal.tables.four_quadrant_build",
    "build_four_quadrant": "rptcal.tables.four_quadrant_build",
    "default_axes": "rptcal.tables.four_quadrant_build",
    "DirectionPoints": "rptcal.tables.four_quadrant_runs",
    "merge_directions": "rptcal.tables.four_quadrant_runs",
    "build_four_quadrant_set": "rptcal.tables.four_quadrant_set",
    "DEFAULT_ZETA_TOL": "rptcal.tables.lines",
    "DUPLICATE_RTOL": "rptcal.tables.lines",
    "LINED_FRACTION": "rptcal.tables.lines",
    "MIN_RUNS_PER_LINE": "rptcal.tables.lines",
    "group_zeta_lines": "rptcal.tables.lines",
    "line_tables": "rptcal.tables.lines",
    "QUANTITIES": "rptcal.tables.lookup",
    "ModeTables": "rptcal.tables.lookup",
    "RunnerTables": "rptcal.tables.lookup",
    "Table2D": "rptcal.tables.lookup",
    "OperatingPoints": "rptcal.tables.points",
    "ZetaLine": "rptcal.tables.points",
    "auto_zeta_step": "rptcal.tables.resample",
    "nice_step": "rptcal.tables.resample",
    "resample_scattered": "rptcal.tables.resample",
    "TableSet": "rptcal.tables.tableset",
}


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
    "empty_line",
    "fill_lines",
    "FourQuadrantTable",
    "FourQuadrant",
    "FourQuadrantBuild",
    "DirectionPoints",
    "merge_directions",
    "default_axes",
    "build_four_quadrant",
    "build_four_quadrant_set",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, lambda: globals())
