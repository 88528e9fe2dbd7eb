"""The stage commands: ``build-tables``, ``fit-friction``, ``identify-inertia``, ``calibrate-dtc``,
``emulate``.

Each command's options come from its dataclass in :mod:`rptcal.options.stages`
(:func:`rptcal.cli.builder.stage_command`); the functions here declare the inputs and outputs,
create the dataclass (which checks the options) and call the stage function of
:mod:`rptcal.commands` with its fields.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from rptcal.cli.builder import stage_command
from rptcal.cli.core import argument, option, output_option, plot_option
from rptcal.options import stages as o
from rptcal.options.spec import values as fields

#: ``-o`` of the calibration stages.
_Fragment = output_option("Fragment to write (.h5).")


@stage_command("build-tables", o.BuildTables,
               ("cfd", "rig", "output", "zeta_tol", "zeta_step", "channels", "strict",
                "four_quadrant", "plot", "json_out", "force"), help=(

    "Build the C_h and eta lookup tables and the stability limits, per mode and runner, from "
    "steady CFD runs (docs/formats.md; paper eq. 1-3, Fig. 4). Each file has a 'mode' column "
    "and "
    "either omega1, omega2, Q, h1, h2, tau1, tau2 (derived with the rig's R, A, rho, g) or "
    "lambda1, lambda2, zeta, Ch1, Ch2, eta1, eta2; runs with converged = false are excluded. Runs "
    "are grouped into zeta lines within --zeta-tol; a scattered set is resampled onto zeta lines "
    "by Delaunay interpolation. Runs outside the stability region (signed columns, or "
    "region = 'four_quadrant'; docs/four-quadrant.md) give four-quadrant tables WH, WB over the "
    "flow and speed-ratio angles, extended where no run lies (a warning names the zones). "
    "Writes an HDF5 fragment of kind 'tables'. "
    "Example: rptcal build-tables datasets/cfd_runs.parquet --rig datasets/rig.toml "
    "-o build/tables.h5 --plot build/tables.png"))
def _build_tables(
    values: dict[str, Any],
    cfd: argument("CFD result files (CSV, Parquet, HDF5, .mat).", "CFD", list[Path]),
    rig: option("--rig", help="Rig file (TOML; keys and units: docs/variables.md)."),
    output: _Fragment,
    plot: plot_option("the Fig. 4 analogue") = None,
    force: bool = False,
) -> tuple:
    from rptcal.commands.build_tables import build_tables  # lazy import keeps --help fast

    return build_tables(cfd, rig=rig, output=output, plot=plot, force=force,
                        **fields(o.BuildTables(**values))), (output, plot)


def _friction_keys(summary: dict) -> dict:
    """Add the bundle's names ``omega``, ``tau`` beside ``lut_omega``, ``lut_tau`` per runner.

    The old keys stay for one release (deprecated; the bundle has always called them
    ``omega`` and ``tau``).
    """
    out = {}
    for k, v in summary.items():
        if isinstance(v, dict) and "lut_omega" in v:
            v = dict(v)
            v.setdefault("omega", v["lut_omega"])
            v.setdefault("tau", v.get("lut_tau"))
        out[k] = v
    return out


@stage_command("fit-friction", o.FitFriction,
               ("logs", "setup", "output", "component", "robust", "f_scale", "settle",
                "min_duration", "omega_min", "channels", "plot", "offset", "offset_from",
                "accept_poor_fit", "rate", "json_out", "force"), help=(

    "Identify drivetrain friction from friction-step logs (logs: docs/formats.md; paper eq. 10, Table 2, "
    "Fig. 6). Each log holds, per drivetrain N, omegaN and tauN: a staircase of held speeds "
    "(either or both directions) with the friction torque on each plateau. The command keeps the "
    "steady part of every plateau (against encoder quantisation, torque outliers, gaps and the "
    "inertia spikes between plateaus, and says what it dropped), takes the mean speed and torque "
    "of each, and fits alpha, beta of eq. 10 by least squares with standard errors (--robust for "
    "a robust loss). Emulator setup: each log characterises one machine, im or pmsm (--component "
    "once for all logs, once per log in order, or omitted when the file names contain im or "
    "pmsm); each machine gets a friction table (the plateau means) and, when both are given, "
    "the drivetrain table is their sum. Writes an HDF5 fragment of kind 'friction'. "
    "Example: rptcal fit-friction datasets/friction_hydraulic.parquet --setup hydraulic "
    "-o build/friction_hydraulic.h5 --plot build/friction_hydraulic.png"))
def _fit_friction(
    values: dict[str, Any],
    logs: argument("Friction-step logs (CSV, Parquet, HDF5, .mat, MDF .mf4).", "LOG", list[Path]),
    output: _Fragment,
    plot: plot_option("the Fig. 6 analogue") = None,
    force: bool = False,
) -> tuple:
    from rptcal.commands.fit_friction import fit_friction  # lazy import keeps --help fast

    summary = fit_friction(logs, output=output, plot=plot, force=force,
                           **fields(o.FitFriction(**values)))
    return _friction_keys(summary), (output, plot)


@stage_command("identify-inertia", o.IdentifyInertia,
               ("setup", "output", "logs", "friction", "torque_steps", "omega_end", "t0",
                "channels", "plot", "accept_poor_fit", "rate", "json_out", "force"),
               help=(

    "Identify the rotational inertia of each drivetrain from coast-down logs by eq. 11 (logs: "
    "docs/formats.md; paper 4.1, Table 2). Each log holds one coast-down per drivetrain N (omegaN; tau_setN "
    "or tauN to find the release): held at speed, the drive released at T0, free deceleration "
    "to standstill (hydraulic) or past --omega-end (emulator, default 35 rad/s). J = integral "
    "of the friction torque from T0 to T / (omega(T0) - omega(T)), with the friction of the same "
    "setup from --friction (fit-friction fragments or a bundle; for the emulator the drivetrain "
    "table, or the im and pmsm fragments, whose tables are summed). A least-squares fit of the "
    "simulated deceleration gives J_fit as a cross-check. Every coast-down of a log is found "
    "(the release on the torque's zero level, or where the deceleration becomes the "
    "friction-only one) and passes a fit-quality gate: a bad fit is an error (--accept-poor-fit "
    "keeps it), a marginal one a warning. Torque-step tests (--torque-steps, or a LOG recognised "
    "by its torque steps) give a second J = dtau / d(domega/dt), independent of the friction "
    "model; it is cross-checked with eq. 11 (a warning beyond 2 combined standard "
    "uncertainties). In the emulator setup a drive merely commanded to 0 N·m during a "
    "coast-down (tau_setN and tauN, with the im friction's J_im) is detected and reported. Writes "
    "an HDF5 fragment of kind 'inertia'. "
    "Example: rptcal identify-inertia datasets/coastdown_hydraulic_1.parquet "
    "datasets/coastdown_hydraulic_2.parquet --friction build/friction_hydraulic.h5 "
    "--setup hydraulic -o build/inertia_hydraulic.h5"))
def _identify_inertia(
    values: dict[str, Any],
    output: _Fragment,
    logs: argument(
        "Coast-down logs (CSV, Parquet, HDF5, .mat, MDF .mf4), one test each; a log with "
        "torque steps (at least 3, more than its coast-downs) is taken as a torque-step test.",
        "LOG", list[Path] | None) = None,
    friction: option(
        "--friction", help="Friction of the same setup: a friction fragment or a bundle; give it "
        "twice for the emulator im and pmsm fragments (needed with coast-down logs).",
        kind=list[Path] | None) = None,
    torque_steps: option(
        "--torque-steps", help="Torque-step acceleration test logs (tauN or tau_setN: hydraulic; "
        "tau_setN, the stepping drive's command: emulator); repeatable.",
        kind=list[Path] | None) = None,
    plot: plot_option("the coast-down figure") = None,
    force: bool = False,
) -> tuple:
    from rptcal.commands.identify_inertia import identify_inertia  # lazy import keeps --help fast

    if not friction and not torque_steps:   # coast-downs need the friction: a usage error
        typer.echo("error: missing option '--friction' (the friction of the setup, for the "
                   "coast-downs; torque-step logs alone: --torque-steps)", err=True)
        raise typer.Exit(2)
    return identify_inertia(logs or [], friction=friction or [], output=output, plot=plot,
                            force=force, torque_steps=torque_steps or [],
                            **fields(o.IdentifyInertia(**values))), (output, plot)


@stage_command("calibrate-dtc", o.CalibrateDtc,
               ("logs", "output", "reference", "friction", "settle", "channels", "plot", "rate",
                "json_out", "force"), help=(

    "Calibrate the drives' direct torque control from DTC-map logs (logs: docs/formats.md; paper 4.2, "
    "Fig. 8, 10). Each log holds, per drivetrain N, omegaN, tauN and tau_setN: held speeds with a "
    "staircase of setpoints at each. The command finds the steady segments (dropping --settle s "
    "after each step, speed changes, missing values and outliers, and says what it dropped), "
    "forms the error map eps = tau - tau_set on the grid of speeds and setpoints, inverts it per "
    "speed into a table (desired torque, omega) -> setpoint with linear inter- and extrapolation, "
    "and validates it by leaving one setpoint out. --reference shaft: the desired torque is the "
    "sensor torque; airgap: sensor torque + IM friction (needs --friction, a friction fragment "
    "of the emulator IM or a bundle). Writes an HDF5 fragment of kind 'dtc'. "
    "\n\nExample: rptcal calibrate-dtc datasets/dtc_map.parquet -o build/dtc.h5 --plot build/dtc.png"))
def _calibrate_dtc(
    values: dict[str, Any],
    logs: argument("DTC-map logs (CSV, Parquet, HDF5, .mat, MDF .mf4).", "LOG", list[Path]),
    output: _Fragment,
    friction: option(
        "--friction", help="IM friction of the emulator setup: a friction fragment or a bundle; "
        "needed for --reference airgap. Repeatable as in identify-inertia (e.g. the im and pmsm "
        "fragments, or one IM fragment per drivetrain): the IM tables of the files are merged; "
        "a drivetrain in two files is an error.", kind=list[Path] | None) = None,
    plot: plot_option("the Fig. 8 and Fig. 10 analogues") = None,
    force: bool = False,
) -> tuple:
    from rptcal.commands.calibrate_dtc import calibrate_dtc  # lazy import keeps --help fast

    return calibrate_dtc(logs, output=output, friction=friction or None, plot=plot,
                         force=force, **fields(o.CalibrateDtc(**values))), (output, plot)


@stage_command("emulate", o.Emulate,
               ("bundle", "scenario", "output", "plot", "plant", "json_out", "force"),
               help=(

    "Run a closed-loop test case offline (docs/formats.md, docs/inertia-emulation.md; paper "
    "Fig. 9, 10): the emulator runtime of the "
    "bundle (QSS RPT model and conduit, eq. 1-6; eq. 9 with J_a, tau_fa and J_b, tau_fb; the DTC "
    "calibration; the drive limits and the safety layer) drives a model of the emulator rig "
    "(with --plant an independent one: a plant file or the truth.json of rptcal synth, with the "
    "rig's true inertia split, friction, drive response and lag, encoder and torque sensors; "
    "without it the bundle's own J_b, tau_fb and DTC error, which hides calibration errors), "
    "AF-PMSMs in PI speed control with clamping anti-windup, and beside it the same speed "
    "references and controllers run on a model of the hydraulic setup (J_a, tau_fa, tau_h "
    "directly) as the reference. The scenario TOML gives mode, fallhead, duration, dt, the "
    "[[profile]] of speed references (step or ramp), [pmsm1]/[pmsm2] PI gains and torque limits, "
    "release_at (coast-down) and [plant] options. Writes one row per step (CSV, Parquet or HDF5 "
    "by the suffix of -o). --json: steady values per constant-speed segment, tracking errors "
    "against the hydraulic-setup model, the inertia seen in the coast-down (eq. 11), fidelity "
    "(per speed step overshoot, settling time and damping, emulated vs hydraulic setup; speed "
    "ripple and setpoint noise; apparent inertia against frequency under an [excitation]) and "
    "the wall time per step. Example: rptcal emulate bundles/calib-v0001.h5 --scenario "
    "datasets/scenarios/pump.toml --plant datasets/plant.toml -o runs/pump.parquet "
    "--plot runs/pump.png"))
def _emulate(
    values: dict[str, Any],
    bundle: argument("Parameter bundle (.h5, docs/bundle-schema.md).", "BUNDLE"),
    scenario: option("--scenario", help="Scenario file (TOML, docs/formats.md)."),
    output: output_option("Run to write (.csv, .parquet or .h5)."),
    plot: plot_option("the Fig. 9 and Fig. 10 analogues") = None,
    force: bool = False,
) -> tuple:
    from rptcal.commands.emulate import emulate  # lazy import keeps --help fast

    summary = dict(emulate(bundle, scenario=scenario, output=output, plot=plot, force=force,
                           **fields(o.Emulate(**values))))
    if plot is not None:        # "output" stays the run (as before); the figure beside it
        summary["plot"] = str(plot)
    return summary, ()
