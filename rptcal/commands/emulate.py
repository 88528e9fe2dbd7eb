"""``rptcal emulate``: a closed-loop test case offline (SPEC §6; paper §5, Fig. 9, 10).

Reads the bundle (SPEC §5) and the scenario (:mod:`rptcal.runtime.scenario`), builds the emulator
(:class:`rptcal.runtime.emulator.EmulatorParams`), the emulator-rig plant and the hydraulic-setup
reference model (:mod:`rptcal.runtime.plant_params`), runs the loop
(:func:`rptcal.runtime.simulate.simulate`) and writes the run (CSV, Parquet or HDF5 by the suffix
of ``-o``) and optionally a figure (the Fig. 9 and Fig. 10 analogues). Everything is checked and
computed before anything is written, so a failed run leaves no file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from rptcal.commands.outputs import check_outputs
from rptcal.console import info, warn
from rptcal.errors import InputError
from rptcal.io.arrays import writer_modules
from rptcal.io.suffixes import HDF5_SUFFIXES, PARQUET_SUFFIXES
from rptcal.lazy import import_ahead
from rptcal.report.figure_file import write_figure

__all__ = ["emulate", "delivered_torque", "RUN_SUFFIXES"]

#: Suffixes of the run output.
RUN_SUFFIXES = (".csv", *PARQUET_SUFFIXES, *HDF5_SUFFIXES)


def _measured_offsets(bundle, run) -> dict[str, np.ndarray]:
    """What to add to the sensor torque to compare it with τ_r (the eq. 9 torque).

    With τ_fb = the whole drivetrain (DTC reference ``airgap`` or none) τ_r is an air-gap torque,
    which the sensor reads minus the IM friction; with τ_fb = the AF-PMSM (``shaft``) τ_r is the
    sensor torque itself.
    """
    from rptcal.bundle.layout import friction_group
    from rptcal.errors import BundleError

    out = {}
    for i in (1, 2):
        fb = bundle.friction["emulator"].get(i)
        if fb is None:
            raise BundleError(f"{bundle.path}: no group {friction_group('emulator', i)}")
        w = run[f"omega{i}"]
        if fb.eq9 == "drivetrain" and "omega_im" in fb.datasets:
            out[f"runner{i}"] = fb.table("im")(w)
        else:
            out[f"runner{i}"] = np.zeros_like(w)
    return out


def delivered_torque(bundle, run) -> dict[str, np.ndarray]:
    """The torque each drive delivered, in the terms of eq. (9)'s τ_r, per sample (Fig. 10).

    From the run's sensor torques ``tau1``, ``tau2`` when it has them (a run in memory); for a run
    read from a file, the drive's steady response to the logged setpoints, τ̂* + ε(τ̂*, ω), with
    the bundle's measured error map (what the sensor reads once the drive's lag has settled, so
    valid in the constant-speed windows of Fig. 10). Plus the IM friction when τ_r is an air-gap
    torque (see :func:`_measured_offsets`).

    Parameters
    ----------
    bundle : rptcal.bundle.Bundle
        The run's bundle.
    run : rptcal.runtime.run.Run
        The run.

    Returns
    -------
    dict
        ``{"runner1": array, "runner2": array}`` [N·m].
    """
    from rptcal.runtime.plant_params import EmulatorRig

    offsets = _measured_offsets(bundle, run)
    plant = None
    out = {}
    for i in (1, 2):
        if f"tau{i}" in run.data:
            sensor = np.asarray(run[f"tau{i}"], dtype=float)
        else:
            plant = plant or EmulatorRig.from_bundle(bundle)
            tau, w = run[f"tau_set{i}"], run[f"omega{i}"]
            emap, im = plant.error_map[i - 1], plant.friction_im[i - 1]
            if emap is not None:
                sensor = tau + emap.evaluate(tau, w)
            else:
                sensor = tau - (im(w) if im is not None else 0.0)
        out[f"runner{i}"] = sensor + offsets[f"runner{i}"]
    return out


def emulate(bundle: str | os.PathLike, *, scenario: str | os.PathLike,
            output: str | os.PathLike, plot: str | os.PathLike | None = None,
            plant: str | os.PathLike | None = None,
            force: bool = False, progress: bool = True) -> dict:
    """Run a scenario in closed loop against the emulator-rig plant and the hydraulic setup.

    Parameters
    ----------
    bundle : path
        The parameter bundle (SPEC §5), loaded and verified.
    scenario : path
        The scenario TOML (SPEC §6).
    output : path
        The run, ``.csv``, ``.parquet`` or ``.h5`` (one row per sample, SPEC §6's columns).
    plot : path, optional
        A figure (``.png``, ``.pdf``, ``.svg``…): Fig. 9 and Fig. 10 analogues.
    plant : path, optional
        The emulator rig to run against (:mod:`rptcal.runtime.plant_file`: a plant TOML or the
        ``truth.json`` of ``rptcal synth``); without it the plant is built from the bundle, which
        hides every calibration error (the output says so).
    force : bool
        Overwrite existing outputs.
    progress : bool
        Show progress on stderr.

    Returns
    -------
    dict
        ``steady``, ``tracking``, ``inertia``, ``timing`` (see :meth:`rptcal.runtime.run.Run.
        summary`).

    Raises
    ------
    InputError, ConfigError, BundleError, ComputationError, OutputExistsError
        One line naming the file and what is wrong; nothing is written.
    """
    from rptcal.bundle import load
    from rptcal.runtime.emulator import EmulatorParams
    from rptcal.runtime.plant_params import EmulatorRig
    from rptcal.runtime.scenario import load_scenario
    from rptcal.runtime.simulate import finish_loop, prepare_loop, run_loop

    out_path = Path(output)
    if out_path.suffix.lower() not in RUN_SUFFIXES:
        raise InputError(f"{out_path}: unknown run format '{out_path.suffix}' (use .csv, "
                         ".parquet or .h5)")
    inputs = [bundle, scenario] + ([plant] if plant is not None else [])
    out_path, plot_path, plot_fmt = check_outputs(out_path, plot, force, inputs)

    sc = load_scenario(scenario)
    b = load(bundle)
    params = EmulatorParams.from_bundle(b, sc.mode, sc.fallhead)
    if plant is not None:
        from rptcal.runtime.plant_file import load_plant

        rig_plant = load_plant(plant)
        info(f"plant: {plant} (independent of the bundle"
             + (", with its own hydraulic setup as the reference" if rig_plant.hydraulic else "")
             + ")")
    else:
        rig_plant = EmulatorRig.from_bundle(b, drive_lag=sc.plant.drive_lag)
        warn("plant: built from the bundle itself (its J_b, friction and DTC error map), so "
             "calibration errors cancel and are invisible; give --plant for an independent rig")
    info(f"{sc.source}: {sc.mode} mode, fallhead {sc.fallhead:g} m, {sc.duration:g} s at "
         f"dt = {sc.dt * 1e3:g} ms ({sc.n_steps} steps)"
         + (f", release at {sc.release_at:g} s" if sc.release_at is not None else ""))
    from rptcal.integrator import kernel_cache_cold

    if kernel_cache_cold("closed_loop"):
        info("emulate: compiling the emulator kernels (first run after install or update, "
             "30–50 s on two cores; later runs load them from the cache; `rptcal warmup` does this "
             "ahead) …")
        from rptcal.commands.warmup import EMULATE_ENTRIES, compile_entries
        from rptcal.cores import usable_cores

        # all of them now, the closed loop's in a helper process where there are two cores
        compile_entries(EMULATE_ENTRIES, jobs=min(2, usable_cores()))
    setup = prepare_loop(sc, params, rig_plant)
    # the run file's writer (pyarrow: some 0.1 s) and the figure's are imported while the
    # closed loop runs (its kernels release the GIL), not before: the set-up holds it
    import_ahead([*writer_modules(out_path),
                  *(["rptcal.report.emulate_plot"] if plot_path is not None else [])])
    run = finish_loop(setup, run_loop(setup, progress=progress))
    run.meta["bundle"] = str(bundle)

    figure_bytes = None
    if plot_path is not None:
        from rptcal.report.emulate_plot import plot_emulation

        fig = plot_emulation(run, delivered=delivered_torque(b, run),
                             title=f"{sc.mode} mode, fallhead {sc.fallhead:g} m "
                                   f"({Path(sc.source).name})")
        figure_bytes = write_figure(fig, fmt=plot_fmt)

    fidelity = run.fidelity()          # once, for the file and the summary
    run.save(out_path, force=force, extras=True, fidelity=fidelity)
    if figure_bytes is not None:
        write_figure(figure_bytes, plot_path, force=force)

    summary = run.summary(fidelity=fidelity)
    summary["output"] = str(out_path)
    tr, tm = summary["tracking"], summary["timing"]
    info(f"wrote {out_path} ({len(run)} rows)" + (f" and {plot_path}" if plot_path else ""))
    info(f"tracking vs the hydraulic-setup model: ω1 RMS {tr['omega1']['rms']:.3g} rad/s "
         f"(max {tr['omega1']['max']:.3g}), ω2 RMS {tr['omega2']['rms']:.3g} rad/s (max "
         f"{tr['omega2']['max']:.3g}), Q RMS {tr['Q']['rms']:.3g} m³/s")
    trans = summary.get("transient")
    if trans is not None:
        a, z, e = trans["after"], trans["zero_crossings"], trans["end"]
        what = f"after the trip at {trans['trip_at']:g} s" if trans["trip_at"] is not None \
            else "from standstill"
        crossed = ", ".join(f"{n} at {z[n]:.3g} s" for n in ("Q", "omega1", "omega2")
                            if z[n] is not None) or "none"
        info(f"{what}: ω1 RMS {a['omega1']['rms']:.3g} rad/s, ω2 RMS {a['omega2']['rms']:.3g} "
             f"rad/s, Q RMS {100 * a['Q_rms_relative']:.3g} % of the initial flow; through zero: "
             f"{crossed}; end ω1 {e['omega1']:.4g}, ω2 {e['omega2']:.4g} rad/s, "
             f"Q {e['Q']:.4g} m³/s (hydraulic setup {e['omega1_ref_model']:.4g}, "
             f"{e['omega2_ref_model']:.4g} rad/s, {e['Q_ref_model']:.4g} m³/s)")
    if "extrapolated" in run.data:
        share = float(np.mean(np.asarray(run.data["extrapolated"]) != 0))
        if share:
            warn(f"the operating point left every CFD run in {100 * share:.3g} % of the samples "
                 "(the bundle's four-quadrant extension, a warning state: run column "
                 "'extrapolated')")
    if summary["inertia"]:
        for r, v in summary["inertia"].items():
            info(f"{r}: inertia seen in the release {v['J_seen']:.4g} kg·m² vs J_a "
                 f"{v['J_a']:.4g} kg·m² ({100 * v['rel_error']:+.2f} %)")
    fid = summary["fidelity"]
    for s in fid["steps"]:
        info(f"runner{s['runner']} step {s['from']:g} → {s['to']:g} rad/s at {s['t']:g} s: "
             f"overshoot {s['overshoot']:.1f} % (hydraulic setup {s['overshoot_ref_model']:.1f} %), "
             f"settling {s['settling_time']:.3g} s ({s['settling_time_ref_model']:.3g} s)")
    if fid["frequency_response"]:
        fr = fid["frequency_response"]
        for r in ("runner1", "runner2"):
            j = fr[r]["J_app"]
            info(f"{r}: apparent inertia {min(j):.4g}…{max(j):.4g} kg·m² over "
                 f"{fr['frequency'][0]:g}–{fr['frequency'][-1]:g} Hz")
    info(f"{tm['us_per_step']:.3g} µs per step ({tm['realtime_factor']:.3g}× real time, "
         f"{tm['backend']} kernels)")
    fault = run.first_fault()
    if fault is not None:
        from rptcal.runtime.safety import fault_names

        warn(f"the emulator tripped at t = {fault[0]:.4g} s ({', '.join(fault_names(fault[1]))}); "
             "its setpoints ramped to zero from there")
    return summary
