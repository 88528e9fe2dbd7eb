"""``rptcal identify-inertia``: rotational inertia from coast-down logs, eq. (11) (SPEC §4.2).

Reads the friction of the same setup (fragments of ``fit-friction`` or a bundle), analyses every
drivetrain of every coast-down log with :func:`rptcal.inertia.analyse_coastdown` (release ``T0``,
end ``T``, J by eq. 11, J_fit by a fit of the trajectory), and writes an ``inertia`` fragment with
``/inertia/{setup}/runner{1,2}`` (SPEC §5) and optionally the coast-down figure.

Friction used (``--friction``, once or twice):

* hydraulic setup: ``/friction/hydraulic/runnerN`` attrs ``alpha``, ``beta`` (eq. 10);
* emulator setup: the drivetrain table ``/friction/emulator/runnerN`` datasets ``omega``, ``tau``
  when a file holds it, else the sum (:func:`rptcal.friction.drivetrain_friction`) of the machine
  tables ``omega_im``/``tau_im`` and ``omega_pmsm``/``tau_pmsm``, from one file or two (e.g. the
  ``--component im`` and ``--component pmsm`` fragments).

Every coast-down of each log and drivetrain is found and analysed
(:func:`rptcal.inertia.analyse_coastdowns`): a log may hold several, each a fall of the speed
through the end speed. The release is found on ``tau_setN`` if the log has it; else, in the
hydraulic setup, on ``tauN`` (the sensor reads the drive torque, which falls to zero): the end
of the last stretch off the torque's zero level, with the threshold from the noise measured
after the release (and at standstill); else from the speed alone, where the deceleration
becomes the friction-only one. In the emulator setup the sensor sits between the IM and the
AF-PMSM and keeps reading the AF-PMSM's friction and inertia torque after the release, so there
it is never used. ``--t0`` overrides the detection (once for all logs or once per log; it
applies to every drivetrain of the log and to the coast-down whose part of the log holds it —
eq. 11 holds on any part of the free deceleration, so a time after both releases is fine).

Each coast-down passes a fit-quality gate (:func:`rptcal.inertia.coastdown_quality`: the
deceleration right after T0 against the friction-only one, the trajectory fit's RMS against the
speed noise, eq. 11 J against J_fit): a bad one is an error (``accept_poor_fit`` keeps it with a
warning), a marginal one a warning, listed under ``warnings`` in the summary and the fragment.

Second method, independent of the friction model: torque-step acceleration tests
(:func:`rptcal.inertia.torque_step_inertia`, ``J = Δτ/Δ(dω/dt)`` per step). Their logs are given
with ``torque_steps`` (``--torque-steps``), or recognised among the coast-down logs: a drivetrain
whose torque shows at least 3 usable steps, more than the log has coast-downs (each release is
one step), is a torque-step test. The torque is, hydraulic, the sensor ``tauN`` (the drive
torque on the runner drivetrain; else ``tau_setN``), emulator, ``tau_setN``, the command of
the stepping AF-PMSM drive (the sensor sits between the IM and the AF-PMSM and does not carry
the whole drivetrain). With both methods, J stays eq. (11)'s, the steps' J is stored beside it
(``J_steps``, ``J_steps_u``, ``n_steps``), and a difference beyond 2 combined standard
uncertainties is a warning; with torque steps only, J is theirs (``method``).

Emulator coast-downs with ``tau_setN`` and ``tauN``: the torque the IM drive still applies after
the release is estimated from the sensor with the IM friction table and ``J_im`` of the
``--component im`` fragment (:func:`rptcal.inertia.drive_residual`); a drive merely commanded
to 0 N·m leaves its torque error acting, which biases eq. (11). Beyond 3 standard uncertainties
and 0.1 % of J it is a warning giving the residual torque and its effect on J
(``docs/inertia-emulation.md``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rptcal.bundle.layout import (
    friction_pattern,
    friction_setups,
    inertia_group,
    read_friction,
    read_stage_file,
)
from rptcal.commands.outputs import FRICTION_PLOT
from rptcal.commands.results import InertiaResult, check_stage_outputs, write_stage_outputs
from rptcal.console import info, warn
from rptcal.errors import BundleError, ComputationError, InputError
from rptcal.friction import FrictionTable, LinearFriction, drivetrain_friction
from rptcal.inertia import (
    Coastdown,
    analyse_coastdowns,
    coastdown_quality,
    drive_residual,
    find_coastdowns,
    smooth_speed,
    torque_step_inertia,
)
from rptcal.io.channels import load_channel_map
from rptcal.io.fragment import make_fragment
from rptcal.io.hdf5tree import Node
from rptcal.io.sources import Logs, file_paths, log_sources, provenance_hashes
from rptcal.options import DEFAULT_OMEGA_END
from rptcal.options import IdentifyInertia as IdentifyInertiaOptions

__all__ = ["identify_inertia", "load_friction", "DEFAULT_OMEGA_END"]


def _friction_groups(path: Path) -> dict[str, Node]:
    groups, schema = read_stage_file(path, "friction")
    if groups is None:
        raise BundleError(f"{path}: not a friction fragment or a bundle (schema {schema!r})")
    return groups


def load_friction(paths: Sequence[str | os.PathLike], setup: str,
                  uncertainty: dict[int, Any] | None = None) -> dict[int, Any]:
    """The friction model per drivetrain of ``setup`` from friction fragments or bundles.

    Parameters
    ----------
    paths : sequence of path
        One or two files (see the module notes).
    setup : {"hydraulic", "emulator"}
        The setup whose friction is wanted.
    uncertainty : dict or None
        Filled, when given, with runner → ``u(omega)``, the standard uncertainty of the friction
        torque [N·m]: hydraulic ``sqrt((ω·alpha_std)² + beta_std²)`` from the fragment's
        standard errors (when stored); emulator tables the stored ``tau_u`` of each machine
        (added for both machines when stored).

    Returns
    -------
    dict of int to callable
        Runner → :class:`~rptcal.friction.LinearFriction` (hydraulic) or
        :class:`~rptcal.friction.FrictionTable` (emulator drivetrain).

    Raises
    ------
    BundleError
        A file is neither a friction fragment nor a bundle, holds no friction of ``setup``
        (e.g. friction of the other setup), misses a value, or gives the same table twice.
    """
    parts: dict[int, dict[str, tuple[Path, tuple[np.ndarray, np.ndarray]]]] = {}
    linear: dict[int, tuple[Path, LinearFriction]] = {}
    u_parts: dict[int, dict[str, float]] = {}
    for raw in paths:
        path = Path(raw)
        groups = _friction_groups(path)
        mine = read_friction(groups, setup, source=str(path), strict=True)
        if not mine:
            other = friction_setups(groups)
            held = f"it holds {' and '.join(other)} friction" if other else "it holds no friction"
            raise BundleError(f"{path}: no {setup} friction ({friction_pattern(setup)}; {held})")
        for r, group in mine.items():
            key, node = group.path, group.node
            if setup == "hydraulic":
                missing = [a for a in ("alpha", "beta") if a not in node.attrs]
                if missing:
                    raise BundleError(f"{path}: {key}: no attribute '{missing[0]}'")
                if r in linear:
                    raise BundleError(f"{path}: {key} is also in {linear[r][0]}; give it once")
                linear[r] = (path, LinearFriction(float(node.attrs["alpha"]),
                                                  float(node.attrs["beta"])))
                if uncertainty is not None and "alpha_std" in node.attrs \
                        and "beta_std" in node.attrs:
                    ua, ub = float(node.attrs["alpha_std"]), float(node.attrs["beta_std"])
                    if math.isfinite(ua) and math.isfinite(ub):
                        uncertainty[r] = (lambda w, ua=ua, ub=ub:
                                          np.hypot(ua * np.asarray(w, dtype=float), ub))
                continue
            for k in ("tau_u_im", "tau_u_pmsm", "tau_u"):
                if k in node.attrs and math.isfinite(float(node.attrs[k])):
                    u_parts.setdefault(r, {})[k] = float(node.attrs[k])
            found = False
            for what, component in (("drivetrain", ""), ("im", "im"), ("pmsm", "pmsm")):
                if group.has_table(component):
                    have = parts.setdefault(r, {})
                    if what in have:
                        raise BundleError(f"{path}: {key}: the {what} friction table is also in "
                                          f"{have[what][0]}; give it once")
                    w, t = group.table_arrays(component)
                    have[what] = (path, (np.asarray(w, dtype=float), np.asarray(t, dtype=float)))
                    found = True
            if not found:
                raise BundleError(f"{path}: {key}: no friction table (datasets omega/tau, "
                                  "omega_im/tau_im or omega_pmsm/tau_pmsm)")
    if setup == "hydraulic":
        return {r: m for r, (_, m) in linear.items()}
    if uncertainty is not None:
        for r, got in u_parts.items():
            u = got["tau_u"] if "tau_u" in got else float(np.hypot(got.get("tau_u_im", 0.0),
                                                                   got.get("tau_u_pmsm", 0.0)))
            uncertainty[r] = lambda w, u=u: np.full(np.shape(w), u)
    models: dict[int, Any] = {}
    for r, have in parts.items():
        try:
            if "drivetrain" in have:
                models[r] = FrictionTable(*have["drivetrain"][1])
            elif "im" in have and "pmsm" in have:
                models[r] = drivetrain_friction(*have["im"][1], *have["pmsm"][1], fit=False).table
            else:
                given = "im" if "im" in have else "pmsm"
                lacking = "pmsm" if given == "im" else "im"
                raise BundleError(f"{have[given][0]}: runner{r}: only the {given} friction; the "
                                  f"emulator drivetrain also needs the {lacking} friction (give "
                                  f"its fragment with a second --friction)")
        except InputError as exc:
            raise BundleError(f"runner{r}: invalid friction table: {exc}") from None
    return models


_TRACE_POINTS = 600


def _pad(rows: list[np.ndarray]) -> np.ndarray:
    """Decimate 1-D arrays to at most ``_TRACE_POINTS`` points (keeping the last) and stack them
    into one NaN-padded 2-D array (n_tests × n)."""
    rows = [np.asarray(r, dtype=float) for r in rows]
    rows = [r if r.size <= _TRACE_POINTS else
            r[np.unique(np.linspace(0, r.size - 1, _TRACE_POINTS).round().astype(int))]
            for r in rows]
    n = max(len(r) for r in rows)
    out = np.full((len(rows), n), np.nan)
    for i, row in enumerate(rows):
        out[i, : len(row)] = row
    return out


def _trace_datasets(tests: list[Coastdown]) -> dict[str, np.ndarray]:
    """Decimated measured and model trajectories per test, so a report can redraw the fits.

    Each is (n_tests × n_points), NaN-padded: ``trace_t``, ``trace_omega`` (measured, decimated)
    [s], [rad/s]; ``model_t``, ``model_omega`` (eq. 11 J), ``model_omega_fit`` (J_fit) [s], [rad/s].
    """
    return {"trace_t": _pad([cd.t_plot for cd in tests]),
            "trace_omega": _pad([cd.omega_plot for cd in tests]),
            "model_t": _pad([cd.t_model for cd in tests]),
            "model_omega": _pad([cd.omega_model for cd in tests]),
            "model_omega_fit": _pad([cd.omega_model_fit for cd in tests])}


def _release_channels(setup: str, r: int) -> tuple[str, ...]:
    """Channels that show the release, best first (module notes)."""
    if setup == "emulator":
        return (f"tau_set{r}",)
    return (f"tau_set{r}", f"tau{r}")


#: Coverage factor of the cross-check of eq. (11) against the torque steps [-].
CROSS_CHECK_K = 2.0
#: Least usable torque steps that make a log a torque-step test [-].
MIN_TEST_STEPS = 3


def _step_channel(setup: str, r: int, log) -> str | None:
    """The torque of a torque-step test (module notes), or None if the log has none."""
    order = (f"tau_set{r}",) if setup == "emulator" else (f"tau{r}", f"tau_set{r}")
    return next((c for c in order if c in log), None)


def _im_side(paths: Sequence[Path]) -> dict[int, tuple[Any, float, float, float]]:
    """Runner → (IM friction table, J_im, u(J_im), u of the table) from emulator friction files
    that hold the IM table and ``J_im`` (``fit-friction --component im``)."""
    out: dict[int, tuple[Any, float, float, float]] = {}
    for path in paths:
        for r, group in read_friction(_friction_groups(path), "emulator").items():
            node = group.node
            if not (group.has_table("im") and "J_im" in node.attrs):
                continue
            J = float(node.attrs["J_im"])
            if not (math.isfinite(J) and J > 0.0):
                continue
            try:
                table = FrictionTable(*(np.asarray(a, dtype=float)
                                        for a in group.table_arrays("im")))
            except InputError:
                continue
            uj = float(node.attrs.get("J_im_std", 0.0))
            ut = float(node.attrs.get("tau_u_im", 0.0))
            out[r] = (table, J, uj if math.isfinite(uj) else 0.0, ut if math.isfinite(ut) else 0.0)
    return out


def _t0_per_log(t0, n: int) -> list[float | None]:
    if t0 is None:
        return [None] * n
    vals = [float(t0)] if isinstance(t0, (int, float)) else [float(v) for v in t0]
    if not vals:
        return [None] * n
    if len(vals) == 1:
        return vals * n
    if len(vals) == n:
        return vals
    raise InputError(f"--t0 given {len(vals)} times for {n} logs: give it once for all logs, or "
                     "once per log in the order of the logs")


def identify_inertia(logs: Logs, *,
                     friction: str | os.PathLike | Sequence[str | os.PathLike], setup: str,
                     output: str | os.PathLike | None = None, omega_end: float | None = None,
                     t0: float | Sequence[float] | None = None,
                     plot: str | os.PathLike | None = None,
                     channels: str | os.PathLike | None = None, force: bool = False,
                     rate: float | None = None, accept_poor_fit: bool = False,
                     torque_steps: Logs = ()) -> InertiaResult:
    """Identify the inertia of each drivetrain from coast-down logs and write an ``inertia`` fragment.

    Parameters
    ----------
    logs : path, DataFrame or sequence of them
        Coast-down logs (SPEC §3.3), one test each, one or both drivetrains; torque-step logs
        among them are recognised (module notes). Files, or DataFrames with the columns
        :func:`rptcal.read_log` gives (canonical names, SI), named ``<DataFrame k>`` in messages
        and the provenance (:mod:`rptcal.io.sources`).
    friction : path or sequence of path
        Friction fragment(s) or a bundle with the friction of ``setup`` (module notes); may be
        empty when there are only torque-step logs.
    setup : {"hydraulic", "emulator"}
        Test setup of the logs.
    output : path or None
        The fragment to write; None: nothing is written (the result's :meth:`~rptcal.commands.
        results.StageResult.save` writes it later).
    omega_end : float or None
        End speed ``ω(T)``: default 0 (standstill) for hydraulic, 35 rad/s for emulator [rad/s].
    t0 : float, sequence of float or None
        Start of the free deceleration instead of the detected release: once for all logs or
        once per log [s].
    plot : path or None
        Also write the coast-down figure (format from the suffix).
    channels : path or None
        Channel map (TOML) of the logger's channel names.
    force : bool
        Overwrite existing outputs.
    rate : float or None
        MDF logs: resample the channels onto a uniform raster of this rate [Hz] instead of the
        fastest channel's time stamps (:func:`rptcal.io.logs.read_log`).
    accept_poor_fit : bool
        Keep a coast-down whose fit is bad (:func:`rptcal.inertia.coastdown_quality`) with a
        warning instead of failing.
    torque_steps : path, DataFrame or sequence of them
        Torque-step acceleration test logs (module notes).

    Returns
    -------
    InertiaResult
        A mapping ``{runnerN: {J, J_std, J_u, n_tests, T0, T, J_fit, J_tests, J_fit_tests, release_by,
        release, method, J_steps, J_steps_u, n_steps, drive_residual, warnings}}`` (SPEC §4;
        ``T0``, ``T``, ``release*``, ``drive_residual`` and the ``*_tests`` are lists, one entry
        per coast-down: a log may hold several). ``J_u`` is the standard uncertainty of ``J``
        [kg·m²]; ``warnings`` the marginal fits, the cross-check and the drive residuals.
        Also ``.to_frame()``, ``.plot()``, ``.save(path)`` (:mod:`rptcal.commands.results`).

    Raises
    ------
    InputError
        Bad options, unreadable logs, a log without a speed channel, time not increasing.
    BundleError
        Friction missing, of the wrong setup, or incomplete.
    ComputationError
        A coast-down without a release, that never reaches the end speed, or whose fit is bad
        (without ``accept_poor_fit``).
    OutputExistsError
        An output exists and ``force`` is false.
    """
    w_end = IdentifyInertiaOptions(setup=setup, omega_end=omega_end, t0=t0,
                                   accept_poor_fit=accept_poor_fit, channels=channels,
                                   rate=rate).end_speed    # checks the options
    paths, step_paths = log_sources(logs, torque_steps)
    if not paths and not step_paths:
        raise InputError("no log given")
    fpaths = [Path(friction)] if isinstance(friction, (str, os.PathLike)) else \
        [Path(f) for f in friction]
    t0s = _t0_per_log(t0, len(paths))
    files = [*file_paths(paths), *file_paths(step_paths), *fpaths,
             *([channels] if channels is not None else [])]
    out_path, plot_path, plot_fmt = check_stage_outputs(output, plot, force, files,
                                                        figure=FRICTION_PLOT)
    f_unc: dict[int, Any] = {}
    models = load_friction(fpaths, setup, uncertainty=f_unc) if fpaths else {}
    im_side = _im_side(fpaths) if setup == "emulator" and fpaths else {}
    cmap = load_channel_map(channels) if channels is not None else None
    fsrc = ", ".join(str(f) for f in fpaths)

    results: dict[int, list[tuple[Any, Coastdown]]] = {}
    steps: dict[int, list[tuple[Any, Any]]] = {}
    residuals: dict[int, list[float]] = {}
    warnings: dict[int, list[str]] = {}

    def step_test(path, log, r: int, required: bool):
        channel = _step_channel(setup, r, log)
        if channel is None:
            if not required:
                return None
            need = f"tau_set{r}" if setup == "emulator" else f"tau{r} or tau_set{r}"
            raise InputError(f"{path}: runner{r}: no channel {need} for the torque steps (the "
                             + ("emulator setup needs the stepping drive's command; the sensor "
                                "sits between the IM and the AF-PMSM)" if setup == "emulator"
                                else "drive torque)"))
        st = torque_step_inertia(log.t, log[f"omega{r}"], log[channel])
        if not required:
            ws = smooth_speed(log.t, log[f"omega{r}"])
            n_cd = len(find_coastdowns(log.t, ws, w_end))
            if st.n_steps < MIN_TEST_STEPS or st.n_steps <= n_cd:
                return None
        if st.n_steps == 0:
            raise ComputationError(f"{path}: runner{r}: no usable torque step in {channel} "
                                   "(steps need 0.45 s of steady torque and free speed on each "
                                   "side, no gap)")
        info(f"{path}: runner{r}: {st.n_steps} torque steps in {channel}: J = {st.J:.5g} ± "
             f"{st.J_u:.2g} kg·m² (J = Δτ/Δ(dω/dt), independent of the friction model)")
        steps.setdefault(r, []).append((path, st))
        return st

    def read_with_runners(path):
        """The log and its drivetrains that have a speed (a log without any is an error)."""
        log = path.read(channels=cmap, rate=rate)
        for note in log.notes:
            info(f"{path}: {note}")
        runners = [r for r in log.runners() if f"omega{r}" in log]
        if not runners:
            log.require(*(f"omega{r}" for r in log.runners() or [1]))
        return log, runners

    for path in step_paths:
        log, runners = read_with_runners(path)
        for r in runners:
            step_test(path, log, r, required=True)

    for path, t0_log in zip(paths, t0s, strict=True):
        log, runners = read_with_runners(path)
        for r in runners:
            if step_test(path, log, r, required=False) is not None:
                continue
            if not fpaths:
                raise InputError(f"{path}: runner{r}: a coast-down needs the friction of the "
                                 "same setup: give --friction")
            if r not in models:
                raise BundleError(f"{fsrc}: no {setup} friction for runner{r} "
                                  f"(needed by {path})")
            channel = next((c for c in _release_channels(setup, r) if c in log), None)
            try:
                found = analyse_coastdowns(log.t, log[f"omega{r}"], models[r],
                                           torque=log[channel] if channel else None,
                                           omega_end=w_end, t0=t0_log,
                                           friction_u=f_unc.get(r),
                                           channel=channel or "the torque")
            except (ComputationError, InputError) as exc:
                raise type(exc)(f"{path}: runner{r}: {exc}") from None
            for k, cd in enumerate(found, start=1):
                where = f"{path}: runner{r}" + (f" coast-down {k}" if len(found) > 1 else "")
                info(f"{where}: T0 = {cd.T0:.4f} s ({cd.release_how}), T = {cd.T:.4f} s, "
                     f"ω {cd.omega_T0:.4g} → {cd.omega_T:.4g} rad/s; J = {cd.J:.5g} ± "
                     f"{cd.J_u:.2g} kg·m² (eq. 11), J_fit = {cd.J_fit:.5g} kg·m² (rms "
                     f"{cd.fit_rmse:.3g} rad/s, {cd.rmse_ratio:.2f} × the speed noise)")
                level, reasons = coastdown_quality(cd)
                if level == "bad" and not accept_poor_fit:
                    raise ComputationError(f"{where}: poor coast-down fit: {'; '.join(reasons)}"
                                           " (check the release and the friction model; "
                                           "--accept-poor-fit keeps it)")
                if level != "good":
                    text = f"{where}: {level} coast-down fit: {'; '.join(reasons)}"
                    warn(text)
                    warnings.setdefault(r, []).append(text)
                results.setdefault(r, []).append((path, cd))
                residuals.setdefault(r, []).append(float("nan"))
                if setup == "emulator" and r in im_side and f"tau{r}" in log \
                        and f"tau_set{r}" in log:
                    table, J_im, u_J, u_tab = im_side[r]
                    res = drive_residual(log.t, log[f"omega{r}"], log[f"tau{r}"], cd.T0, cd.T,
                                         table, J_im, u_J_im=u_J, u_friction_im=u_tab)
                    residuals[r][-1] = res.torque
                    if abs(res.torque) > 3.0 * res.u and abs(res.J_effect) > 1e-3 * cd.J:
                        text = (f"{where}: the drive still applies {res.torque:+.3g} ± "
                                f"{res.u:.2g} N·m after the release (sensor tau{r} + IM "
                                f"friction + J_im·dω/dt): commanded to 0 N·m rather than "
                                f"switched off? It makes eq. (11) J {res.J_effect:+.3g} kg·m² "
                                f"({100 * res.J_effect / cd.J:+.2g} %) too "
                                f"{'high' if res.J_effect > 0 else 'low'}; switch the drive "
                                "off for the coast-down (docs/inertia-emulation.md)")
                        warn(text)
                        warnings.setdefault(r, []).append(text)

    groups: dict[str, Node] = {}
    summary: dict[str, Any] = {}
    coastdowns: list[tuple[str, Coastdown]] = []
    for r in sorted(set(results) | set(steps)):
        tests = results.get(r, [])
        found = steps.get(r, [])
        st_J = np.concatenate([st.J_steps for _, st in found]) if found else np.empty(0)
        st_t = np.concatenate([st.t_steps for _, st in found]) if found else np.empty(0)
        n_st = int(st_J.size)
        J_st = float(st_J.mean()) if n_st else float("nan")
        J_st_u = float(st_J.std(ddof=1) / math.sqrt(n_st)) if n_st > 1 else float("nan")
        step_attrs = ({"J_steps": J_st, "J_steps_u": J_st_u, "n_steps": n_st} if n_st else {})
        step_sets = ({"J_step_tests": st_J, "t_steps": st_t} if n_st else {})
        step_summary = {"J_steps": J_st, "J_steps_u": J_st_u, "n_steps": n_st,
                        "step_logs": [str(p) for p, _ in found]}
        if not tests:   # torque steps only
            attrs = {"J": J_st, "J_u": J_st_u, "n_tests": len(found), "method": "torque_steps",
                     **step_attrs}
            if warnings.get(r):
                attrs["warnings"] = list(warnings[r])
            groups[inertia_group(setup, r)] = Node(attrs=attrs, datasets=step_sets)
            summary[f"runner{r}"] = {"J": J_st, "J_u": J_st_u, "n_tests": len(found),
                                     "method": "torque_steps", **step_summary,
                                     "warnings": list(warnings.get(r, []))}
            info(f"runner{r}: J = {J_st:.5g} ± {J_st_u:.2g} kg·m² from {n_st} torque steps")
            continue
        J = np.array([cd.J for _, cd in tests])
        Jf = np.array([cd.J_fit for _, cd in tests])
        T0 = np.array([cd.T0 for _, cd in tests])
        T = np.array([cd.T for _, cd in tests])
        n = len(tests)
        J_mean = float(J.mean())
        J_std = float(J.std(ddof=1)) if n > 1 else float("nan")
        J_fit = float(Jf.mean())
        Ju = np.array([cd.J_u for _, cd in tests])
        # standard uncertainty of the mean: the test-to-test spread (standard error) and the
        # per-test uncertainty, whose friction part is common to all tests (does not average)
        J_u = float(np.hypot(J_std / math.sqrt(n) if n > 1 else 0.0, float(np.mean(Ju))))
        if n_st:
            # the cross-check of the two methods (eq. 11 needs the friction model, the steps not)
            comb = float(np.hypot(J_u, J_st_u if math.isfinite(J_st_u) else 0.0))
            diff = J_mean - J_st
            if abs(diff) > CROSS_CHECK_K * comb:
                text = (f"runner{r}: eq. (11) J = {J_mean:.5g} ± {J_u:.2g} kg·m² and the torque "
                        f"steps' J = {J_st:.5g} ± {J_st_u:.2g} kg·m² differ by "
                        f"{100 * diff / J_st:+.2f} %, more than {CROSS_CHECK_K:g} combined "
                        f"standard uncertainties ({comb:.2g} kg·m²): check the friction model "
                        "and the release (the steps do not depend on them)")
                warn(text)
                warnings.setdefault(r, []).append(text)
            else:
                info(f"runner{r}: eq. (11) and the torque steps agree: {J_mean:.5g} vs "
                     f"{J_st:.5g} kg·m² ({100 * (diff / J_st):+.2f} %, within "
                     f"{CROSS_CHECK_K:g} × {comb:.2g} kg·m²)")
        res = np.array(residuals.get(r, [float("nan")] * n), dtype=float)
        attrs = {"J": J_mean, "J_std": J_std, "J_u": J_u, "n_tests": n, "J_fit": J_fit,
                 "J_fit_u": float(np.hypot(Jf.std(ddof=1) / math.sqrt(n) if n > 1 else 0.0,
                                           np.mean([cd.J_fit_std for _, cd in tests]))),
                 "omega_end": w_end, "method": "eq11", **step_attrs}
        if warnings.get(r):
            attrs["warnings"] = list(warnings[r])
        groups[inertia_group(setup, r)] = Node(
            attrs=attrs,
            datasets={"J_tests": J, "J_fit_tests": Jf, "J_u_tests": Ju, "T0": T0, "T": T,
                      "omega_T0": np.array([cd.omega_T0 for _, cd in tests]),
                      "omega_T": np.array([cd.omega_T for _, cd in tests]),
                      "release_by": np.array([cd.release_by for _, cd in tests], dtype=object),
                      "release": np.array([cd.release_how for _, cd in tests], dtype=object),
                      "fit_rmse_ratio": np.array([cd.rmse_ratio for _, cd in tests]),
                      **({"drive_residual": res} if np.isfinite(res).any() else {}),
                      **step_sets,
                      **_trace_datasets([cd for _, cd in tests])})
        summary[f"runner{r}"] = {"J": J_mean, "J_std": J_std, "J_u": J_u, "n_tests": n,
                                 "T0": T0.tolist(), "T": T.tolist(), "J_fit": J_fit,
                                 "J_tests": J.tolist(), "J_fit_tests": Jf.tolist(),
                                 "release_by": [cd.release_by for _, cd in tests],
                                 "release": [cd.release_how for _, cd in tests],
                                 "method": "eq11",
                                 "drive_residual": [None if not math.isfinite(v) else v
                                                    for v in res.tolist()],
                                 **(step_summary if n_st else {}),
                                 "warnings": list(warnings.get(r, []))}
        spread = f" (sample std {J_std:.2g})" if n > 1 else " (one test: no spread)"
        info(f"runner{r}: J = {J_mean:.5g} ± {J_u:.2g} kg·m²{spread} over {n} test(s); "
             f"J_fit = {J_fit:.5g} kg·m²")
        coastdowns.extend((f"{path.label} runner{r}", cd) for path, cd in tests)

    options = {"setup": setup, "omega_end": w_end,
               "t0": [v for v in t0s] if t0 is not None else None,
               "friction": [str(f) for f in fpaths],
               "channels": str(channels) if channels is not None else None,
               "accept_poor_fit": bool(accept_poor_fit),
               "torque_steps": [str(p) for p in step_paths],
               **({"rate": rate} if rate is not None else {})}
    inputs: list[str | os.PathLike] = [*(p.path or p.name for p in [*paths, *step_paths]),
                                       *fpaths] + ([channels] if channels else [])
    fragment = make_fragment("inertia", groups, inputs, options=options,
                             command="rptcal.identify_inertia",
                             hashes=provenance_hashes([*paths, *step_paths]))
    result = InertiaResult(summary=summary, fragment=fragment, inputs=files, output=out_path,
                           setup=setup, coastdowns=coastdowns)
    figure_bytes = None
    if plot_path is not None and coastdowns:
        from rptcal.report.figure_file import write_figure

        figure_bytes = write_figure(result.plot(), fmt=plot_fmt, dpi=120)
    write_stage_outputs(out_path, fragment, plot_path, figure_bytes, force=force)
    return result
