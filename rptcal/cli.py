"""The ``rptcal`` command line: a thin Typer layer over the Python API.

No computation happens here. Each command parses its options, calls the library function of the
same name with the same arguments and prints the result: ``--json`` prints one JSON object on
stdout, human output goes to stderr. Errors derived from :class:`rptcal.errors.RptcalError`
become one line ``error: …`` on stderr and exit code 1 (a traceback only with ``--debug``);
a malformed command line exits 2.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import re
import signal
import sys
import traceback
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from typer.core import TyperGroup

from rptcal import __version__
from rptcal.console import clear_warnings, recorded_warnings, set_quiet
from rptcal.errors import RptcalError

# commands in the order of the workflow in `rptcal --help`
_WORKFLOW = ("synth", "build-tables", "fit-friction", "identify-inertia", "calibrate-dtc", "bundle",
             "emulate", "report", "pipeline")


#: Options of the root command that may also be given after the subcommand (``rptcal report … -q``).
_ROOT_FLAGS = ("-q", "--quiet", "--debug")


class _WorkflowGroup(TyperGroup):
    def list_commands(self, ctx) -> list[str]:
        names = super().list_commands(ctx)
        rank = {n: i for i, n in enumerate(_WORKFLOW)}
        return sorted(names, key=lambda n: (rank.get(n, len(rank)), n))

    def parse_args(self, ctx, args: list[str]) -> list[str]:
        """Accept ``-q``/``--quiet`` and ``--debug`` anywhere before ``--``, not only first."""
        stop = args.index("--") if "--" in args else len(args)
        moved = [a for a in args[:stop] if a in _ROOT_FLAGS]
        if moved:
            rest = [a for a in args[:stop] if a not in _ROOT_FLAGS] + args[stop:]
            args = moved + rest
        return super().parse_args(ctx, args)


def _uniform_help() -> None:
    """One format for arguments and types in every help text.

    Arguments are shown by their upper-case metavar, ``LOG...`` when they take several values,
    in the usage line and in the list alike; types as ``<path>``, ``<float>``…, never as Python
    types (``<list[Path]>``).
    """
    import typer.core as tc

    def display_type(self, ctx) -> str:
        text = _orig_display_type(self, ctx)
        m = re.fullmatch(r"<list\[(.*)\]>", text)
        if m:
            inner = m.group(1)
            text = f"<{'path' if inner == 'Path' else inner.lower()}>"
        return text

    def rich_name(self) -> str:
        name = self.display_name_raw.upper()
        return f"{name}..." if self.nargs != 1 else name

    def usage_name(self) -> str:
        name = self.display_name_raw.upper()
        name = name if self.required else f"[{name}]"
        return f"{name}..." if self.nargs != 1 else name

    _orig_display_type = tc.TyperArgument.display_type
    tc.TyperArgument.display_type = display_type
    tc.TyperArgument._rich_display_name = rich_name
    tc.TyperArgument._usage_display_name = usage_name
    _orig_opt = tc.TyperOption.display_type

    def display_type_opt(self, ctx) -> str:
        text = _orig_opt(self, ctx)
        m = re.fullmatch(r"<list\[(.*)\]>", text)
        if m:
            inner = m.group(1)
            text = f"<{'path' if inner == 'Path' else inner.lower()}>"
        return text

    tc.TyperOption.display_type = display_type_opt


_uniform_help()


app = typer.Typer(
    name="rptcal",
    cls=_WorkflowGroup,
    help="Calibrate and run HIL emulators of contra-rotating reversible pump-turbines.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)

_state = {"debug": False, "process": False, "in_command": False}


def _version(value: bool) -> None:
    if value:
        print(f"rptcal {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks on errors.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Less output on stderr.")] = False,
) -> None:
    """Calibrate and run HIL emulators of contra-rotating reversible pump-turbines."""
    _state["debug"] = debug
    set_quiet(quiet)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_jsonable(v) for v in obj.tolist()]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _paths(*paths: Any) -> str | list[str] | None:
    """The ``output`` of a summary: one path, a list of them, or None (nothing written)."""
    out = [str(p) for p in paths if p is not None]
    return None if not out else out[0] if len(out) == 1 else out


def emit_json(obj: Any, *, output: Any = None) -> None:
    """Print ``obj`` as one JSON object on stdout (NaN/inf become null).

    Every summary gets ``output`` (the path or paths written, null when nothing is), ``warnings``
    (the ``warning:`` lines the command printed, without the prefix) and ``units`` (the unit of
    every numeric key, :func:`rptcal.units.summary_units`), unless it has them already.

    Called once the command's work is done: inside a command, SIGINT is ignored from here on
    (see :func:`guarded`).
    """
    from rptcal.units import summary_units

    if _state["in_command"]:
        _ignore_sigint()
    if isinstance(obj, dict):
        obj = dict(obj)
        if "output" not in obj:
            obj["output"] = output
        seen = list(obj.get("warnings") or [])
        obj["warnings"] = seen + [w for w in recorded_warnings() if w not in seen]
        obj["units"] = summary_units(obj)
    sys.stdout.write(json.dumps(_jsonable(obj), sort_keys=False) + "\n")
    sys.stdout.flush()


def _ignore_sigint() -> None:
    """Ignore SIGINT from now on (where signals can be set: the main thread).

    Once a command's outputs are complete, an interrupt can only lose its summary or turn a
    success into a kill by signal (exit -2); so the rest of the run (printing the summary, the
    interpreter's shutdown) is not interruptible. The same holds once an interrupted run is
    ending with 130: its cleanup must finish.
    """
    with contextlib.suppress(ValueError, OSError):  # not the main thread, or no signals here
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def guarded(fn):
    """Turn library errors into one ``error: …`` line and exit code 1.

    An interrupt (SIGINT) during the work exits 130 with ``error: interrupted`` (the atomic
    writes leave no partial output); once the work is done, SIGINT is ignored, so a complete
    output exits 0. Called in-process (not through :func:`main`), the SIGINT handler is
    restored on return.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        original = signal.getsignal(signal.SIGINT)
        _state["in_command"] = True
        clear_warnings()
        try:
            fn(*args, **kwargs)
            _ignore_sigint()
            return None
        except (typer.Exit, typer.Abort, SystemExit):
            _ignore_sigint()
            raise
        except RptcalError as exc:
            if _state["debug"]:
                traceback.print_exc()
            msg = str(exc).replace("\n", " ")
            print(f"error: {msg}", file=sys.stderr)
            raise typer.Exit(1) from None
        except KeyboardInterrupt:
            _ignore_sigint()
            print("error: interrupted", file=sys.stderr)
            raise typer.Exit(130) from None
        except Exception as exc:  # a bug: say so in one line, traceback with --debug
            if _state["debug"]:
                traceback.print_exc()
            print(f"error: internal error ({type(exc).__name__}: {exc}); "
                  "rerun with --debug for the traceback", file=sys.stderr)
            raise typer.Exit(1) from None
        finally:
            _state["in_command"] = False
            if not _state["process"] and original is not None:
                with contextlib.suppress(ValueError, OSError):
                    signal.signal(signal.SIGINT, original)

    return wrapper


JsonOpt = Annotated[bool, typer.Option("--json", help="Print the result summary as JSON on stdout.")]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite an existing output.")]
RateOpt = Annotated[float | None, typer.Option(
    "--rate", help="MDF logs (.mf4, .mdf): resample every channel onto a "
    "uniform time base of this rate [Hz] [default: the fastest channel's time stamps].",
    show_default=False)]


# --- commands -----------------------------------------------------------------------------------
# Each command: @app.command(...) + @guarded, parse options, call the library, print.
# (insert new commands below this line, one block each)

@app.command("emulate", help=(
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
@guarded
def _emulate(
    bundle: Annotated[Path, typer.Argument(help="Parameter bundle (.h5, docs/bundle-schema.md).",
                                           metavar="BUNDLE", show_default=False)],
    scenario: Annotated[Path, typer.Option("--scenario", help="Scenario file (TOML, docs/formats.md).",
                                           show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="Run to write (.csv, .parquet "
                                         "or .h5).", show_default=False)],
    plot: Annotated[Path | None, typer.Option("--plot", help="Also write the Fig. 9 and Fig. 10 "
                                              "analogues (.png, .pdf or .svg).",
                                              show_default=False)] = None,
    plant: Annotated[Path | None, typer.Option("--plant", help="The emulator rig to run against: "
                                               "a plant file (TOML, docs/formats.md) or the "
                                               "truth.json of rptcal synth; default: the "
                                               "bundle's own parameters.",
                                               show_default=False)] = None,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.emulate import emulate  # lazy import keeps --help fast

    summary = emulate(bundle, scenario=scenario, output=output, plot=plot, plant=plant,
                      force=force)
    if json_out:
        summary = dict(summary)
        if plot is not None:        # "output" stays the run (as before); the figure beside it
            summary["plot"] = str(plot)
        emit_json(summary)


@app.command("sweep", help=(
    "Run a grid or a Monte-Carlo set of closed-loop emulations (docs/formats.md) and write one row "
    "per "
    "run. The sweep file (TOML, docs/formats.md) names the bundle, the scenario (or a list) and "
    "optionally the plant (as emulate --plant), paths relative to the sweep file; [grid] maps "
    "scenario keys, dotted for tables (\"pmsm1.kp\", fallhead, \"plant.derivative_filter\", "
    "\"emulator.observer_bandwidth\", \"profile[2].omega1\"), to lists of values (the cartesian "
    "product); [monte_carlo] n, seed draws the emulator's J_a, J_b, alpha, beta from the "
    "bundle's uncertainties ([monte_carlo.std] overrides them; dtc_residual adds a DTC bias "
    "scaled by calibrated_rmse) while the plant stays the truth. Each row: the run's inputs, "
    "status (ok/failed), error and every numeric measure of emulate --json, flattened "
    "(tracking.omega1.rms, inertia.runner1.J_seen, fidelity.worst_overshoot_gap, "
    "timing.us_per_step ...). A failed run is a failed row and the sweep completes. Runs go to "
    "a local process pool (--jobs) or to a Dask distributed cluster (--scheduler), with the "
    "same rows. --plot: the overshoot gap over the grid plane, or the distribution of the "
    "inertia seen. Example: rptcal sweep sweeps/gains.toml -o runs/gains.parquet --jobs 2 "
    "--plot runs/gains.png"))
@guarded
def _sweep(
    sweep_file: Annotated[Path, typer.Argument(help="Sweep file (TOML).", metavar="SWEEP",
                                               show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="Table to write (.parquet or "
                                         ".csv), one row per run.", show_default=False)],
    jobs: Annotated[int | None, typer.Option("--jobs", "-j", min=1, help="Worker processes of "
                                             "the local pool [default: the usable cores].",
                                             show_default=False)] = None,
    scheduler: Annotated[str | None, typer.Option("--scheduler", metavar="ADDRESS", help="Run "
                                                  "on a Dask distributed cluster, "
                                                  "tcp://HOST:PORT (pip install "
                                                  "'rptcal[sweep]'); the files must be "
                                                  "readable at the same paths on its workers.",
                                                  show_default=False)] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="Also write the summary figure "
                                              "(.png, .pdf or .svg).", show_default=False)] = None,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.sweep import sweep  # lazy import keeps --help fast

    summary = sweep(sweep_file, output=output, jobs=jobs, scheduler=scheduler, plot=plot,
                    force=force)
    if json_out:
        emit_json(summary)


def _friction_setup(value: str) -> str:
    if value not in ("hydraulic", "emulator"):
        raise typer.BadParameter(f"{value!r} is not one of 'hydraulic', 'emulator'")
    return value


def _friction_components(value: list[str] | None) -> list[str] | None:
    for v in value or []:
        if v not in ("im", "pmsm"):
            raise typer.BadParameter(f"{v!r} is not one of 'im', 'pmsm'")
    return value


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


def _robust_loss(value: str | None) -> str | None:
    if value is not None and value not in ("soft_l1", "huber", "cauchy", "linear"):
        raise typer.BadParameter(f"{value!r} is not one of 'soft_l1', 'huber', 'cauchy'")
    return value


@app.command("fit-friction", help=(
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
@guarded
def _fit_friction(
    logs: Annotated[list[Path], typer.Argument(help="Friction-step logs (CSV, Parquet, HDF5, "
                                               ".mat, MDF .mf4).", metavar="LOG",
                                               show_default=False)],
    setup: Annotated[str, typer.Option("--setup", callback=_friction_setup,
                                       metavar="hydraulic|emulator",
                                       help="Test setup of the logs.", show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="Fragment to write (.h5).",
                                         show_default=False)],
    component: Annotated[list[str] | None, typer.Option(
        "--component", callback=_friction_components, metavar="im|pmsm",
        help="Emulator setup: the machine a log characterises; once for all logs or once per "
        "log in order [default: from the file name].", show_default=False)] = None,
    robust: Annotated[str | None, typer.Option(
        "--robust", callback=_robust_loss, metavar="soft_l1|huber|cauchy",
        help="Robust loss of the eq. 10 fit [default: ordinary least squares].",
        show_default=False)] = None,
    f_scale: Annotated[float | None, typer.Option(
        "--f-scale", help="Residual where the robust loss turns linear [N·m] [default: 2 robust "
        "std of the ordinary residuals].", show_default=False)] = None,
    settle: Annotated[float, typer.Option("--settle", help="Time dropped at the start of each "
                                          "plateau [s].")] = 0.5,
    min_duration: Annotated[float, typer.Option("--min-duration", help="Shortest steady part "
                                                "of a plateau that is used [s].")] = 1.0,
    omega_min: Annotated[float, typer.Option("--omega-min", help="Plateaus slower than this "
                                             "are ignored (standstill) [rad/s].")] = 1.0,
    channels: Annotated[Path | None, typer.Option("--channels", help="Channel map (TOML) from "
                                                  "the logger's names to canonical names.",
                                                  show_default=False)] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="Also write the Fig. 6 analogue "
                                              "(.png, .pdf or .svg).", show_default=False)] = None,
    offset: Annotated[str, typer.Option(
        "--offset", metavar="auto|none|VALUE",
        help="Zero offset of the torque sensor: auto (from plateaus in both directions, else "
        "standstill), none, or a value [N·m] (hydraulic); kept out of beta.")] = "auto",
    offset_from: Annotated[list[Path] | None, typer.Option(
        "--offset-from", metavar="LOG",
        help="Hydraulic setup: also take the sensor's zero from the standstill stretches of "
        "this log (e.g. a coast-down to rest); repeatable.", show_default=False)] = None,
    accept_poor_fit: Annotated[bool, typer.Option(
        "--accept-poor-fit", help="Keep a fit that fails the quality gate (a warning instead "
        "of an error).")] = False,
    rate: RateOpt = None,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.fit_friction import fit_friction  # lazy import keeps --help fast

    summary = fit_friction(logs, setup=setup, output=output, component=component, plot=plot,
                           channels=channels, robust=robust, f_scale=f_scale, settle=settle,
                           min_duration=min_duration, omega_min=omega_min, force=force,
                           rate=rate, offset=offset, offset_from=offset_from or (),
                           accept_poor_fit=accept_poor_fit)
    if json_out:
        emit_json(_friction_keys(summary), output=_paths(output, plot))


@app.command("identify-inertia", help=(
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
@guarded
def _identify_inertia(
    setup: Annotated[str, typer.Option("--setup", callback=_friction_setup,
                                       metavar="hydraulic|emulator",
                                       help="Test setup of the logs.", show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="Fragment to write (.h5).",
                                         show_default=False)],
    logs: Annotated[list[Path] | None, typer.Argument(
        help="Coast-down logs (CSV, Parquet, HDF5, .mat, MDF .mf4), one test each; a log with "
        "torque steps (at least 3, more than its coast-downs) is taken as a torque-step test.",
        metavar="LOG", show_default=False)] = None,
    friction: Annotated[list[Path] | None, typer.Option(
        "--friction", help="Friction of the same setup: a friction fragment or a bundle; give it "
        "twice for the emulator im and pmsm fragments (needed with coast-down logs).",
        show_default=False)] = None,
    torque_steps: Annotated[list[Path] | None, typer.Option(
        "--torque-steps", help="Torque-step acceleration test logs (tauN or tau_setN: hydraulic; "
        "tau_setN, the stepping drive's command: emulator); repeatable.",
        show_default=False)] = None,
    omega_end: Annotated[float | None, typer.Option(
        "--omega-end", help="End speed omega(T) [rad/s] [default: standstill for hydraulic, "
        "35 for emulator].", show_default=False)] = None,
    t0: Annotated[list[float] | None, typer.Option(
        "--t0", help="Start of the free deceleration instead of the detected release [s]; once "
        "for all logs or once per log in order.", show_default=False)] = None,
    channels: Annotated[Path | None, typer.Option("--channels", help="Channel map (TOML) from "
                                                  "the logger's names to canonical names.",
                                                  show_default=False)] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="Also write the coast-down figure "
                                              "(.png, .pdf or .svg).", show_default=False)] = None,
    accept_poor_fit: Annotated[bool, typer.Option(
        "--accept-poor-fit", help="Keep a coast-down whose fit fails the quality gate (a warning "
        "instead of an error).")] = False,
    rate: RateOpt = None,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.identify_inertia import identify_inertia  # lazy import keeps --help fast

    if not friction and not torque_steps:   # coast-downs need the friction: a usage error
        typer.echo("error: missing option '--friction' (the friction of the setup, for the "
                   "coast-downs; torque-step logs alone: --torque-steps)", err=True)
        raise typer.Exit(2)
    summary = identify_inertia(logs or [], friction=friction or [], setup=setup, output=output,
                               omega_end=omega_end, t0=t0 or None, plot=plot, channels=channels,
                               force=force, rate=rate, accept_poor_fit=accept_poor_fit,
                               torque_steps=torque_steps or [])
    if json_out:
        emit_json(summary, output=_paths(output, plot))


@app.command("synth", help=(
    "Write the SYNTHETIC reference datasets (simulated, not measured) into OUTDIR: the CFD result "
    "set, the friction staircases, the coast-downs and the DTC map of a model rig with known "
    "parameters (paper Table 2, Fig. 6, 8), the rig file rig.toml and the ground truth "
    "truth.json. The same seed gives identical files. "
    "Example: rptcal synth datasets --seed 0 --force"))
@guarded
def _synth(
    outdir: Annotated[Path, typer.Argument(help="Output folder.", metavar="OUTDIR",
                                           show_default=False)],
    seed: Annotated[int, typer.Option("--seed", min=0, help="Seed of every random stream.")] = 0,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.synth import synth  # lazy import keeps --help fast

    result = synth(outdir, seed=seed, force=force)
    if json_out:
        emit_json({"files": result["files"], "truth": result["truth"]}, output=outdir)


bundle_app = typer.Typer(
    name="bundle",
    help=("Parameter bundles (docs/bundle-schema.md): build one immutable, content-hashed HDF5 "
          "file per version "
          "from the stage fragments and the rig, and inspect, validate, compare and export them. "
          "Example: rptcal bundle build build/*.h5 --rig datasets/rig.toml --name calib "
          "-o build/bundles"),
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)
app.add_typer(bundle_app, name="bundle")


@bundle_app.command("build", help=(
    "Merge stage fragments and the rig into a new bundle version DIR/NAME-vNNNN.h5, N the next "
    "free version in DIR (two builds at once never get the same N; a bundle is never "
    "overwritten, and parent_sha256 is the content hash of version N-1). Two fragments that set "
    "the same attribute or dataset of a group to different values are an error unless --prefer "
    "names the one to keep. The emulator drivetrain friction table (IM + AF-PMSM) and the "
    "eq. (9) friction term (AF-PMSM only with a 'shaft' DTC map, else the drivetrain) are "
    "resolved and recorded. Absent stage groups are a warning (an error with "
    "--require-complete); layout and physics are checked before anything is written. "
    "Example: rptcal bundle build build/tables.h5 build/friction_hyd.h5 build/dtc.h5 "
    "--rig datasets/rig.toml --name calib -o build/bundles"))
@guarded
def _bundle_build(
    fragments: Annotated[list[Path], typer.Argument(help="Stage fragments (.h5).",
                                                    metavar="FRAGMENT", show_default=False)],
    rig: Annotated[Path, typer.Option("--rig", help="Rig file (TOML; keys and units: docs/variables.md).",
                                      show_default=False)],
    name: Annotated[str, typer.Option("--name", help="Bundle name (letters, digits, '._-').",
                                      show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder of the bundle versions.",
                                         show_default=False)],
    prefer: Annotated[list[Path] | None, typer.Option(
        "--prefer", metavar="FRAGMENT", help="Fragment whose values win conflicts (repeatable).",
        show_default=False)] = None,
    require_complete: Annotated[bool, typer.Option(
        "--require-complete", help="Fail unless every stage group is present and resolved.")
    ] = False,
    json_out: JsonOpt = False,
) -> None:
    from rptcal.commands.bundle import bundle_build  # lazy import keeps --help fast

    summary = bundle_build(fragments, rig=rig, name=name, out_dir=output, prefer=prefer or (),
                           require_complete=require_complete)
    if json_out:
        emit_json(summary, output=summary.get("path"))


@bundle_app.command("inspect", help=(
    "Show a bundle: version, hashes, the rig, every parameter with its uncertainty, table sizes "
    "and ranges, and the provenance of every input (on stderr; --json for the summary). "
    "Example: rptcal bundle inspect build/bundles/calib-v0003.h5"))
@guarded
def _bundle_inspect(
    bundle: Annotated[Path, typer.Argument(help="Bundle file.", metavar="BUNDLE",
                                           show_default=False)],
    json_out: JsonOpt = False,
) -> None:
    from rptcal.commands.bundle import bundle_inspect  # lazy import keeps --help fast

    summary = bundle_inspect(bundle)
    if json_out:
        emit_json(summary)


@bundle_app.command("validate", help=(
    "Check a bundle: the content hash, the schema name and version, the layout and the physics "
    "of docs/bundle-schema.md (strictly increasing breakpoints, 0 < eta <= 1 where finite, J > 0, alpha, "
    "beta >= 0, a finite DTC map, consistent shapes, the eq. (9) friction term). Exits 1 with "
    "the reason on any failure. --chain also checks the parent chain: each version's "
    "parent_sha256 must be the content_sha256 of the previous version lying beside it. "
    "Example: rptcal bundle validate build/bundles/calib-v0003.h5 --chain"))
@guarded
def _bundle_validate(
    bundle: Annotated[Path, typer.Argument(help="Bundle file.", metavar="BUNDLE",
                                           show_default=False)],
    require_complete: Annotated[bool, typer.Option(
        "--require-complete", help="Also fail when a stage group is absent or unresolved.")
    ] = False,
    chain: Annotated[bool, typer.Option(
        "--chain", help="Also check the parent chain down the earlier versions in the same "
        "folder.")] = False,
    json_out: JsonOpt = False,
) -> None:
    from rptcal.commands.bundle import bundle_validate  # lazy import keeps --help fast
    from rptcal.errors import BundleError

    summary = bundle_validate(bundle, require_complete=require_complete, chain=chain)
    if json_out:
        emit_json(summary)
    if not summary["valid"]:
        raise BundleError(summary["error"])


@bundle_app.command("diff", help=(
    "Compare two bundles: every changed parameter (old -> new, relative change), every changed "
    "table by its largest absolute change (and shape changes), added and removed items, and "
    "changed inputs. Example: rptcal bundle diff build/bundles/calib-v0002.h5 "
    "build/bundles/calib-v0003.h5"))
@guarded
def _bundle_diff(
    a: Annotated[Path, typer.Argument(help="The old bundle.", metavar="A", show_default=False)],
    b: Annotated[Path, typer.Argument(help="The new bundle.", metavar="B", show_default=False)],
    json_out: JsonOpt = False,
) -> None:
    from rptcal.commands.bundle import bundle_diff  # lazy import keeps --help fast

    summary = bundle_diff(a, b)
    if json_out:
        emit_json(summary)


def _export_format(value: str | None) -> str | None:
    if value is not None and value not in ("mat", "json"):
        raise typer.BadParameter(f"{value!r} is not one of 'mat', 'json'")
    return value


@bundle_app.command("export", help=(
    "Export a (valid) bundle as MATLAB .mat (v5, compressed: nested structs tables.pump.runner1 "
    "etc., each table as the breakpoint vectors and table data of a Simulink n-D Lookup Table, "
    "rows along Breakpoints 1, with Ch_filled/eta_filled free of NaN; see the 'layout' fields) "
    "or as JSON (NaN -> null). The format defaults to the output's suffix. "
    "Example: rptcal bundle export build/bundles/calib-v0003.h5 --format mat -o build/calib.mat"))
@guarded
def _bundle_export(
    bundle: Annotated[Path, typer.Argument(help="Bundle file.", metavar="BUNDLE",
                                           show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="File to write (.mat or .json).",
                                         show_default=False)],
    fmt: Annotated[str | None, typer.Option("--format", metavar="mat|json",
                                            callback=_export_format,
                                            help="Output format [default: from the suffix].",
                                            show_default=False)] = None,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.bundle import bundle_export  # lazy import keeps --help fast

    summary = bundle_export(bundle, output, fmt, force=force)
    if json_out:
        emit_json(summary, output=summary.get("path", output))



def _dtc_reference(value: str) -> str:
    if value not in ("shaft", "airgap"):
        raise typer.BadParameter(f"{value!r} is not one of 'shaft', 'airgap'")
    return value


@app.command("calibrate-dtc", help=(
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
@guarded
def _calibrate_dtc(
    logs: Annotated[list[Path], typer.Argument(help="DTC-map logs (CSV, Parquet, HDF5, .mat, "
                                               "MDF .mf4).", metavar="LOG", show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="Fragment to write (.h5).",
                                         show_default=False)],
    reference: Annotated[str, typer.Option(
        "--reference", callback=_dtc_reference, metavar="shaft|airgap",
        help="Desired torque: the sensor (shaft) torque, or the air-gap torque (sensor torque + "
        "IM friction).")] = "shaft",
    friction: Annotated[list[Path] | None, typer.Option(
        "--friction", help="IM friction of the emulator setup: a friction fragment or a bundle; "
        "needed for --reference airgap. Repeatable as in identify-inertia (e.g. the im and pmsm "
        "fragments, or one IM fragment per drivetrain): the IM tables of the files are merged; "
        "a drivetrain in two files is an error.", show_default=False)] = None,
    settle: Annotated[float, typer.Option("--settle", help="Transient dropped after each "
                                          "setpoint step and each speed change [s].")] = 0.5,
    channels: Annotated[Path | None, typer.Option("--channels", help="Channel map (TOML) from "
                                                  "the logger's names to canonical names.",
                                                  show_default=False)] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="Also write the Fig. 8 and Fig. 10 "
                                              "analogues (.png, .pdf or .svg).",
                                              show_default=False)] = None,
    rate: RateOpt = None,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.calibrate_dtc import calibrate_dtc  # lazy import keeps --help fast

    summary = calibrate_dtc(logs, output=output, reference=reference,
                            friction=friction or None,
                            channels=channels, settle=settle, plot=plot, force=force, rate=rate)
    if json_out:
        emit_json(summary, output=_paths(output, plot))


@app.command("build-tables", help=(
    "Build the C_h and eta lookup tables and the stability limits, per mode and runner, from "
    "steady CFD runs (docs/formats.md; paper eq. 1-3, Fig. 4). Each file has a 'mode' column "
    "and "
    "either omega1, omega2, Q, h1, h2, tau1, tau2 (derived with the rig's R, A, rho, g) or "
    "lambda1, lambda2, zeta, Ch1, Ch2, eta1, eta2; runs with converged = false are excluded. Runs "
    "are grouped into zeta lines within --zeta-tol; a scattered set is resampled onto zeta lines "
    "by Delaunay interpolation. Writes an HDF5 fragment of kind 'tables'. "
    "Example: rptcal build-tables datasets/cfd_runs.parquet --rig datasets/rig.toml "
    "-o build/tables.h5 --plot build/tables.png"))
@guarded
def _build_tables(
    cfd: Annotated[list[Path], typer.Argument(help="CFD result files (CSV, Parquet, HDF5, .mat).",
                                              metavar="CFD", show_default=False)],
    rig: Annotated[Path, typer.Option("--rig", help="Rig file (TOML; keys and units: docs/variables.md).",
                                      show_default=False)],
    output: Annotated[Path, typer.Option("-o", "--output", help="Fragment to write (.h5).",
                                         show_default=False)],
    zeta_tol: Annotated[float, typer.Option("--zeta-tol", help="Tolerance on zeta within one "
                                            "zeta line.")] = 0.005,
    zeta_step: Annotated[float | None, typer.Option(
        "--zeta-step", help="Zeta step of the lines when a scattered set is resampled "
        "[default: the data spacing (zeta range)/sqrt(N), rounded down to 1, 2, 2.5, 5 x 10^k].",
        show_default=False)] = None,
    channels: Annotated[Path | None, typer.Option("--channels", help="Channel map (TOML) from "
                                                  "the file's column names to canonical names.",
                                                  show_default=False)] = None,
    strict: Annotated[bool, typer.Option("--strict", help="Reject duplicated operating points "
                                         "instead of averaging them.")] = False,
    plot: Annotated[Path | None, typer.Option("--plot", help="Also write the Fig. 4 analogue "
                                              "(.png, .pdf or .svg).", show_default=False)] = None,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.build_tables import build_tables  # lazy import keeps --help fast

    summary = build_tables(cfd, rig=rig, output=output, zeta_tol=zeta_tol, zeta_step=zeta_step,
                           channels=channels, strict=strict, plot=plot, force=force)
    if json_out:
        emit_json(summary, output=_paths(output, plot))


@app.command("report", help=(
    "Write a self-contained HTML report of a bundle and its emulation runs: the identified "
    "parameters with uncertainties (against the ground truth with --truth), the analogues of the "
    "paper's Fig. 4, 6, 8, 9 and 10, the coast-down fits, the DTC calibration quality, tracking "
    "and inertia of each run, and the provenance (paths relative to the current folder, with "
    "SHA-256). The report is one HTML file, OUTPUT/index.html, with every figure embedded; it "
    "opens offline in any browser and can be mailed alone.\n\n"
    "Example: rptcal report bundles/rig-v0001.h5 build/runs/pump.parquet -o reports/rig"))
@guarded
def _report(
    bundle: Annotated[Path, typer.Argument(help="The bundle (NAME-vNNNN.h5).", metavar="BUNDLE",
                                           show_default=False)],
    runs: Annotated[list[Path] | None, typer.Argument(help="Run files of rptcal emulate.",
                                                      metavar="RUN", show_default=False)] = None,
    output: Annotated[Path, typer.Option("-o", "--output", help="Report folder (receives "
                                         "index.html).", show_default=False)] = ...,
    truth: Annotated[Path | None, typer.Option("--truth", help="truth.json of synthetic data: "
                                                "compare the identified values with it.",
                                               show_default=False)] = None,
    json_out: JsonOpt = False,
    force: ForceOpt = False,
) -> None:
    from rptcal.commands.report import report

    summary = report(bundle, runs or [], output=output, truth=truth, force=force)
    if json_out:
        emit_json(summary)


@app.command("pipeline", help=(
    "Run the main job of a project file: build-tables, fit-friction, identify-inertia and "
    "calibrate-dtc on the named data, the next bundle version, the scenarios and the report. "
    "A stage whose inputs (by SHA-256) and options are unchanged since its last run is skipped, "
    "the report included; --rerun runs every stage again.\n\n"
    "Example: rptcal pipeline datasets/project.toml"))
@guarded
def _pipeline(
    project: Annotated[Path, typer.Argument(help="The project TOML file.", metavar="PROJECT",
                                            show_default=False)],
    json_out: JsonOpt = False,
    rerun: Annotated[bool, typer.Option("--rerun", help="Rerun every stage, even those whose "
                                        "inputs are unchanged.")] = False,
    force: Annotated[bool, typer.Option("--force", hidden=True,
                                        help="Deprecated name of --rerun.")] = False,
) -> None:
    from rptcal.console import warn
    from rptcal.pipeline.run import run_pipeline

    if force:
        warn("pipeline --force is deprecated: it means --rerun (rerun every stage); use --rerun")
    summary = run_pipeline(project, rerun=rerun or force)
    if json_out:
        outs = [summary["bundle"]["path"], *(r["path"] for r in summary["runs"].values()),
                summary["report"]]
        emit_json(summary, output=_paths(*outs))
    else:
        from rptcal.console import info

        info(f"bundle: {summary['bundle']['path']} (version {summary['bundle']['version']})")
        info(f"report: {summary['report']}")


def main() -> None:
    """Console-script entry point.

    Here the process ends with the command, so SIGINT stays ignored after the work (see
    :func:`guarded`); an interrupt outside any command's work exits 130, never by the signal.
    """
    _state["process"] = True
    try:
        app()
    except KeyboardInterrupt:
        _ignore_sigint()
        print("error: interrupted", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
