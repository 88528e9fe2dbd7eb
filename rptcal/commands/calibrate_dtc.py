"""``rptcal calibrate-dtc``: the DTC calibration map from DTC-map logs (SPEC §4.3, paper §4.2).

Reads the logs (and, for ``--reference airgap``, the IM friction), finds the steady segments of
each drivetrain, builds the measured error map and its inverse with :mod:`rptcal.dtc`, validates
it by leaving one setpoint out, and writes a ``dtc`` fragment with ``/dtc/runner{1,2}`` (SPEC §5)
and optionally a figure (paper Fig. 8 and Fig. 10 analogues).
"""

from __future__ import annotations

import io
import math
import os
from pathlib import Path

import numpy as np

from rptcal.commands.outputs import check_fragment_output, check_output, plot_format
from rptcal.console import info, warn
from rptcal.dtc import (
    DEFAULT_OMEGA_TOL,
    DEFAULT_SETTLE,
    DEFAULT_TAU_TOL,
    REFERENCES,
    DTCFit,
    SteadySegments,
    concat_segments,
    fit_dtc,
    identify_drive_lag,
    steady_segments,
)
from rptcal.errors import BundleError, InputError
from rptcal.friction import FrictionTable
from rptcal.io.atomic import atomic_write_bytes
from rptcal.io.fragment import make_fragment, read_fragment, write_fragment
from rptcal.io.hdf5tree import read_tree
from rptcal.io.logs import RigLog, read_log

__all__ = ["calibrate_dtc", "read_im_friction"]

_BUNDLE_SCHEMA = "rptcal.bundle"
_FRAGMENT_SCHEMA = "rptcal.fragment"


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
    tree = read_tree(path)
    schema = tree.get("/").attrs.get("schema") if "/" in tree else None
    if schema == _FRAGMENT_SCHEMA:
        groups = read_fragment(path, kind="friction").groups
    elif schema == _BUNDLE_SCHEMA:
        groups = tree
    else:
        raise BundleError(f"{path}: not a friction fragment or bundle (schema "
                          f"{schema!r}); --friction needs the IM friction of the emulator setup")
    tables: dict[int, FrictionTable] = {}
    for r in (1, 2):
        node = groups.get(f"/friction/emulator/runner{r}")
        if node is None or not {"omega_im", "tau_im"} <= node.datasets.keys():
            continue
        try:
            tables[r] = FrictionTable(node.datasets["omega_im"], node.datasets["tau_im"])
        except InputError as exc:
            raise InputError(f"{path}: /friction/emulator/runner{r}: {exc}") from None
    if not tables:
        raise InputError(f"{path}: no IM friction table (/friction/emulator/runnerN with "
                         f"datasets omega_im, tau_im); make one with rptcal fit-friction LOG "
                         f"--setup emulator --component im")
    return tables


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


def calibrate_dtc(logs: list[str | os.PathLike], *, output: str | os.PathLike,
                  reference: str = "shaft", friction: str | os.PathLike | None = None,
                  channels: str | os.PathLike | None = None, settle: float = DEFAULT_SETTLE,
                  plot: str | os.PathLike | None = None, force: bool = False,
                  omega_tol: float = DEFAULT_OMEGA_TOL, tau_tol: float = DEFAULT_TAU_TOL,
                  rate: float | None = None) -> dict:
    """Calibrate the DTC drives from DTC-map logs and write a ``dtc`` fragment (SPEC §4.3).

    Parameters
    ----------
    logs : list of path
        DTC-map logs (SPEC §3.3): held speeds, staircases of ``tau_setN`` and the sensor ``tauN``.
    output : path
        The fragment to write (HDF5).
    reference : {"shaft", "airgap"}
        Desired torque of the calibration: the sensor torque, or the air-gap torque τ + τ_f,IM.
    friction : path, optional
        IM friction (friction fragment or bundle); required for ``airgap``.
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
    dict
        ``{runnerN: {omega_range, tau_range, raw_rmse, calibrated_rmse}}`` (SPEC §4).

    Raises
    ------
    InputError, BundleError, OutputExistsError
        Bad input (each with a one-line message); nothing is written then.
    """
    if not logs:
        raise InputError("calibrate-dtc: no log given")
    if reference not in REFERENCES:
        raise InputError(f"--reference {reference!r}: expected shaft or airgap")
    if not (math.isfinite(settle) and settle >= 0.0):
        raise InputError(f"--settle {settle!r}: must be a finite time >= 0 s")
    output = Path(output)
    inputs = [*logs, *([friction] if friction is not None else []),
              *([channels] if channels is not None else [])]
    check_fragment_output(output, force, inputs)
    plot_path = Path(plot) if plot is not None else None
    plot_fmt = None
    if plot_path is not None:
        if plot_path.resolve() == output.resolve():
            raise InputError(f"{plot_path}: --plot and -o name the same file")
        check_output(plot_path, force, "--plot", inputs)
        plot_fmt = plot_format(plot_path)

    fric_tables: dict[int, FrictionTable] = {}
    if reference == "airgap":
        if friction is None:
            raise InputError("--reference airgap needs --friction F (the emulator friction of "
                             "the induction machine: a friction fragment or a bundle)")
        fric_tables = read_im_friction(friction)
    elif friction is not None:
        warn(f"{friction}: --friction is only used with --reference airgap; ignored")

    per_runner: dict[int, list[SteadySegments]] = {}
    lags: dict[int, list] = {}
    for path in logs:
        log = read_log(path, channels=channels, rate=rate)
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
                raise InputError(f"{friction}: no IM friction table for runner{r} "
                                 f"(/friction/emulator/runner{r}: omega_im, tau_im)")
            fric = fric_tables[r]
        fits[r] = fit_dtc(segs, reference=reference, friction_im=fric, omega_tol=omega_tol,
                          tau_tol=tau_tol, label=where)

    # Everything is computed; render the figure before writing anything.
    figure_bytes = None
    if plot_path is not None:
        from rptcal.report.dtc_plot import plot_dtc_summary

        fig = plot_dtc_summary({f"runner{r}": f for r, f in fits.items()})
        buf = io.BytesIO()
        fig.savefig(buf, format=plot_fmt)
        figure_bytes = buf.getvalue()

    inputs: list[str | os.PathLike] = list(logs)
    if reference == "airgap" and friction is not None:
        inputs.append(friction)
    if channels is not None:
        inputs.append(channels)
    options = {"reference": reference, "settle": float(settle), "omega_tol": float(omega_tol),
               "tau_tol": float(tau_tol),
               "friction": str(friction) if reference == "airgap" else None,
               "channels": str(channels) if channels is not None else None,
               **({"rate": rate} if rate is not None else {})}
    groups = {f"/dtc/runner{r}": f.to_node() for r, f in fits.items()}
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
        node = groups[f"/dtc/runner{r}"]
        node.attrs["drive_lag"] = lag
        node.attrs["drive_lag_std"] = std
        node.attrs["drive_lag_n_steps"] = n
        if math.isfinite(j_im):
            node.attrs["J_im_steps"] = j_im
    fragment = make_fragment("dtc", groups, inputs, options=options,
                             command="rptcal.calibrate_dtc")
    write_fragment(output, fragment, force=force)
    if figure_bytes is not None:
        atomic_write_bytes(plot_path, figure_bytes, force=force)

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
    info(f"wrote {output}" + (f" and {plot_path}" if plot_path is not None else ""))
    return summary
