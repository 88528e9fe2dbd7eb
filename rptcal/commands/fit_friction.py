"""``rptcal fit-friction``: friction from the speed plateaus of friction-step logs (SPEC §4.2).

Reads the logs, finds the steady part of every speed plateau of each drivetrain present
(:func:`rptcal.friction.friction_plateau_means`), fits eq. (10) to the plateau means
(:func:`rptcal.friction.fit_linear_friction`) and, for the emulator setup, makes the friction
table of each machine (:func:`rptcal.friction.table_from_plateaus`) and, when both machines are
given, the drivetrain table (:func:`rptcal.friction.drivetrain_friction`). Writes a ``friction``
fragment (SPEC §5) and optionally a Fig. 6 analogue.

Which machine a log of the emulator setup characterises (``component``) is given

* once, for all logs: ``--component im``;
* once per log, in the order of the logs: ``--component im --component pmsm`` for two logs;
* or not at all: each log's file name must then contain ``im`` or ``pmsm`` as a word
  (separated by ``_``, ``-``, ``.`` or the like), e.g. ``friction_emulator_im.parquet``.

Zero offset of the torque sensor (``--offset auto|none|VALUE``): with ``auto``, when the plateaus
cover both directions of rotation, a constant torque is fitted with α and β (friction is odd in
ω, an offset even); else the stretches of at least 2 s at standstill (speed exactly 0, the first
and last 0.25 s left out; not in ``pmsm`` logs, where the AF-PMSM's cogging holds torque at rest)
give it, as their mean with a standard error from 0.1-s block means. With neither, β includes the
offset and a warning says so; ``VALUE`` gives it (hydraulic setup), e.g. the sensor at standstill
with the drive off after a coast-down (``identify-inertia`` reports it). The offset, its standard
error and its source are stored (``offset``, ``offset_std``, ``offset_source``; emulator
``offset_im`` …). Hydraulic setup: the offset is taken off the plateau torques, so it is kept
out of β. The emulator tables keep the measured plateau torques as they are: the IM and the
AF-PMSM are characterised through the same sensor with opposite signs, so its offset cancels in
the drivetrain sum.

Fit-quality gate: fewer than 6 plateaus, plateaus covering less than half the top speed, or (eq.
10 of the hydraulic setup) a standard error of α or β above 2 % make a marginal fit (a warning,
listed under ``warnings`` in the summary and the fragment); a standard error above 10 % a bad
one, an error unless ``--accept-poor-fit``. ``tau_u_im``, ``tau_u_pmsm``: the standard
uncertainty of a table torque (the median plateau standard error).

Logs of the same component and drivetrain are pooled. With both components in one call the
fragment holds the drivetrain table ``omega``, ``tau`` and ``alpha``, ``beta`` too (their sums);
with one component per call, ``bundle build`` combines the fragments.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from concurrent.futures import Future, wait
from pathlib import Path
from typing import Any

import numpy as np

from rptcal.allocator import keep_freed_memory
from rptcal.bundle.layout import friction_group
from rptcal.commands.outputs import FRICTION_PLOT
from rptcal.commands.results import FrictionResult, check_stage_outputs, write_stage_outputs
from rptcal.console import info, warn
from rptcal.conventions import COMPONENTS, SETUPS
from rptcal.cores import usable_cores, worker_pool
from rptcal.errors import ComputationError, InputError
from rptcal.friction import (
    DrivetrainFitError,
    FrictionFit,
    FrictionPlateaus,
    FrictionTable,
    drivetrain_friction,
    fit_linear_friction,
    friction_plateau_means,
    table_from_plateaus,
)
from rptcal.friction.quality import MIN_COVERAGE, MIN_GOOD_PLATEAUS, REL_STD_LIMITS, fit_gate
from rptcal.friction.standstill import STANDSTILL_MIN, standstill_zero
from rptcal.io.channels import load_channel_map
from rptcal.io.fragment import make_fragment
from rptcal.io.hdf5tree import Node
from rptcal.io.logs import RigLog
from rptcal.io.sources import Logs, LogSource, file_paths, log_sources, provenance_hashes
from rptcal.options import FitFriction as FitFrictionOptions
from rptcal.options import parse_offset
from rptcal.provenance import file_sha256_idle

__all__ = ["fit_friction", "SETUPS", "COMPONENTS", "component_from_name", "parse_offset",
           "standstill_zero", "STANDSTILL_MIN", "fit_gate", "REL_STD_LIMITS", "MIN_GOOD_PLATEAUS",
           "MIN_COVERAGE"]

def component_from_name(path: str | os.PathLike) -> str | None:
    """The machine a log characterises, from its file name: ``im`` or ``pmsm`` as a word.

    Parameters
    ----------
    path : str or path-like
        The log file.

    Returns
    -------
    str or None
        ``"im"`` or ``"pmsm"``, or ``None`` when the name holds neither or both.

    Examples
    --------
    >>> component_from_name("logs/friction_emulator_im.parquet")
    'im'
    >>> component_from_name("logs/pmsm-run3.csv")
    'pmsm'
    >>> component_from_name("logs/trim.csv") is None
    True
    """
    words = set(re.split(r"[^a-z0-9]+", Path(path).name.lower()))
    found = [c for c in COMPONENTS if c in words]
    return found[0] if len(found) == 1 else None


def _components(logs: Sequence[LogSource], setup: str, component) -> list[str | None]:
    """The component of each log (see the module notes)."""
    if component is None:
        comps: list[str] = []
    elif isinstance(component, str):
        comps = [component]
    else:
        comps = [str(c) for c in component]
    for c in comps:
        if c not in COMPONENTS:
            raise InputError(f"--component '{c}': expected 'im' or 'pmsm'")
    if setup == "hydraulic":
        if comps:
            raise InputError("--component applies to --setup emulator only (the hydraulic setup "
                             "characterises the whole runner drivetrain)")
        return [None] * len(logs)
    if len(comps) == 1:
        return comps * len(logs)
    if len(comps) == len(logs):
        return comps
    if comps:
        raise InputError(f"--component given {len(comps)} times for {len(logs)} logs: give it "
                         "once for all logs, or once per log in the order of the logs")
    out = []
    for p in logs:
        c = component_from_name(p.name) if p.is_file else None
        if c is None:
            hint = "name the file with _im or _pmsm" if p.is_file else "a DataFrame has no name"
            raise InputError(f"{p}: cannot tell whether this log characterises the 'im' or the "
                             f"'pmsm' (give --component, or {hint})")
        out.append(c)
    return out


def _check_distinct_machines(sources: Sequence[LogSource], comps: Sequence[str | None]) -> None:
    """Refuse one log given for both machines of the emulator setup (issue #14).

    Logs are compared by SHA-256 (a copy under another name counts; DataFrames by their values,
    :func:`rptcal.io.sources.frame_sha256`), and only those of equal size (files: bytes,
    DataFrames: rows) are hashed.

    Raises
    ------
    InputError
        Naming both logs and the two components.
    """
    by_size: dict[Any, list[tuple[LogSource, str]]] = {}
    for src, comp in zip(sources, comps, strict=True):
        if comp is None:
            continue
        size = src.size() if src.is_file else ("rows", len(src.frame))
        if size is None:
            continue  # read_log reports a missing or unreadable log
        by_size.setdefault(size, []).append((src, comp))
    for group in by_size.values():
        if len({c for _, c in group}) < 2:
            continue
        seen: dict[str, tuple[LogSource, str]] = {}
        for src, comp in group:
            digest = src.sha256()
            if digest in seen and seen[digest][1] != comp:
                first, first_comp = seen[digest]
                same = ("the same content (SHA-256)" if not src.same_file(first)
                        else "the same file" if src.is_file else "the same DataFrame")
                raise InputError(f"{src}: given as the {comp} log but {same} as the "
                                 f"{first_comp} log {first}; each machine needs its own "
                                 "staircase")
            seen.setdefault(digest, (src, comp))


def _each_in_threads(fn, items: list) -> list:
    """``[fn(x) for x in items]``: the first in this thread, the others in the worker pool
    (:func:`rptcal.cores.worker_pool`). The drivetrains of a log are independent, and numpy
    releases the GIL in their array work."""
    if len(items) < 2 or usable_cores() < 2:
        return [fn(x) for x in items]
    rest = [worker_pool().submit(fn, x) for x in items[1:]]
    try:
        first = fn(items[0])
    except BaseException:
        wait(rest)  # leave no work running behind an error
        raise
    return [first, *(f.result() for f in rest)]  # re-raises a worker's error


def _hash_later(source: LogSource) -> Future[str]:
    """The SHA-256 of a log, started now: a file's in a thread of the lowest priority
    (:func:`rptcal.provenance.file_sha256_idle`), a DataFrame's in the worker pool."""
    return file_sha256_idle(source.path) if source.path is not None else source.sha256_later()


def _runner_channels(log: RigLog) -> list[int]:
    """Drivetrains of a friction log; each needs both ``omegaN`` and ``tauN``."""
    runners = log.runners()
    if not runners:
        raise InputError(f"{log.path}: no drivetrain channels (need omega1 and tau1, or omega2 "
                         f"and tau2; channels: {', '.join(log.names)})")
    for r in runners:
        log.require(f"omega{r}", f"tau{r}")
    return runners


def _fit_entry(fit: FrictionFit, suffix: str) -> dict[str, Any]:
    return {f"alpha{suffix}": fit.alpha, f"beta{suffix}": fit.beta,
            f"alpha{suffix}_std": fit.alpha_std, f"beta{suffix}_std": fit.beta_std,
            f"n_plateaus{suffix}": int(fit.n), f"rmse{suffix}": fit.rmse,
            f"fit_offset{suffix}": fit.offset}


def _plateau_datasets(p: FrictionPlateaus, suffix: str) -> dict[str, np.ndarray]:
    return {f"plateau_omega{suffix}": p.omega, f"plateau_tau{suffix}": p.tau,
            f"plateau_std{suffix}": p.std, f"plateau_duration{suffix}": p.duration}


def _summary(fit: FrictionFit, lut: tuple[np.ndarray, np.ndarray]) -> dict[str, Any]:
    return {"alpha": fit.alpha, "beta": fit.beta, "alpha_std": fit.alpha_std,
            "beta_std": fit.beta_std, "n_plateaus": int(fit.n), "rmse": fit.rmse,
            "lut_omega": lut[0].tolist(), "lut_tau": lut[1].tolist()}


def _machine_inertia(parts: list, friction):
    """The inertia of an emulator machine from the speed steps of its staircase logs
    (:func:`rptcal.friction.step_inertia`), pooled over the logs by inverse variance; None if no
    log has two usable steps."""
    from rptcal.friction import StepInertia, step_inertia

    found = [step_inertia(t, w, y, plats, friction) for t, w, y, plats in parts]
    found = [f for f in found if np.isfinite(f.J) and f.J > 0.0]
    if not found:
        return None
    weights = np.array([1.0 / max(f.J_std, 1e-12) ** 2 for f in found])
    J = float(np.sum(weights * np.array([f.J for f in found])) / weights.sum())
    return StepInertia(J, float(1.0 / np.sqrt(weights.sum())), sum(f.n_steps for f in found))


def fit_friction(logs: Logs, *, setup: str, output: str | os.PathLike | None = None,
                 component: str | Sequence[str] | None = None,
                 plot: str | os.PathLike | None = None, channels: str | os.PathLike | None = None,
                 robust: str | None = None, f_scale: float | None = None,
                 settle: float = FitFrictionOptions.settle,
                 min_duration: float = FitFrictionOptions.min_duration,
                 omega_min: float = FitFrictionOptions.omega_min,
                 merge_tol: float = FitFrictionOptions.merge_tol,
                 force: bool = False, rate: float | None = None, offset="auto",
                 offset_from: Logs = (),
                 accept_poor_fit: bool = False) -> FrictionResult:
    """Identify friction from friction-step logs and write a ``friction`` fragment.

    Parameters
    ----------
    logs : path, DataFrame or sequence of them
        Friction-step logs (SPEC §3.3), one or both drivetrains each: files, or DataFrames with
        the columns :func:`rptcal.read_log` gives (canonical names, SI), named ``<DataFrame k>``
        in messages and the provenance (:mod:`rptcal.io.sources`).
    setup : {"hydraulic", "emulator"}
        Test setup the logs come from.
    output : path or None
        The fragment to write; None: nothing is written (the result's :meth:`~rptcal.commands.
        results.StageResult.save` writes it later).
    component : str, sequence of str or None
        Emulator setup: ``im`` or ``pmsm``, once for all logs or once per log; ``None`` reads it
        from the file names (module notes).
    plot : path or None
        Also write a Fig. 6 analogue (format from the suffix: .png, .svg, .pdf…).
    channels : path or None
        Channel map (TOML) of the logger's channel names.
    robust : str or None
        Robust loss for the fit of eq. (10): ``soft_l1``, ``huber`` or ``cauchy``; ``None`` or
        ``linear`` for ordinary least squares.
    f_scale : float or None
        Robust loss scale (default two robust standard deviations of the ordinary residuals) [N·m].
    settle : float
        Time dropped at the start of each plateau [s].
    min_duration : float
        Shortest steady part of a plateau used [s].
    omega_min : float
        Plateaus slower than this are ignored (friction undefined at standstill) [rad/s].
    merge_tol : float
        Plateau speeds closer than this become one table breakpoint [rad/s].
    force : bool
        Overwrite existing outputs.
    rate : float or None
        MDF logs: resample the channels onto a uniform raster of this rate [Hz] instead of the
        fastest channel's time stamps (:func:`rptcal.io.logs.read_log`).
    offset : {"auto", "none"} or float
        Zero offset of the torque sensor (module notes): ``auto`` estimates it from plateaus in
        both directions or, failing those, standstill stretches; ``none`` assumes none; a value
        is the offset in the logs' torque [N·m] (hydraulic setup). Hydraulic: kept out of beta.
    offset_from : path, DataFrame or sequence of them
        Hydraulic setup, ``offset="auto"``: more logs whose standstill stretches give the
        sensor's zero (e.g. the coast-downs, which end at rest with the AF-PMSM off); pooled
        with the friction logs' own standstills by inverse variance.
    accept_poor_fit : bool
        Keep a fit that fails the quality gate (a warning instead of an error).

    Returns
    -------
    FrictionResult
        A mapping ``{runnerN: {alpha, beta, alpha_std, beta_std, n_plateaus, rmse, lut_omega,
        lut_tau}}`` (SPEC §4); emulator setup also ``component``, and with both machines the
        drivetrain values plus ``im`` and ``pmsm`` sub-dicts. Also ``.to_frame()``,
        ``.plot()``, ``.save(path)`` (:mod:`rptcal.commands.results`).

    Raises
    ------
    InputError
        Bad options, unreadable logs, a log without the drivetrain channels, time not increasing.
    ComputationError
        No plateau in a log, or fewer than 3 plateaus for a drivetrain.
    OutputExistsError
        An output exists and ``force`` is false.

    Notes
    -----
    The first call has glibc's ``malloc`` keep up to 64 MB of freed memory in the process for
    the next arrays, from then on (:func:`rptcal.allocator.keep_freed_memory`).
    """
    keep_freed_memory()  # the plateaus' temporaries reuse freed pages (rptcal.allocator)
    paths, zero_paths = log_sources(logs, offset_from)
    opts = FitFrictionOptions(setup=setup, robust=robust, f_scale=f_scale, settle=settle,
                              min_duration=min_duration, omega_min=omega_min,
                              merge_tol=merge_tol, offset=offset, component=component,
                              offset_from=tuple(zero_paths), accept_poor_fit=accept_poor_fit,
                              channels=channels, rate=rate)   # checks the options
    loss, offset_mode = opts.loss, opts.offset_mode
    if not paths:
        raise InputError("no log given")
    comps = _components(paths, setup, component)
    _check_distinct_machines(paths, comps)
    files = [*file_paths(paths), *file_paths(zero_paths),
             *([channels] if channels is not None else [])]
    out_path, plot_path, plot_fmt = check_stage_outputs(output, plot, force, files,
                                                        figure=FRICTION_PLOT)
    cmap = load_channel_map(channels) if channels is not None else None

    # -- plateaus of every log, pooled per (runner, component) --------------------------------
    pooled: dict[tuple[int, str | None], list[FrictionPlateaus]] = {}
    sources: dict[tuple[int, str | None], list[str]] = {}
    steps: dict[tuple[int, str], list] = {}     # emulator machines: their steps give J (eq. 8)
    hashes: dict[str, Future[str]] = {}
    stills: dict[tuple[int, str | None], list[tuple[float, float, float]]] = {}
    for path, comp in zip(paths, comps, strict=True):
        # hash it for the provenance while it is read, on the core time the read leaves
        if path.name not in hashes:
            hashes[path.name] = _hash_later(path)
        try:
            log = path.read(channels=cmap, keep_float32=True, rate=rate)
        except BaseException:
            wait(hashes.values())  # leave no work running behind an error
            raise
        for note in log.notes:
            info(f"{path}: {note}")
        runners = _runner_channels(log)

        # the sensor's zero from the standstills too, in the same worker: the AF-PMSM's
        # cogging holds torque at rest, so not from a pmsm log
        zero_wanted = offset_mode == "auto" and comp != "pmsm"

        def plateaus_of(r: int, log: RigLog = log, zero_wanted: bool = zero_wanted
                        ) -> tuple[FrictionPlateaus, tuple | None]:
            plats = friction_plateau_means(log.t, log[f"omega{r}"], log[f"tau{r}"],
                                           omega_min=omega_min, settle=settle,
                                           min_duration=min_duration)
            zero = standstill_zero(log.t, log[f"omega{r}"], log[f"tau{r}"]) \
                if zero_wanted and len(plats) else None
            return plats, zero
        for r, (plats, zero) in zip(runners, _each_in_threads(plateaus_of, runners),
                                    strict=True):
            what = f"runner{r}" + (f" {comp}" if comp else "")
            if len(plats) == 0:
                raise ComputationError(f"{path}: {what}: no speed plateau found (channels "
                                       f"omega{r}, tau{r}; need steady stretches of at least "
                                       f"{min_duration:g} s after {settle:g} s settling, "
                                       f"|omega| >= {omega_min:g} rad/s)")
            dropped = []
            if plats.n_rejected:
                dropped.append(f"{plats.n_rejected} torque samples left out: the blocks that "
                               "hold outliers or missing values")
            if plats.n_slow:
                dropped.append(f"{plats.n_slow} plateau(s) below {omega_min:g} rad/s ignored")
            info(f"{path}: {what}: {len(plats)} plateaus, "
                 f"{plats.omega.min():.4g}..{plats.omega.max():.4g} rad/s"
                 + (f" ({'; '.join(dropped)})" if dropped else ""))
            pooled.setdefault((r, comp), []).append(plats)
            if zero is not None:
                stills.setdefault((r, comp), []).append(zero)
            sources.setdefault((r, comp), []).append(path.name)
            if comp is not None:
                steps.setdefault((r, comp), []).append((log.t, log[f"omega{r}"], log[f"tau{r}"],
                                                        plats))

    # -- the sensor's zero from other logs' standstills (--offset-from) ------------------------
    for path in zero_paths:
        log = path.read(channels=cmap, keep_float32=True, rate=rate)
        if path.name not in hashes:
            hashes[path.name] = _hash_later(path)
        found = []
        for r in _runner_channels(log):
            if (r, None) not in pooled:
                continue
            zero = standstill_zero(log.t, log[f"omega{r}"], log[f"tau{r}"])
            if zero is not None:
                stills.setdefault((r, None), []).append(zero)
                found.append(f"runner{r} {zero[0]:+.4g} ± {zero[1]:.2g} N·m ({zero[2]:.3g} s)")
        if not found:
            raise ComputationError(f"{path}: --offset-from: no standstill of at least "
                                   f"{STANDSTILL_MIN:g} s (encoder speed exactly 0) of a runner "
                                   "whose friction is fitted")
        info(f"{path}: sensor zero at standstill: {'; '.join(found)}")

    # -- fits and tables ---------------------------------------------------------------------
    fits: dict[tuple[int, str | None], FrictionFit] = {}
    offsets: dict[tuple[int, str | None], tuple[float, float, str]] = {}
    gate_warnings: dict[int, list[str]] = {}
    tables: dict[tuple[int, str | None], tuple[np.ndarray, np.ndarray]] = {}
    allp: dict[tuple[int, str | None], FrictionPlateaus] = {}
    for key in sorted(pooled, key=lambda k: (k[0], k[1] or "")):
        r, comp = key
        p = FrictionPlateaus.concatenate(pooled[key])
        where = ", ".join(sources[key]) if len(sources[key]) <= 3 else \
            f"{len(sources[key])} logs"
        what = f"runner{r}" + (f" {comp}" if comp else "")
        if len(p) < 3:
            raise ComputationError(f"{where}: {what}: only {len(p)} plateau"
                                   f"{'s' if len(p) != 1 else ''} found, at least 3 are needed")
        both = min(np.count_nonzero(p.omega > 0), np.count_nonzero(p.omega < 0)) >= 2
        fit_c = both and offset_mode == "auto"
        zero, zero_u, zero_src = 0.0, float("nan"), "none"
        if isinstance(offset_mode, float):
            zero, zero_u, zero_src = offset_mode, 0.0, "given (--offset)"
        elif offset_mode == "auto" and not fit_c and stills.get(key):
            got = stills[key]
            wts = np.array([1.0 / max(u, 1e-6) ** 2 for _, u, _ in got])
            zero = float(np.sum(wts * np.array([v for v, _, _ in got])) / wts.sum())
            zero_u = float(1.0 / math.sqrt(wts.sum()))
            zero_src = f"standstill ({sum(d for _, _, d in got):.3g} s)"
        # the emulator tables keep the measured torques: the sensor's offset enters the IM and
        # the AF-PMSM tables with opposite signs and cancels in the drivetrain sum
        shift = zero if setup == "hydraulic" else 0.0
        try:
            fit = fit_linear_friction(p.omega, p.tau - shift, loss=loss, f_scale=f_scale,
                                      offset=fit_c)
        except (ComputationError, InputError) as exc:   # name the logs (issue #14)
            raise type(exc)(f"{where}: {what}: {exc}") from None
        if fit_c:
            zero, zero_u, zero_src = fit.offset, fit.offset_std, "plateaus in both directions"
        offsets[key] = (zero, zero_u, zero_src)
        if zero_src == "none" and offset_mode == "auto" and setup == "hydraulic":
            text = (f"{where}: {what}: no zero reference of the torque sensor (plateaus in one "
                    f"direction, no standstill of {STANDSTILL_MIN:g} s): beta includes its "
                    "offset; give --offset VALUE (e.g. the sensor at standstill with the drive "
                    "off, which identify-inertia reports)")
            warn(text)
            gate_warnings.setdefault(r, []).append(text)
        level, reasons = fit_gate(fit, p, linear=setup == "hydraulic")
        if level == "bad" and not accept_poor_fit:
            raise ComputationError(f"{where}: {what}: poor friction fit: {'; '.join(reasons)} "
                                   "(--accept-poor-fit keeps it)")
        if level != "good":
            text = f"{where}: {what}: {level} friction fit: {'; '.join(reasons)}"
            warn(text)
            gate_warnings.setdefault(r, []).append(text)
        fits[key], allp[key] = fit, p
        tables[key] = table_from_plateaus(p.omega, p.tau, p.n, merge_tol=merge_tol)
        if tables[key][0].size < 2:
            raise ComputationError(f"{where}: {what}: all plateaus at one speed "
                                   f"({tables[key][0][0]:.4g} rad/s)")
        info(f"{what}: alpha = {fit.alpha:.5g} ± {fit.alpha_std:.2g} N·m·s, "
             f"beta = {fit.beta:.5g} ± {fit.beta_std:.2g} N·m, rmse {fit.rmse:.3g} N·m "
             f"({fit.n} plateaus{', loss ' + loss if loss != 'linear' else ''}"
             + (", both directions" if both else "") + ")"
             + (f"; sensor offset {zero:+.4g} ± {zero_u:.2g} N·m from the {zero_src}"
                + (" (kept out of beta)" if setup == "hydraulic" else "")
                if zero_src != "none" else ""))
        if fit.alpha < 0.0 or fit.beta < 0.0:
            warn(f"{what}: negative friction coefficient (alpha {fit.alpha:.4g}, "
                 f"beta {fit.beta:.4g}); check the torque sign of the logs (SPEC §3.3)")

    # -- groups ------------------------------------------------------------------------------
    groups: dict[str, Node] = {}
    summary: dict[str, Any] = {}
    series: list[dict[str, Any]] = []  # the figure's FrictionSeries (matplotlib loads late)
    runners = sorted({r for r, _ in fits})
    for r in runners:
        name = f"runner{r}"
        if setup == "hydraulic":
            fit, p = fits[(r, None)], allp[(r, None)]
            zero, zero_u, zero_src = offsets[(r, None)]
            attrs = {**_fit_entry(fit, ""), "loss": loss, "offset": zero,
                     "offset_source": zero_src}
            if math.isfinite(zero_u):   # none assumed: no uncertainty to store
                attrs["offset_std"] = zero_u
            if gate_warnings.get(r):
                attrs["warnings"] = list(gate_warnings[r])
            groups[friction_group("hydraulic", name)] = Node(
                attrs=attrs, datasets=_plateau_datasets(p, ""))
            summary[name] = {**_summary(fit, tables[(r, None)]), "offset": zero,
                             "offset_std": zero_u, "offset_source": zero_src,
                             "warnings": list(gate_warnings.get(r, []))}
            series.append(dict(label="hydraulic", omega=p.omega, tau=p.tau, std=p.std,
                               model=fit.model, setup="hydraulic", panel=name))
            continue
        node = Node()
        present = [c for c in COMPONENTS if (r, c) in fits]
        for c in present:
            fit, p, lut = fits[(r, c)], allp[(r, c)], tables[(r, c)]
            node.attrs.update(_fit_entry(fit, f"_{c}"))
            node.attrs[f"loss_{c}"] = loss  # per machine: fragments of im and pmsm may differ
            zero, zero_u, zero_src = offsets[(r, c)]
            node.attrs[f"offset_{c}"] = zero
            if math.isfinite(zero_u):
                node.attrs[f"offset_{c}_std"] = zero_u
            node.attrs[f"offset_{c}_source"] = zero_src
            # standard uncertainty of a table torque: the median plateau standard error
            node.attrs[f"tau_u_{c}"] = float(np.median(p.std / np.sqrt(np.maximum(p.n, 1))))
            node.datasets[f"omega_{c}"] = lut[0]
            node.datasets[f"tau_{c}"] = lut[1]
            node.datasets.update(_plateau_datasets(p, f"_{c}"))
            inertia = _machine_inertia(steps.get((r, c), []), FrictionTable(*lut))
            if inertia is not None:
                node.attrs[f"J_{c}"] = inertia.J
                node.attrs[f"J_{c}_std"] = inertia.J_std
                node.attrs[f"J_{c}_n_steps"] = inertia.n_steps
                info(f"{name} {c}: inertia from the {inertia.n_steps} speed steps "
                     f"J_{c} = {inertia.J:.4g} ± {inertia.J_std:.2g} kg·m² (the torque-sensor "
                     "side split the load observer of the emulator uses)")
            series.append(dict(label=f"emulator {c}", omega=p.omega, tau=p.tau, std=p.std,
                               model=FrictionTable(*lut), setup="emulator", panel=name))
        if len(present) == 2:
            fi, fp = fits[(r, "im")], fits[(r, "pmsm")]
            try:   # the table and its eq. (10) fit with alpha, beta >= 0, as bundle build does
                dtf = drivetrain_friction(*tables[(r, "im")], *tables[(r, "pmsm")],
                                          omega_min=omega_min)
            except DrivetrainFitError as exc:
                raise ComputationError(f"runner{r}: the im and pmsm plateaus overlap too little "
                                       f"for the drivetrain ({exc.lo:.4g}..{exc.hi:.4g} rad/s): "
                                       f"{exc.reason}") from None
            omega_dt, tau_dt, fd = dtf.omega, dtf.tau, dtf.fit
            node.datasets["omega"], node.datasets["tau"] = omega_dt, tau_dt
            lo, hi = fd.lo, fd.hi
            if fd.constrained:
                text = fd.constraint_note(name)
                warn(text)
                gate_warnings.setdefault(r, []).append(text)
            drive = {"alpha": fd.alpha, "beta": fd.beta, "alpha_std": fd.alpha_std,
                     "beta_std": fd.beta_std, "n_plateaus": int(fi.n + fp.n), "rmse": fd.rmse}
            node.attrs.update(drive)
            node.attrs["fit_offset"] = fd.offset
            summary[name] = {**drive, "lut_omega": omega_dt.tolist(),
                             "lut_tau": tau_dt.tolist(), "component": "im+pmsm",
                             "im": _summary(fi, tables[(r, "im")]),
                             "pmsm": _summary(fp, tables[(r, "pmsm")])}
            series.append(dict(label="emulator drivetrain (im + pmsm)",
                               model=FrictionTable(omega_dt, tau_dt), setup="emulator",
                               omega_range=(lo, hi), panel=name))
            info(f"{name}: drivetrain table (im + pmsm), {omega_dt.size} breakpoints "
                 f"{omega_dt[0]:.4g}..{omega_dt[-1]:.4g} rad/s, both machines measured over "
                 f"{lo:.4g}..{hi:.4g} rad/s (outside it one table is extrapolated); "
                 f"for information alpha = {fd.alpha:.5g} N·m·s, beta = {fd.beta:.5g} N·m "
                 f"(eq. 10 fitted to the table over that range)")
        else:
            c = present[0]
            summary[name] = {**_summary(fits[(r, c)], tables[(r, c)]), "component": c}
        if gate_warnings.get(r):
            node.attrs["warnings"] = list(gate_warnings[r])
        if isinstance(summary.get(name), dict):
            summary[name]["warnings"] = list(gate_warnings.get(r, []))
        groups[friction_group("emulator", name)] = node

    used = sorted({c for c in comps if c})
    options = {"setup": setup,
               "component": "+".join(used) if used else None,
               "components": {p.name: c for p, c in zip(paths, comps, strict=True) if c},
               "loss": loss, "f_scale": f_scale, "settle": settle, "min_duration": min_duration,
               "omega_min": omega_min, "merge_tol": merge_tol,
               "offset": offset_mode, "accept_poor_fit": bool(accept_poor_fit),
               "channels": str(channels) if channels is not None else None,
               **({"rate": rate} if rate is not None else {})}
    inputs: list[str | os.PathLike] = [p.path or p.name for p in paths] + (
        [channels] if channels is not None else [])
    fragment = make_fragment("friction", groups, inputs, options=options,
                             command="rptcal.fit_friction",
                             hashes=provenance_hashes(paths, hashes))
    result = FrictionResult(summary=summary, fragment=fragment, inputs=files, output=out_path,
                            setup=setup, series=series)
    # Everything is computed: render the figure, then write the fragment and the figure.
    figure_bytes = None
    if plot_path is not None:
        from rptcal.report.figure_file import write_figure

        figure_bytes = write_figure(result.plot(), fmt=plot_fmt, dpi=120)
    write_stage_outputs(out_path, fragment, plot_path, figure_bytes, force=force)
    return result
