"""``rptcal build-tables``: C_h, η tables and stability limits from a CFD result set (SPEC §3.2, §4.1).

Reads one or more CFD result files (one row per steady run), derives the dimensionless operating
points (eq. 1–3), builds per mode and runner the tables of :mod:`rptcal.tables` and writes them as
a ``tables`` fragment (groups ``/tables/{pump,turbine}/runner{1,2}``) with provenance.

Input rules
-----------
* Columns: ``mode`` and either the dimensional ``omega1, omega2, Q, h1, h2, tau1, tau2`` or the
  dimensionless ``lambda1, lambda2, zeta, Ch1, Ch2, eta1, eta2``; optional ``run_id`` and
  ``converged``. When a file has both sets, the dimensional one is used and the given
  dimensionless columns are compared with the derived ones (a warning if they differ by more than
  0.1 %, which usually means the wrong rig file).
* ``mode`` is ``pump`` or ``turbine`` (case and surrounding blanks ignored); anything else, or an
  empty cell, is an error naming the row. One file may hold both modes ("mixed"): every run is
  assigned by its own mode cell, so every ζ line holds runs of one mode only. A ``run_id`` that
  appears in both modes within one file is an error (different files may reuse run ids).
* Runs with ``converged = false`` are excluded (and counted) before any other check, so a failed
  run's missing or absurd values do not stop the build.
* For the runs used: every value finite, ω1, ω2, Q > 0, heads and torques > 0 (C_h > 0 for
  dimensionless input), λ, ζ > 0, 0 < η ≤ 1 (1 + 1e-12 is accepted as round-off and stored as 1),
  and for dimensionless input λ2 = ζ·λ1 within 0.1 %.
* Grouping into ζ lines and duplicates: see :mod:`rptcal.tables.lines`; resampling of scattered
  sets: :mod:`rptcal.tables.resample`.
"""

from __future__ import annotations

import math
import os
import shlex
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rptcal import hydraulics
from rptcal.bundle.layout import write_tables
from rptcal.commands.outputs import TABLES_PLOT, check_outputs
from rptcal.console import info, warn
from rptcal.errors import InputError
from rptcal.io.channels import load_channel_map
from rptcal.io.fragment import make_fragment, write_fragment
from rptcal.io.tables import numeric_column, read_table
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

__all__ = ["build_tables", "read_cfd_runs", "DIMENSIONAL", "DIMENSIONLESS", "PLOT_SUFFIXES"]

#: Columns of a dimensional CFD result set (SPEC §3.2)
DIMENSIONAL = ("omega1", "omega2", "Q", "h1", "h2", "tau1", "tau2")
#: Columns of a dimensionless CFD result set (SPEC §3.2)
DIMENSIONLESS = ("lambda1", "lambda2", "zeta", "Ch1", "Ch2", "eta1", "eta2")
#: Figure formats of ``--plot``, by suffix
PLOT_SUFFIXES = TABLES_PLOT.formats

_UNITS = {"omega1": "rad/s", "omega2": "rad/s", "Q": "m³/s", "h1": "m", "h2": "m",
          "tau1": "N·m", "tau2": "N·m"}
_ETA_SLACK = 1e-12          # round-off accepted above η = 1
_CONSISTENCY_RTOL = 1e-3    # λ2 = ζ·λ1, and given vs derived dimensionless columns


@dataclass
class _ModeRuns:
    """Checked runs of one mode from all inputs."""

    points: list[OperatingPoints]
    n_excluded: int = 0
    files: list[Path] = field(default_factory=list)


def _blank(value: Any) -> bool:
    if value is None:
        return True
    if isinstance(value, float) and math.isnan(value):
        return True
    text = str(value).strip()
    return text == "" or text.lower() in ("nan", "none", "<na>", "null", "n/a", "na")


def _cell_text(value: Any) -> str:
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value).strip()


def _row_labels(path: Path, df) -> list[str]:
    """``"file: row N (run_id X)"`` for every data row (1-based)."""
    ids = df["run_id"].tolist() if "run_id" in df.columns else [None] * len(df)
    return [f"{path}: row {i + 1}" + ("" if _blank(r) else f" (run_id {_cell_text(r)})")
            for i, r in enumerate(ids)]


def _modes(path: Path, df, labels: list[str]) -> np.ndarray:
    out = []
    for i, cell in enumerate(df["mode"].tolist()):
        if _blank(cell):
            raise InputError(f"{labels[i]}: empty mode (expected pump or turbine)")
        text = str(cell).strip().lower()
        if text not in MODES:
            raise InputError(f"{labels[i]}: unknown mode '{str(cell).strip()}' "
                             "(expected pump or turbine)")
        out.append(text)
    modes = np.array(out, dtype=object)
    if "run_id" in df.columns:
        seen: dict[str, tuple[str, int]] = {}
        for i, (rid, mode) in enumerate(zip(df["run_id"].tolist(), out, strict=True)):
            if _blank(rid):
                continue
            key = _cell_text(rid)
            if key in seen and seen[key][0] != mode:
                other_mode, other_row = seen[key]
                raise InputError(f"{path}: run_id {key} appears in both modes ({other_mode} in "
                                 f"row {other_row + 1}, {mode} in row {i + 1})")
            seen.setdefault(key, (mode, i))
    return modes


def _converged(df) -> np.ndarray:
    if "converged" not in df.columns:
        return np.ones(len(df), dtype=bool)
    values = df["converged"].to_numpy()
    if values.dtype != bool:  # read_table parses it; be safe with other frames
        from rptcal.io.tables import bool_column

        values = bool_column(df, "converged")
    return values.astype(bool)


def _first_bad(bad: np.ndarray) -> tuple[int, str] | None:
    """The first run flagged in the mask ``bad`` and the suffix ``" (N such runs)"``, or None."""
    idx = np.flatnonzero(bad)
    if not idx.size:
        return None
    return int(idx[0]), (f" ({idx.size} such runs)" if idx.size > 1 else "")


def _column(df, name: str, use: np.ndarray, labels: list[str]) -> np.ndarray:
    values = numeric_column(df, name, allow_nan=True)
    hit = _first_bad(use & ~np.isfinite(values))
    if hit:
        i, more = hit
        what = "missing value" if np.isnan(values[i]) else f"not finite ({values[i]})"
        raise InputError(f"{labels[i]}: column '{name}': {what}{more}")
    return values


def _require_positive(name: str, values: np.ndarray, use: np.ndarray, labels: list[str],
                      what: str, unit: str = "") -> None:
    hit = _first_bad(use & ~(values > 0.0))
    if hit:
        i, more = hit
        u = f" {unit}" if unit else ""
        raise InputError(f"{labels[i]}: {what} {name} = {values[i]:.6g}{u}, must be > 0{more}")


def _check_eta(name: str, eta: np.ndarray, use: np.ndarray, labels: list[str],
               source: str) -> np.ndarray:
    hit = _first_bad(use & ~((eta > 0.0) & (eta <= 1.0 + _ETA_SLACK)))
    if hit:
        i, more = hit
        raise InputError(f"{labels[i]}: efficiency {name} = {eta[i]:.6g} outside (0, 1]"
                         f"{source}{more}")
    return np.minimum(eta, 1.0)


def _dimensional(df, mode: np.ndarray, use: np.ndarray, labels: list[str], rig: Rig
                 ) -> dict[str, np.ndarray]:
    m = rig.machine
    R, A, rho, g = m.runner_radius, m.runner_area, m.rho, m.g
    col = {n: _column(df, n, use, labels) for n in DIMENSIONAL}
    for n in ("omega1", "omega2", "Q"):
        _require_positive(n, col[n], use, labels, "speed" if n != "Q" else "flow rate",
                          _UNITS[n])
    for n in ("h1", "h2"):
        _require_positive(n, col[n], use, labels, "non-positive head", _UNITS[n])
    for n in ("tau1", "tau2"):
        _require_positive(n, col[n], use, labels, "non-positive torque", _UNITS[n])
    # only the used runs enter the arithmetic; the others get harmless placeholders
    safe = {n: np.where(use, v, 1.0) for n, v in col.items()}
    out = {
        "lambda1": hydraulics.tip_speed_ratio(safe["omega1"], safe["Q"], R, A),
        "lambda2": hydraulics.tip_speed_ratio(safe["omega2"], safe["Q"], R, A),
        "zeta": safe["omega2"] / safe["omega1"],
        "Ch1": hydraulics.head_coefficient(safe["h1"], safe["Q"], A, g),
        "Ch2": hydraulics.head_coefficient(safe["h2"], safe["Q"], A, g),
    }
    for i in ("1", "2"):
        eta = np.empty(len(df))
        for mode_name in MODES:
            sel = mode == mode_name
            if np.any(sel):
                eta[sel] = hydraulics.efficiency_from_torque(
                    mode_name, safe["tau" + i][sel], safe["omega" + i][sel], safe["Q"][sel],
                    safe["h" + i][sel], rho, g)
        out["eta" + i] = _check_eta("eta" + i, eta, use, labels,
                                    f" (from tau{i}, omega{i}, Q, h{i} with rho = {rho:g}, "
                                    f"g = {g:g})")
    return out


def _dimensionless(df, use: np.ndarray, labels: list[str]) -> dict[str, np.ndarray]:
    col = {n: _column(df, n, use, labels) for n in DIMENSIONLESS}
    for n in ("lambda1", "lambda2", "zeta"):
        _require_positive(n, col[n], use, labels, "tip speed ratio" if n != "zeta"
                          else "speed ratio")
    for n in ("Ch1", "Ch2"):
        _require_positive(n, col[n], use, labels, "non-positive head coefficient")
    for n in ("eta1", "eta2"):
        col[n] = _check_eta(n, col[n], use, labels, "")
    expect = col["zeta"] * col["lambda1"]
    hit = _first_bad(use & ~(np.abs(col["lambda2"] - expect) <= _CONSISTENCY_RTOL * np.abs(expect)))
    if hit:
        i = hit[0]
        raise InputError(f"{labels[i]}: lambda2 = {col['lambda2'][i]:.6g} is not zeta·lambda1 = "
                         f"{expect[i]:.6g} (both runners have the radius R, eq. 2)")
    return col


def _cross_check(path: Path, df, derived: dict[str, np.ndarray], use: np.ndarray) -> None:
    worst, where = 0.0, ""
    for n in DIMENSIONLESS:
        given = numeric_column(df, n, allow_nan=True)
        ok = use & np.isfinite(given)
        if not np.any(ok):
            continue
        rel = np.abs(given[ok] - derived[n][ok]) / np.maximum(np.abs(derived[n][ok]), 1e-300)
        k = int(np.argmax(rel))
        if rel[k] > worst:
            worst, where = float(rel[k]), n
    if worst > _CONSISTENCY_RTOL:
        warn(f"{path}: the dimensionless columns differ from those derived from the dimensional "
             f"ones with the rig (up to {100 * worst:.3g} % in '{where}'); the derived values are "
             "used — check --rig")


def read_cfd_runs(path: str | os.PathLike, rig: Rig, *, channels=None
                  ) -> dict[str, tuple[OperatingPoints, int]]:
    """Read and check one CFD result file (SPEC §3.2).

    Parameters
    ----------
    path : str or path-like
        The file (CSV, Parquet, HDF5, MATLAB; units in column names are converted to SI).
    rig : Rig
        R [m], A [m²], ρ [kg/m³], g [m/s²] for the dimensional columns (eq. 1–3).
    channels : mapping, optional
        Channel map (canonical → raw column name).

    Returns
    -------
    dict
        mode → (converged operating points, number of runs excluded as not converged), for the
        modes present in the file.

    Raises
    ------
    InputError
        A missing column, an unknown or empty mode, a run_id in both modes, or an invalid value of
        a converged run (the message names the file, the 1-based row and the run_id).
    """
    path = Path(path)
    df = read_table(path, channels=channels, required=("mode",))
    labels = _row_labels(path, df)
    modes = _modes(path, df, labels)
    use = _converged(df)
    have_dim = all(c in df.columns for c in DIMENSIONAL)
    have_dl = all(c in df.columns for c in DIMENSIONLESS)
    if have_dim:
        values = _dimensional(df, modes, use, labels, rig)
        if have_dl:
            _cross_check(path, df, values, use)
    elif have_dl:
        values = _dimensionless(df, use, labels)
    else:
        miss_dim = [c for c in DIMENSIONAL if c not in df.columns]
        miss_dl = [c for c in DIMENSIONLESS if c not in df.columns]
        raise InputError(
            f"{path}: need the dimensional columns {', '.join(DIMENSIONAL)} (missing "
            f"{', '.join(miss_dim)}) or the dimensionless columns {', '.join(DIMENSIONLESS)} "
            f"(missing {', '.join(miss_dl)}); columns: {', '.join(map(str, df.columns))}")
    out: dict[str, tuple[OperatingPoints, int]] = {}
    for mode in MODES:
        sel = modes == mode
        if not np.any(sel):
            continue
        idx = np.flatnonzero(sel & use)
        pts = OperatingPoints(**{n: values[n][idx] for n in DIMENSIONLESS},
                              labels=tuple(labels[i] for i in idx))
        out[mode] = (pts, int(np.count_nonzero(sel & ~use)))
    return out


def _naming_files(message: str, files: Sequence[Path]) -> str:
    """``message`` prefixed with the CFD files it is about, unless it names one already."""
    if any(str(f) in message or f.name in message for f in files):
        return message
    return f"{', '.join(map(str, files))}: {message}"


def _equivalent_command(files, rig, output, zeta_tol, zeta_step, channels, strict, plot) -> str:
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
                 strict: bool = False, plot: str | os.PathLike | None = None,
                 force: bool = False) -> dict[str, Any]:
    """Build the C_h, η tables and stability limits of a CFD result set (``rptcal build-tables``).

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
    plot : path, optional
        Also write the Fig. 4 analogue (``.png``, ``.pdf`` or ``.svg``).
    force : bool
        Overwrite existing outputs.

    Returns
    -------
    dict
        ``{mode: {runner: {lambda_range, zeta_values, n_runs, fit_rmse_Ch, fit_rmse_eta}}}``
        (SPEC §4), for the modes present; see :func:`rptcal.tables.build.build_mode_tables` for the
        definition of ``fit_rmse_*``.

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
                       strict=strict)      # checks the options (one line naming the option)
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
        for mode, (pts, n_ex) in read_cfd_runs(path, rig_obj, channels=cmap).items():
            entry = per_mode.setdefault(mode, _ModeRuns(points=[]))
            entry.files.append(path)
            entry.points.append(pts)
            entry.n_excluded += n_ex

    builds: list[ModeBuild] = []
    excluded: dict[str, int] = {}
    for mode in MODES:
        if mode not in per_mode:
            continue
        entry = per_mode[mode]
        points = OperatingPoints.concat(entry.points)
        excluded[mode] = entry.n_excluded
        if len(points) == 0:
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
        raise InputError(f"{', '.join(map(str, files))}: no converged run to build tables from")

    tables = table_set(builds)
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
    fragment = make_fragment("tables", write_tables(tables), inputs, options=options,
                             command=_equivalent_command(files, rig, out_path, zeta_tol,
                                                         zeta_step, channels, strict, plot_path))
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
    info(f"wrote {out_path}" + (f" and {plot_path}" if plot_path is not None else ""))
    return _summary(builds)
