"""``rptcal build-tables``: C_h, η tables and stability limits from a CFD result set (SPEC §3.2, §4.1).

Reads one or more CFD result files (one row per steady run), derives the dimensionless operating
points (eq. 1–3), builds per mode and runner the tables of :mod:`rptcal.tables` and writes them as
a ``tables`` fragment (groups ``/tables/{pump,turbine}/runner{1,2}``) with provenance.

The CFD set (columns, modes, the ``region`` column, the checks of each run) is read by
:mod:`rptcal.commands.cfd_set`; grouping into ζ lines and duplicates: :mod:`rptcal.tables.lines`;
resampling of scattered sets: :mod:`rptcal.tables.resample`; four-quadrant tables:
:mod:`rptcal.tables.four_quadrant_set` (written with four-quadrant runs in the set, or with
``four_quadrant=True``; one warning per zone names where they are extended and how much).
"""

from __future__ import annotations

import os
import shlex
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rptcal.bundle.layout import write_tables
from rptcal.commands.cfd_set import (
    DIMENSIONAL,
    DIMENSIONLESS,
    REGIONS,
    ModeRuns,
    read_cfd_runs,
    read_cfd_set,
)
from rptcal.commands.outputs import TABLES_PLOT, check_outputs
from rptcal.console import info, warn
from rptcal.errors import InputError
from rptcal.io.channels import load_channel_map
from rptcal.io.fragment import make_fragment, write_fragment
from rptcal.options import BuildTables as BuildTablesOptions
from rptcal.report.figure_file import write_figure
from rptcal.rig import Rig, load_rig
from rptcal.tables import (
    DEFAULT_ZETA_TOL,
    MODES,
    RUNNERS,
    ModeBuild,
    OperatingPoints,
    build_mode_tables,
    table_set,
)
from rptcal.tables.four_quadrant_runs import DirectionPoints
from rptcal.tables.four_quadrant_set import (
    build_four_quadrant_set,
    four_quadrant_report,
    four_quadrant_summary,
    four_quadrant_warnings,
)

__all__ = ["build_tables", "read_cfd_runs", "read_cfd_set", "ModeRuns", "DIMENSIONAL",
           "DIMENSIONLESS", "REGIONS", "PLOT_SUFFIXES"]

#: Figure formats of ``--plot``, by suffix
PLOT_SUFFIXES = TABLES_PLOT.formats


@dataclass
class _ModeRuns:
    """Checked runs of one mode from all inputs."""

    points: list[OperatingPoints]
    n_excluded: int = 0
    files: list[Path] = field(default_factory=list)
    four_quadrant: list[DirectionPoints] = field(default_factory=list)


def _naming_files(message: str, files: Sequence[Path]) -> str:
    """``message`` prefixed with the CFD files it is about, unless it names one already."""
    if any(str(f) in message or f.name in message for f in files):
        return message
    return f"{', '.join(map(str, files))}: {message}"


def _equivalent_command(files, rig, output, zeta_tol, zeta_step, channels, strict, plot,
                        four_quadrant=False) -> str:
    """The CLI command equivalent to a Python call (recorded when not run from the CLI)."""
    words = ["rptcal", "build-tables", *map(str, files)]
    if rig is not None and not isinstance(rig, Rig):
        words += ["--rig", str(rig)]
    words += ["-o", str(output), "--zeta-tol", repr(float(zeta_tol))]
    if zeta_step is not None:
        words += ["--zeta-step", repr(float(zeta_step))]
    if channels is not None:
        words += ["--channels", str(channels)]
    if strict:
        words.append("--strict")
    if four_quadrant:
        words.append("--four-quadrant")
    if plot is not None:
        words += ["--plot", str(plot)]
    return shlex.join(words)


def _summary(builds: Sequence[ModeBuild]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for b in builds:
        out[b.mode] = {}
        for r in RUNNERS:
            t = b.tables.runner(r).Ch
            out[b.mode][r] = {
                "lambda_range": [float(t.lambda_[0]), float(t.lambda_[-1])],
                "zeta_values": [float(z) for z in t.zeta],
                "n_runs": b.n_runs,
                "fit_rmse_Ch": b.fit_rmse[r]["Ch"],
                "fit_rmse_eta": b.fit_rmse[r]["eta"],
            }
    return out


def _warn_disjoint_lines(b: ModeBuild) -> None:
    """One warning per mode naming the neighbouring ζ lines whose λ ranges do not overlap."""
    pairs: dict[tuple[int, int], list[str]] = {}
    for r in RUNNERS:
        t = b.tables.runner(r).Ch
        i = r[-1]
        for j, k in t.disjoint_lines():
            pairs.setdefault((j, k), []).append(
                f"λ{i} {t.lambda_min[j]:.4g}…{t.lambda_max[j]:.4g} vs "
                f"{t.lambda_min[k]:.4g}…{t.lambda_max[k]:.4g}")
    if not pairs:
        return
    z = b.tables.runner1.Ch.zeta
    shown = [f"ζ = {z[j]:.6g} and {z[k]:.6g} ({', '.join(ranges)})"
             for (j, k), ranges in list(pairs.items())[:3]]
    more = f"; … {len(pairs) - 3} more" if len(pairs) > 3 else ""
    warn(f"{b.mode}: the λ ranges of neighbouring ζ lines do not overlap: {'; '.join(shown)}"
         f"{more}; every lookup between them is NaN (measure λ values the lines share)")


def _report(b: ModeBuild, n_excluded: int) -> None:
    z = b.tables.runner1.Ch.zeta
    how = (f"resampled from a scattered set onto ζ lines at step {b.zeta_step:g} "
           "(Delaunay, inside the hull)" if b.resampled else "on ζ lines, not resampled")
    info(f"{b.mode}: {z.size} ζ lines ({z[0]:.4g}…{z[-1]:.4g}), {b.n_runs} runs, "
         f"{n_excluded} excluded (not converged), {len(b.duplicates)} duplicates averaged, "
         f"{how}")
    for r in RUNNERS:
        rt = b.tables.runner(r)
        i = r[-1]
        info(f"  {r}: λ{i} {rt.Ch.lambda_[0]:.4g}…{rt.Ch.lambda_[-1]:.4g} on "
             f"{rt.Ch.lambda_.size} breakpoints, fit RMS C_h {b.fit_rmse[r]['Ch']:.3g}, "
             f"η {b.fit_rmse[r]['eta']:.3g}")


def build_tables(cfd: Sequence[str | os.PathLike], *, rig: str | os.PathLike | Rig | None,
                 output: str | os.PathLike, zeta_tol: float = DEFAULT_ZETA_TOL,
                 zeta_step: float | None = None, channels: str | os.PathLike | None = None,
                 strict: bool = False, four_quadrant: bool = False,
                 plot: str | os.PathLike | None = None, force: bool = False) -> dict[str, Any]:
    """Build the C_h, η tables and stability limits of a CFD result set (``rptcal build-tables``).

    With four-quadrant runs in the set, or with ``four_quadrant``, also the four-quadrant tables
    WH, WB of each mode (issue #16, :mod:`rptcal.tables.four_quadrant_set`).

    Parameters
    ----------
    cfd : sequence of path
        CFD result files, one row per steady run (SPEC §3.2).
    rig : path, Rig or None
        The rig file (R, A, ρ, g for eq. 1–3); ``None`` is the paper's rig.
    output : path
        The fragment to write (HDF5, kind ``tables``).
    zeta_tol : float
        ζ tolerance of a line [-].
    zeta_step : float, optional
        ζ step of the lines when a scattered set is resampled (default: the data's spacing,
        see :func:`rptcal.tables.resample.auto_zeta_step`) [-].
    channels : path, optional
        Channel map TOML (canonical → raw column names).
    strict : bool
        Reject duplicated operating points instead of averaging them.
    four_quadrant : bool
        Write four-quadrant tables even without four-quadrant runs (from the C_h/η tables of
        both modes and the extension); with four-quadrant runs they are always written.
    plot : path, optional
        Also write the Fig. 4 analogue (``.png``, ``.pdf`` or ``.svg``).
    force : bool
        Overwrite existing outputs.

    Returns
    -------
    dict
        ``{mode: {runner: {lambda_range, zeta_values, n_runs, fit_rmse_Ch, fit_rmse_eta}}}``
        (SPEC §4), for the modes present; see :func:`rptcal.tables.build.build_mode_tables` for the
        definition of ``fit_rmse_*``. With four-quadrant tables also ``four_quadrant``:
        ``{mode: {n_runs, n_x, n_psi, extended_share, extrapolated_zones, zone_shares}}``.

    Raises
    ------
    InputError
        Invalid options or input (the message names the file, the row and the run_id); nothing is
        written then.
    OutputExistsError
        An output exists and ``force`` is false.
    """
    files = [Path(p) for p in cfd]
    if not files:
        raise InputError("build-tables: no CFD result file given")
    BuildTablesOptions(zeta_tol=zeta_tol, zeta_step=zeta_step, channels=channels,
                       strict=strict, four_quadrant=four_quadrant)   # one line naming the option
    inputs: list[Path] = list(files)
    if isinstance(rig, Rig):
        rig_obj = rig
    else:
        rig_obj = load_rig(rig)
        if rig is not None:
            inputs.append(Path(rig))
    cmap = None
    if channels is not None:
        cmap = load_channel_map(channels)
        inputs.append(Path(channels))
    out_path, plot_path, plot_fmt = check_outputs(output, plot, force, inputs, fragment=True,
                                                  figure=TABLES_PLOT)

    per_mode: dict[str, _ModeRuns] = {}
    for path in files:
        for mode, runs in read_cfd_set(path, rig_obj, channels=cmap).items():
            entry = per_mode.setdefault(mode, _ModeRuns(points=[]))
            entry.files.append(path)
            entry.points.append(runs.points)
            entry.n_excluded += runs.n_excluded
            entry.four_quadrant.append(runs.four_quadrant)
    fq_runs = {mode: DirectionPoints.concat(mode, e.four_quadrant) for mode, e in per_mode.items()}
    n_fq = sum(len(p) for p in fq_runs.values())

    builds: list[ModeBuild] = []
    excluded: dict[str, int] = {}
    for mode in MODES:
        if mode not in per_mode:
            continue
        entry = per_mode[mode]
        points = OperatingPoints.concat(entry.points)
        excluded[mode] = entry.n_excluded
        if len(points) == 0:
            if len(fq_runs[mode]):
                warn(f"{mode}: no stable runs, only {len(fq_runs[mode])} four-quadrant runs; no "
                     f"{mode} C_h/η tables (the runs enter the other mode's four-quadrant "
                     "tables)")
            else:
                warn(f"{mode}: all {entry.n_excluded} runs are not converged; no {mode} tables")
            continue
        try:
            build = build_mode_tables(points, mode=mode, zeta_tol=float(zeta_tol),
                                      strict=strict, zeta_step=zeta_step,
                                      n_excluded=entry.n_excluded)
        except InputError as exc:
            raise InputError(_naming_files(str(exc), entry.files)) from None
        if build.duplicates:
            shown = "; ".join(" = ".join(d) for d in build.duplicates[:3])
            more = f"; … {len(build.duplicates) - 3} more" if len(build.duplicates) > 3 else ""
            warn(f"{mode}: {len(build.duplicates)} duplicated operating points averaged "
                 f"({shown}{more}); --strict rejects them")
        if build.resampled:
            z = build.tables.runner1.Ch.zeta
            warn(f"{mode}: the {build.n_runs} runs are not on ζ lines (--zeta-tol "
                 f"{float(zeta_tol):g}); resampled by linear Delaunay interpolation in (λ1, ζ) "
                 f"onto {z.size} lines ζ = {z[0]:.6g}…{z[-1]:.6g} at step {build.zeta_step:g}; "
                 "stability limits = the hull's λ range per line")
        _warn_disjoint_lines(build)
        builds.append(build)
    if not builds:
        raise InputError(f"{', '.join(map(str, files))}: no converged run to build tables from"
                         + (" (four-quadrant tables need the C_h/η tables of a mode: stable runs)"
                            if n_fq else ""))

    tables = table_set(builds)
    fq_builds = {}
    if n_fq or four_quadrant:
        try:
            fq_builds = build_four_quadrant_set(tables, fq_runs)
        except InputError as exc:
            raise InputError(_naming_files(str(exc), files)) from None
        for line in four_quadrant_warnings(fq_builds, n_fq):
            warn(line)
    m = rig_obj.machine
    options = {
        "zeta_tol": float(zeta_tol),
        "zeta_step": {b.mode: b.zeta_step for b in builds if b.resampled},
        "strict": bool(strict),
        "rig": str(rig) if rig is not None and not isinstance(rig, Rig) else None,
        "channels": str(channels) if channels is not None else None,
        "machine": {"runner_radius": m.runner_radius, "runner_area": m.runner_area,
                    "rho": m.rho, "g": m.g},
    }
    if four_quadrant:          # only when given: the options of a set without it stay as they were
        options["four_quadrant"] = True
    fragment = make_fragment("tables", write_tables(tables), inputs, options=options,
                             command=_equivalent_command(files, rig, out_path, zeta_tol,
                                                         zeta_step, channels, strict, plot_path,
                                                         four_quadrant))
    figure_bytes = None
    if plot_path is not None:
        from rptcal.report.tables_plot import plot_tables

        fig = plot_tables(tables, measured={b.mode: b.points for b in builds})
        figure_bytes = write_figure(fig, fmt=plot_fmt)
    write_fragment(out_path, fragment, force=force)
    if figure_bytes is not None:
        write_figure(figure_bytes, plot_path, force=force)
    for b in builds:
        _report(b, excluded[b.mode])
        if b.mode in fq_builds:
            info("  " + four_quadrant_report(fq_builds[b.mode]))
    info(f"wrote {out_path}" + (f" and {plot_path}" if plot_path is not None else ""))
    summary = _summary(builds)
    if fq_builds:
        summary["four_quadrant"] = four_quadrant_summary(fq_builds)
    return summary
