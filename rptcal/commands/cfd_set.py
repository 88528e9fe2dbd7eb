"""Reading and checking a CFD result set for ``build-tables`` (SPEC §3.2, issue #16).

One row per steady run; :func:`read_cfd_set` returns per mode the stable runs as dimensionless
operating points (eq. 1–3; they build the C_h/η tables) and the four-quadrant runs as directions
and coefficients (:mod:`rptcal.four_quadrant`).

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
* For the stable runs used: every value finite, ω1, ω2, Q > 0, heads and torques > 0 (C_h > 0 for
  dimensionless input), λ, ζ > 0, 0 < η ≤ 1 (1 + 1e-12 is accepted as round-off and stored as 1),
  and for dimensionless input λ2 = ζ·λ1 within 0.1 %.
* Grouping into ζ lines and duplicates: see :mod:`rptcal.tables.lines`; resampling of scattered
  sets: :mod:`rptcal.tables.resample`.

Four-quadrant runs (issue #16)
------------------------------
* Dimensional columns are signed in the mode's frame (Q > 0 in the mode's flow direction, ω_i > 0
  in runner i's normal direction, heads in the mode's sense) and ``tau1, tau2`` are the torque in
  the direction of the mode's normal torque (τ_h in turbine mode, −τ_h in pump mode, SPEC §1), so
  a normal-operation run reads as positive magnitudes in both modes.
* Optional column ``region``: ``stable`` (the default for a blank cell or without the column) or
  ``four_quadrant`` (case and blanks ignored; anything else is an error naming the row). A run
  with any of Q, ω1, ω2 ≤ 0 is a four-quadrant run; one marked ``stable`` is an error naming the
  row. Stable runs keep every check above and alone build the C_h/η tables and the stability
  limits, exactly as without four-quadrant runs.
* Four-quadrant runs need the dimensional columns (λ, ζ, C_h, η are undefined at Q = 0 or
  ω = 0); their values must be finite and not all of Q, ω1, ω2 zero; heads and torques may have
  either sign. Runs of both modes at the same direction that contradict each other are an error
  naming both (:func:`rptcal.tables.four_quadrant_runs.merge_directions`).
* With four-quadrant runs, or with ``four_quadrant=True``, the fragment also holds the
  four-quadrant tables of each mode with C_h/η tables (:mod:`rptcal.tables.four_quadrant_build`),
  and one warning per zone names the zones where the tables are extended and the share.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rptcal import hydraulics
from rptcal.console import warn
from rptcal.conventions import MODES
from rptcal.errors import InputError
from rptcal.io.tables import numeric_column, read_table
from rptcal.rig import Rig
from rptcal.tables import OperatingPoints
from rptcal.tables.four_quadrant_runs import DirectionPoints, points_from_runs

__all__ = ["read_cfd_set", "read_cfd_runs", "ModeRuns", "DIMENSIONAL", "DIMENSIONLESS",
           "REGIONS"]

#: Columns of a dimensional CFD result set (SPEC §3.2)
DIMENSIONAL = ("omega1", "omega2", "Q", "h1", "h2", "tau1", "tau2")
#: Columns of a dimensionless CFD result set (SPEC §3.2)
DIMENSIONLESS = ("lambda1", "lambda2", "zeta", "Ch1", "Ch2", "eta1", "eta2")
#: Values of the optional ``region`` column (a blank cell is ``stable``)
REGIONS = ("stable", "four_quadrant")

_UNITS = {"omega1": "rad/s", "omega2": "rad/s", "Q": "m³/s", "h1": "m", "h2": "m",
          "tau1": "N·m", "tau2": "N·m"}
_ETA_SLACK = 1e-12          # round-off accepted above η = 1
_CONSISTENCY_RTOL = 1e-3    # λ2 = ζ·λ1, and given vs derived dimensionless columns


@dataclass
class ModeRuns:
    """The checked runs of one mode in one CFD file.

    Attributes
    ----------
    points : OperatingPoints
        The converged stable runs (they build the C_h/η tables).
    n_excluded : int
        Runs excluded as not converged.
    four_quadrant : DirectionPoints
        The converged four-quadrant runs as directions and coefficients in the mode's frame.
    """

    points: OperatingPoints
    n_excluded: int
    four_quadrant: DirectionPoints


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


def _regions(df, use: np.ndarray, labels: list[str]) -> np.ndarray:
    """The ``region`` of every row: ``""`` (blank or no column), ``stable``, ``four_quadrant``."""
    if "region" not in df.columns:
        return np.full(len(df), "", dtype=object)
    out = []
    for i, cell in enumerate(df["region"].tolist()):
        text = "" if _blank(cell) else str(cell).strip().lower()
        if use[i] and text and text not in REGIONS:
            raise InputError(f"{labels[i]}: unknown region '{str(cell).strip()}' (expected "
                             "stable or four_quadrant)")
        out.append(text)
    return np.array(out, dtype=object)


def _four_quadrant_rows(col: dict[str, np.ndarray], region: np.ndarray, use: np.ndarray,
                        labels: list[str]) -> np.ndarray:
    """The used rows that are four-quadrant runs; a ``stable`` row outside the normal zone is an
    error naming it."""
    outside = ~((col["Q"] > 0.0) & (col["omega1"] > 0.0) & (col["omega2"] > 0.0))
    hit = _first_bad(use & outside & (region == "stable"))
    if hit:
        i, more = hit
        raise InputError(f"{labels[i]}: region 'stable' but Q = {col['Q'][i]:.6g} m³/s, omega1 = "
                         f"{col['omega1'][i]:.6g} rad/s, omega2 = {col['omega2'][i]:.6g} rad/s: "
                         "a run with a flow or a speed ≤ 0 lies outside the normal zone (mark it "
                         f"four_quadrant){more}")
    return use & (outside | (region == "four_quadrant"))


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


def _dimensional(df, mode: np.ndarray, use: np.ndarray, labels: list[str], rig: Rig,
                 col: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    m = rig.machine
    R, A, rho, g = m.runner_radius, m.runner_area, m.rho, m.g
    if col is None:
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


def read_cfd_set(path: str | os.PathLike, rig: Rig, *, channels=None) -> dict[str, ModeRuns]:
    """Read and check one CFD result file: stable and four-quadrant runs (SPEC §3.2, issue #16).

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
        mode → :class:`ModeRuns` for the modes present in the file.

    Raises
    ------
    InputError
        A missing column, an unknown or empty mode or region, a run_id in both modes, an invalid
        value of a converged run, a stable run outside the normal zone, or a four-quadrant run
        without the dimensional columns (the message names the file, the 1-based row and the
        run_id).
    """
    path = Path(path)
    df = read_table(path, channels=channels, required=("mode",))
    labels = _row_labels(path, df)
    modes = _modes(path, df, labels)
    use = _converged(df)
    region = _regions(df, use, labels)
    have_dim = all(c in df.columns for c in DIMENSIONAL)
    have_dl = all(c in df.columns for c in DIMENSIONLESS)
    fourq = np.zeros(len(df), dtype=bool)
    col: dict[str, np.ndarray] = {}
    if have_dim:
        col = {n: _column(df, n, use, labels) for n in DIMENSIONAL}
        fourq = _four_quadrant_rows(col, region, use, labels)
        stable = use & ~fourq
        values = _dimensional(df, modes, stable, labels, rig, col)
        if have_dl:
            _cross_check(path, df, values, stable)
    elif have_dl:
        hit = _first_bad(use & (region == "four_quadrant"))
        if hit:
            i, more = hit
            raise InputError(f"{labels[i]}: a four-quadrant run needs the dimensional columns "
                             f"{', '.join(DIMENSIONAL)} (λ, ζ, C_h and η are undefined at Q = 0 "
                             f"or ω = 0){more}")
        values = _dimensionless(df, use, labels)
    else:
        miss_dim = [c for c in DIMENSIONAL if c not in df.columns]
        miss_dl = [c for c in DIMENSIONLESS if c not in df.columns]
        raise InputError(
            f"{path}: need the dimensional columns {', '.join(DIMENSIONAL)} (missing "
            f"{', '.join(miss_dim)}) or the dimensionless columns {', '.join(DIMENSIONLESS)} "
            f"(missing {', '.join(miss_dl)}); columns: {', '.join(map(str, df.columns))}")
    m = rig.machine
    out: dict[str, ModeRuns] = {}
    for mode in MODES:
        sel = modes == mode
        if not np.any(sel):
            continue
        idx = np.flatnonzero(sel & use & ~fourq)
        pts = OperatingPoints(**{n: values[n][idx] for n in DIMENSIONLESS},
                              labels=tuple(labels[i] for i in idx))
        iq = np.flatnonzero(sel & fourq)
        run = {n: (col[n][iq] if col else np.empty(0)) for n in DIMENSIONAL}
        fq = points_from_runs(mode, labels=[labels[i] for i in iq], R=m.runner_radius,
                              A=m.runner_area, rho=m.rho, g=m.g, **run)
        out[mode] = ModeRuns(pts, int(np.count_nonzero(sel & ~use)), fq)
    return out


def read_cfd_runs(path: str | os.PathLike, rig: Rig, *, channels=None
                  ) -> dict[str, tuple[OperatingPoints, int]]:
    """Read and check one CFD result file (SPEC §3.2): its stable runs.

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
        mode → (converged stable operating points, number of runs excluded as not converged),
        for the modes present in the file (four-quadrant runs: :func:`read_cfd_set`).

    Raises
    ------
    InputError
        As :func:`read_cfd_set`.
    """
    return {mode: (r.points, r.n_excluded)
            for mode, r in read_cfd_set(path, rig, channels=channels).items()}
