"""``rptcal calibrate-dtc``: the DTC calibration map from DTC-map logs (SPEC §4.3, paper §4.2).

Reads the logs (and, for ``--reference airgap``, the IM friction), finds the steady segments of
each drivetrain, builds the measured error map and its inverse with :mod:`rptcal.dtc`, validates
it by leaving one setpoint out, and writes a ``dtc`` fragment with ``/dtc/runner{1,2}`` (SPEC §5)
and optionally a figure (paper Fig. 8 and Fig. 10 analogues).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rptcal.bundle.layout import dtc_group, friction_pattern, read_friction, read_stage_file, write_dtc
from rptcal.commands.outputs import PLOT
from rptcal.commands.results import DtcResult, check_stage_outputs, write_stage_outputs
from rptcal.console import info, warn
from rptcal.dtc import (
    DEFAULT_OMEGA_TOL,
    DEFAULT_SETTLE,
    DEFAULT_TAU_TOL,
    DTCFit,
    SteadySegments,
    concat_segments,
    fit_dtc,
    identify_drive_lag,
    steady_segments,
)
from rptcal.errors import BundleError, InputError
from rptcal.friction import FrictionTable
from rptcal.io.fragment import make_fragment
from rptcal.io.logs import RigLog
from rptcal.io.sources import Logs, file_paths, log_sources, provenance_hashes
from rptcal.options import CalibrateDtc as CalibrateDtcOptions

__all__ = ["calibrate_dtc", "read_im_friction", "read_im_frictions"]

def read_im_friction(path: str | os.PathLike) -> dict[int, FrictionTable]:
    """The IM friction tables τ_f,IM(ω) per drivetrain from a friction fragment or a bundle.

    Parameters
    ----------
    path : str or path-like
        A ``friction`` fragment (``rptcal fit-friction --setup emulator --component im``) or a
        bundle, holding ``/friction/emulator/runnerN`` with datasets ``omega_im`` [rad/s] and
        ``tau_im`` [N·m].

    Returns
    -------
    dict of int to FrictionTable
        Runner index → table (linear inter- and extrapolation).

    Raises
    ------
    InputError, BundleError
        The file is missing or unreadable, is neither a friction fragment nor a bundle, or holds
        no IM friction table.
    """
    path = Path(path)
    groups, schema = read_stage_file(path, "friction")
    if groups is None:
        raise BundleError(f"{path}: not a friction fragment or bundle (schema "
                          f"{schema!r}); --friction needs the IM friction of the emulator setup")
    tables: dict[int, FrictionTable] = {}
    for r, group in read_friction(groups, "emulator").items():
        if not group.has_table("im"):
            continue
        try:
            tables[r] = group.table("im")
        except InputError as exc:
            raise InputError(f"{path}: {group.path}: {exc}") from None
    if not tables:
        raise InputError(f"{path}: no IM friction table ({friction_pattern('emulator')} with "
                         f"datasets omega_im, tau_im); make one with rptcal fit-friction LOG "
                         f"--setup emulator --component im")
    return tables


def read_im_frictions(paths: Sequence[str | os.PathLike]
                      ) -> tuple[dict[int, FrictionTable], dict[int, Path]]:
    """The IM friction tables of several files, merged by drivetrain.

    Files without IM tables (e.g. the PMSM fragment of the emulator setup, given beside the IM
    one as ``identify-inertia`` takes them) are passed over; each drivetrain must come from one
    file.

    Parameters
    ----------
    paths : sequence of path
        Friction fragments or bundles (see :func:`read_im_friction`); a file named twice counts
        once.

    Returns
    -------
    tables : dict of int to FrictionTable
        Runner index → IM friction table.
    sources : dict of int to Path
        Runner index → the file its table came from.

    Raises
    ------
    InputError, BundleError
        A file that is unreadable or no friction fragment or bundle; no file with an IM table
        (naming them); a drivetrain whose IM table is in two files (naming both).
    """
    files: list[Path] = []
    for p in map(Path, paths):
        if not any(_same_path(p, q) for q in files):
            files.append(p)
    if len(files) == 1:
        tables = read_im_friction(files[0])
        return tables, dict.fromkeys(tables, files[0])
    tables: dict[int, FrictionTable] = {}
    sources: dict[int, Path] = {}
    for f in files:
        try:
            found = read_im_friction(f)
        except InputError as exc:
            if "no IM friction table" not in str(exc):
                raise
            continue
        for r, table in found.items():
            if r in sources:
                raise InputError(f"--friction: runner{r} has an IM friction table in both "
                                 f"{sources[r]} and {f}; give one file per drivetrain")
            tables[r], sources[r] = table, f
    if not tables:
        raise InputError(f"--friction: none of {', '.join(map(str, files))} holds an IM "
                         "friction table (/friction/emulator/runnerN: omega_im, tau_im)")
    return tables, sources


def _same_path(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return str(a) == str(b)


def _dtc_runners(log: RigLog) -> list[int]:
    """Drivetrains of a log that carry DTC channels; each must have all three."""
    found = set()
    for name in log.channels:
        for prefix in ("tau_set", "tau"):
            rest = name[len(prefix):]
            if name.startswith(prefix) and rest.isdigit():
                found.add(int(rest))
                break
    runners = []
    for r in sorted(found):
        need = (f"omega{r}", f"tau{r}", f"tau_set{r}")
        missing = [c for c in need if c not in log]
        if missing:
            raise InputError(f"{log.path}: no channel '{missing[0]}' (a DTC map log needs "
                             f"{', '.join(need)}; channels: {', '.join(log.names)})")
        runners.append(r)
    if not runners:
        raise InputError(f"{log.path}: no drivetrain with DTC channels (a DTC map log needs "
                         f"omegaN, tauN and tau_setN; channels: {', '.join(log.names)})")
    return runners


def calibrate_dtc(logs: Logs, *, output: str | os.PathLike | None = None,
                  reference: str = "shaft",
                  friction: str | os.PathLike | Sequence[str | os.PathLike] | None = None,
                  channels: str | os.PathLike | None = None, settle: float = DEFAULT_SETTLE,
                  plot: str | os.PathLike | None = None, force: bool = False,
                  omega_tol: float = DEFAULT_OMEGA_TOL, tau_tol: float = DEFAULT_TAU_TOL,
                  rate: float | None = None) -> DtcResult:
    """Calibrate the DTC drives from DTC-map logs and write a ``dtc`` fragment (SPEC §4.3).

    Parameters
    ----------
    logs : path, DataFrame or sequence of them
        DTC-map logs (SPEC §3.3): held speeds, staircases of ``tau_setN`` and the sensor ``tauN``.
        Files, or DataFrames with the columns :func:`rptcal.read_log` gives (canonical names,
        SI), named ``<DataFrame k>`` in messages and the provenance (:mod:`rptcal.io.sources`).
    output : path or None
        The fragment to write (HDF5); None: nothing is written (the result's
        :meth:`~rptcal.commands.results.StageResult.save` writes it later).
    reference : {"shaft", "airgap"}
        Desired torque of the calibration: the sensor torque, or the air-gap torque τ + τ_f,IM.
    friction : path or sequence of path, optional
        IM friction (friction fragments or bundles); required for ``airgap``. With several files
        the IM tables of the drivetrains they hold are merged (:func:`read_im_frictions`).
    channels : path, optional
        Channel map (TOML) for the logs.
    settle : float
        Transient dropped after each setpoint step and each arrival at a speed [s].
    plot : path, optional
        Figure to write (suffix chooses the format): Fig. 8 and Fig. 10 analogues per drivetrain.
    force : bool
        Overwrite existing outputs.
    omega_tol, tau_tol : float
        Clustering tolerances of the held speeds [rad/s] and of the setpoints [N·m].
    rate : float or None
        MDF logs: resample the channels onto a uniform raster of this rate [Hz] instead of the
        fastest channel's time stamps (:func:`rptcal.io.logs.read_log`).

    Returns
    -------
    DtcResult
        A mapping ``{runnerN: {omega_range, tau_range, raw_rmse, calibrated_rmse}}`` (SPEC §4,
        with ``drive_lag``, ``drive_lag_std``, ``J_im_steps`` where the lag was identified).
        Also ``.to_frame()``, ``.plot()``, ``.save(path)`` (:mod:`rptcal.commands.results`).

    Raises
    ------
    InputError, BundleError, OutputExistsError
        Bad input (each with a one-line message); nothing is written then.
    """
    (sources,) = log_sources(logs)
    if not sources:
        raise InputError("calibrate-dtc: no log given")
    CalibrateDtcOptions(reference=reference, settle=settle, omega_tol=omega_tol, tau_tol=tau_tol,
                        channels=channels, rate=rate)     # checks the options
    if friction is None:
        fric_files: list[Path] = []
    elif isinstance(friction, (str, os.PathLike)):
        fric_files = [Path(friction)]
    else:
        fric_files = [Path(f) for f in friction]
    files = [*file_paths(sources), *fric_files, *([channels] if channels is not None else [])]
    output, plot_path, plot_fmt = check_stage_outputs(output, plot, force, files, figure=PLOT)

    fric_tables: dict[int, FrictionTable] = {}
    fric_sources: dict[int, Path] = {}
    if reference == "airgap":
        if not fric_files:
            raise InputError("--reference airgap needs --friction F (the emulator friction of "
                             "the induction machine: a friction fragment or a bundle)")
        fric_tables, fric_sources = read_im_frictions(fric_files)
    elif fric_files:
        warn(f"{', '.join(map(str, fric_files))}: --friction is only used with --reference "
             "airgap; ignored")

    per_runner: dict[int, list[SteadySegments]] = {}
    lags: dict[int, list] = {}
    for path in sources:
        log = path.read(channels=channels, rate=rate)
        for note in log.notes:
            info(f"{log.path}: {note}")
        for r in _dtc_runners(log):
            seg = steady_segments(log.t, log[f"omega{r}"], log[f"tau_set{r}"], log[f"tau{r}"],
                                  settle=settle, omega_tol=omega_tol, tau_tol=tau_tol,
                                  source=str(log.path),
                                  channels=(f"omega{r}", f"tau_set{r}", f"tau{r}"))
            per_runner.setdefault(r, []).append(seg)
            lags.setdefault(r, []).append(identify_drive_lag(
                log.t, log[f"tau_set{r}"], log[f"tau{r}"], log[f"omega{r}"]))

    fits: dict[int, DTCFit] = {}
    for r in sorted(per_runner):
        segs = concat_segments(per_runner[r])
        where = f"{', '.join(segs.sources)}: runner{r}" if len(segs.sources) <= 3 else \
            f"{len(segs.sources)} logs: runner{r}"
        fric = None
        if reference == "airgap":
            if r not in fric_tables:
                raise InputError(f"{', '.join(map(str, fric_files))}: no IM friction table for "
                                 f"runner{r} (/friction/emulator/runner{r}: omega_im, tau_im)")
            fric = fric_tables[r]
        fits[r] = fit_dtc(segs, reference=reference, friction_im=fric, omega_tol=omega_tol,
                          tau_tol=tau_tol, label=where)

    inputs: list[str | os.PathLike] = [p.path or p.name for p in sources]
    used = list(dict.fromkeys(fric_sources.values()))   # the files whose IM tables were used
    if reference == "airgap":
        inputs.extend(used)
    if channels is not None:
        inputs.append(channels)
    options = {"reference": reference, "settle": float(settle), "omega_tol": float(omega_tol),
               "tau_tol": float(tau_tol),
               "friction": (None if reference != "airgap" else str(used[0]) if len(used) == 1
                            else [str(f) for f in used]),
               "channels": str(channels) if channels is not None else None,
               **({"rate": rate} if rate is not None else {})}
    groups = write_dtc(fits)
    lag_found: dict[int, tuple[float, float, float, int]] = {}
    for r in fits:
        found = [g for g in lags.get(r, []) if math.isfinite(g.lag)]
        if not found:
            warn(f"runner{r}: no clean setpoint step in the DTC logs: the drive's torque lag is "
                 "not identified (the emulator then assumes 4 ms)")
            continue
        n = sum(g.n_steps for g in found)
        lag = sum(g.lag * g.n_steps for g in found) / n
        std = math.sqrt(sum((g.lag_std * g.n_steps) ** 2 for g in found)) / n
        j_ims = [g.J_im for g in found if math.isfinite(g.J_im)]
        j_im = float(np.median(j_ims)) if j_ims else math.nan
        lag_found[r] = (lag, std, j_im, n)
        node = groups[dtc_group(r)]
        node.attrs["drive_lag"] = lag
        node.attrs["drive_lag_std"] = std
        node.attrs["drive_lag_n_steps"] = n
        if math.isfinite(j_im):
            node.attrs["J_im_steps"] = j_im
    fragment = make_fragment("dtc", groups, inputs, options=options,
                             command="rptcal.calibrate_dtc", hashes=provenance_hashes(sources))

    summary = {}
    for r, f in fits.items():
        em, seg = f.error_map, f.segments
        n_fill = int(em.filled.sum())
        info(f"runner{r}: {len(seg)} steady segments from {len(seg.sources)} log(s); dropped "
             f"{seg.dropped_text()}")
        for note in f.notes:
            info(f"runner{r}: {note}")
        info(f"runner{r}: {em.omega.size} speeds {em.omega[0]:.4g}–{em.omega[-1]:.4g} rad/s × "
             f"{em.tau_set.size} setpoints {em.tau_set[0]:.4g}–{em.tau_set[-1]:.4g} N·m"
             + (f", {n_fill} cells without a measurement filled by linear inter/extrapolation"
                if n_fill else ""))
        cal = (f"{f.calibrated_rmse:.3g} N·m (leave one setpoint out)"
               if np.isfinite(f.calibrated_rmse) else "not estimated (fewer than 3 setpoints)")
        info(f"runner{r}: reference {reference}; uncalibrated error RMS {f.raw_rmse:.3g} N·m, "
             f"calibrated {cal}")
        summary[f"runner{r}"] = f.summary()
        if r in lag_found:
            lag, std, j_im, n = lag_found[r]
            info(f"runner{r}: drive torque lag {1e3 * lag:.3g} ± {1e3 * std:.2g} ms from {n} "
                 f"setpoint steps (IM-side inertia seen in them {j_im:.3g} kg·m²)")
            summary[f"runner{r}"].update({"drive_lag": lag, "drive_lag_std": std,
                                          "J_im_steps": j_im})
    result = DtcResult(summary=summary, fragment=fragment, inputs=files, output=output,
                       reference=reference, fits=fits)
    # Everything is computed; render the figure before writing anything.
    figure_bytes = None
    if plot_path is not None:
        from rptcal.report.figure_file import write_figure

        figure_bytes = write_figure(result.plot(), fmt=plot_fmt)
    write_stage_outputs(output, fragment, plot_path, figure_bytes, force=force, say=False)
    written = [str(p) for p in (output, plot_path) if p is not None]
    if written:
        info(f"wrote {' and '.join(written)}")
    return result
