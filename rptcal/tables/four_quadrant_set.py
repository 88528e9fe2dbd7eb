"""The four-quadrant tables of a whole table set: both modes from one set of runs (issue #16).

:func:`build_four_quadrant_set` merges the four-quadrant runs of both modes in one frame
(runs at the same direction averaged, contradicting runs refused:
:func:`rptcal.tables.four_quadrant_runs.merge_directions`), chooses one grid for both modes
(:func:`rptcal.tables.four_quadrant_build.default_axes`, symmetric, so the pump and turbine tables
are mirror images node by node) and builds each mode's tables
(:func:`rptcal.tables.four_quadrant_build.build_four_quadrant`), attaching them to the set's
:class:`~rptcal.tables.ModeTables` (``four_quadrant``). The other functions word what the command
prints and returns.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from rptcal.conventions import MODES
from rptcal.four_quadrant import ZONES
from rptcal.tables.four_quadrant_build import (
    MAX_EDGE,
    FourQuadrantBuild,
    build_four_quadrant,
    default_axes,
)
from rptcal.tables.four_quadrant_runs import DirectionPoints, merge_directions
from rptcal.tables.tableset import TableSet

__all__ = ["build_four_quadrant_set", "four_quadrant_warnings", "four_quadrant_report",
           "four_quadrant_summary"]


def build_four_quadrant_set(tables: TableSet, runs: Mapping[str, DirectionPoints] | None = None,
                            *, max_edge: float = MAX_EDGE, **axes: float
                            ) -> dict[str, FourQuadrantBuild]:
    """Build the four-quadrant tables of every mode of ``tables`` and attach them.

    Parameters
    ----------
    tables : TableSet
        The C_h/η tables; each mode's ``four_quadrant`` is set.
    runs : mapping, optional
        mode → the four-quadrant runs of that mode (in any frame).
    max_edge : float
        Longest Delaunay edge over which runs are interpolated [rad].
    **axes
        Spacings of :func:`rptcal.tables.four_quadrant_build.default_axes` [deg].

    Returns
    -------
    dict
        mode → FourQuadrantBuild, in the order of :data:`rptcal.conventions.MODES`; each
        build's ``duplicates`` lists the run groups averaged (the same for every mode).

    Raises
    ------
    InputError
        Four-quadrant runs at the same direction that contradict each other (naming both).
    """
    parts = [p for p in (runs or {}).values() if len(p)]
    merged, duplicates = merge_directions(DirectionPoints.concat(MODES[0], parts))
    by_mode = {m: tables[m] for m in tables}
    x, psi = default_axes(by_mode, **axes)
    out: dict[str, FourQuadrantBuild] = {}
    for mode in by_mode:
        b = build_four_quadrant(mode, by_mode, runs=merged, x=x, psi=psi, max_edge=max_edge)
        b.duplicates = duplicates
        tables[mode].four_quadrant = b.four_quadrant
        out[mode] = b
    return out


def _percent(share: float) -> str:
    p = 100.0 * share
    if 0.0 < p < 0.1:
        return "< 0.1 %"
    if 99.9 < p < 100.0:
        return "> 99.9 %"
    return f"{p:.1f} %"


def four_quadrant_warnings(builds: Mapping[str, FourQuadrantBuild], n_runs: int) -> list[str]:
    """The warning lines (without ``warning:``) about the extension of the tables.

    Per mode: without four-quadrant runs one line saying where the tables come from; then one
    line per zone with extended directions naming the zone and the share extended. Averaged runs
    at the same direction: one line.
    """
    lines: list[str] = []
    modes = list(builds)
    dups = next(iter(builds.values())).duplicates if builds else []
    if dups:
        shown = "; ".join(" = ".join(d) for d in dups[:3])
        more = f"; … {len(dups) - 3} more" if len(dups) > 3 else ""
        lines.append(f"four-quadrant runs at the same direction averaged: {len(dups)} "
                     f"group{'s' if len(dups) > 1 else ''} ({shown}{more})")
    for mode, b in builds.items():
        other = [m for m in modes if m != mode]
        if not n_runs:
            src = f"the {mode} C_h/η tables" + (f" and the {other[0]} tables mirrored"
                                                 if other else "")
            lines.append(f"{mode}: no four-quadrant CFD runs in the set: the {mode} four-quadrant "
                         f"tables come from {src} inside their stability limits; every other "
                         "direction is an extension (harmonic fill from the nearest data), not "
                         "data")
        for zone in ZONES:
            share = b.zone_shares.get(zone, 0.0)
            if share > 0.0:
                lines.append(f"{mode} four-quadrant tables: zone {zone} — {ZONES[zone]}: "
                             f"{_percent(share)} of its directions extended (no CFD data there)")
    return lines


def four_quadrant_report(b: FourQuadrantBuild) -> str:
    """One information line on a mode's four-quadrant tables."""
    n_psi, n_x = b.four_quadrant.runner1.shape
    counts = {k: int((b.step == k).sum()) for k in (1, 2, 3, 4)}
    return (f"four-quadrant tables: {n_x} x × {n_psi} ψ breakpoints, {b.n_runs} runs; nodes: "
            f"{counts[1]} from the own tables, {counts[2]} mirrored, {counts[3]} from runs, "
            f"{counts[4]} extended ({_percent(b.extended_share)} of the directions)")


def four_quadrant_summary(builds: Mapping[str, FourQuadrantBuild]) -> dict[str, Any]:
    """The ``four_quadrant`` entry of the command's summary: per mode its grid and extension."""
    out: dict[str, Any] = {}
    for mode, b in builds.items():
        t = b.four_quadrant.runner1
        out[mode] = {
            "n_runs": b.n_runs,
            "n_x": int(t.x.size),
            "n_psi": int(t.psi.size),
            "x_range_deg": [math.degrees(t.x[0]), math.degrees(t.x[-1])],
            "extended_share": b.extended_share,
            "extrapolated_zones": list(b.four_quadrant.extrapolated_zones),
            "zone_shares": dict(b.zone_shares),
        }
    return out
