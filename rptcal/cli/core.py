"""The root of the ``rptcal`` command line: the Typer app, the error handling and JSON output.

No computation happens here. Each command parses its options, calls the library function of the
same name with the same arguments and prints the result: ``--json`` prints one JSON object on
stdout, human output goes to stderr. Errors derived from :class:`rptcal.errors.RptcalError`
become one line ``error: …`` on stderr and exit code 1 (a traceback only with ``--debug``);
a malformed command line exits 2. The commands live in :mod:`rptcal.cli.stages`,
:mod:`rptcal.cli.bundle` and :mod:`rptcal.cli.runs`.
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
import typing
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from typer.core import TyperGroup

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

    def plain_type(original):
        def display_type(self, ctx) -> str:
            text = original(self, ctx)
            m = re.fullmatch(r"<list\[(.*)\]>", text)
            if m:
                inner = m.group(1)
                text = f"<{'path' if inner == 'Path' else inner.lower()}>"
            return text
        return display_type

    def rich_name(self) -> str:
        name = self.display_name_raw.upper()
        return f"{name}..." if self.nargs != 1 else name

    def usage_name(self) -> str:
        name = self.display_name_raw.upper()
        name = name if self.required else f"[{name}]"
        return f"{name}..." if self.nargs != 1 else name

    tc.TyperArgument.display_type = plain_type(tc.TyperArgument.display_type)
    tc.TyperArgument._rich_display_name = rich_name
    tc.TyperArgument._usage_display_name = usage_name
    tc.TyperOption.display_type = plain_type(tc.TyperOption.display_type)


_uniform_help()


class _Slow(Exception):
    """A value the lean coercion leaves to Typer's own (see :func:`_lean_coercion`)."""


_INT = re.compile(r"-?(?:0|[1-9][0-9]*)")
_FLOAT = re.compile(r"-?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def _lean_coercion() -> None:
    """Coerce the commands' plain parameter values without building pydantic adapters.

    Typer (from 0.2x) coerces every parameter of the command being run, given or not, through
    a pydantic ``TypeAdapter``: importing pydantic and building a schema per parameter took
    some 0.15 s of every command's start (``rptcal emulate`` of a minute is about 1 s). The
    commands' parameters are bool, str, int, float, ``Path`` or lists of them, so these are
    coerced here as Typer does: a ``Path`` through Typer's own path check, a number only when
    it is a plain decimal within the option's range, a string or a bool as given. Anything
    else — another type, a choice, a clamp, or a value that is not plainly valid
    (``--seed x``, ``--jobs 0``) — goes to Typer's coercion, which gives its own result and
    error message (``tests/test_startup_io.py`` compares both on the commands). With a Typer
    without this machinery (older, click-based) nothing is changed.
    """
    try:
        from typer import _coercion, _param_types
        from typer.core import _TyperParameter
    except ImportError:  # pragma: no cover - an older Typer
        return
    if not (hasattr(_TyperParameter, "get_runtime_param")
            and hasattr(_coercion, "build_runtime_param")
            and hasattr(_param_types, "coerce_cli_path")):
        return  # pragma: no cover - a Typer whose internals differ

    def in_range(v, info):
        if (info.min is not None and v < info.min) or (info.max is not None and v > info.max):
            raise _Slow
        return v

    def as_int(value, info, param, ctx):
        if isinstance(value, int) and not isinstance(value, bool):
            return in_range(value, info)
        if isinstance(value, str) and _INT.fullmatch(value):
            return in_range(int(value), info)
        raise _Slow

    def as_float(value, info, param, ctx):
        if isinstance(value, float):
            return in_range(value, info)
        if isinstance(value, int) and not isinstance(value, bool):
            return in_range(float(value), info)
        if isinstance(value, str) and _FLOAT.fullmatch(value):
            return in_range(float(value), info)
        raise _Slow

    def as_bool(value, info, param, ctx):
        if isinstance(value, bool):
            return value
        raise _Slow

    def as_str(value, info, param, ctx):
        if isinstance(value, str):
            return value
        raise _Slow

    def as_path(value, info, param, ctx):
        if isinstance(value, (str, Path)):
            return _param_types.coerce_cli_path(Path(value), info, path_type=Path, param=param,
                                                ctx=ctx)
        raise _Slow

    def leaf_of(annotation, info):
        if info.parser is not None or getattr(info, "click_type", None) is not None:
            return None
        if annotation is int:
            return None if info.clamp else as_int
        if annotation is float:
            return None if info.clamp else as_float
        if annotation is str:
            return as_str
        if annotation is bool:
            return as_bool
        if annotation is Path and info.path_type is None:
            return as_path
        return None

    class Lean(_coercion.RuntimeParam):
        """A parameter coerced by ``leaf`` (each item of a list), else by Typer."""

        def __init__(self, descriptor, leaf, many: bool) -> None:
            super().__init__(parameter_info=descriptor.parameter_info,
                             annotation=descriptor.annotation)
            object.__setattr__(self, "descriptor", descriptor)
            object.__setattr__(self, "leaf", leaf)
            object.__setattr__(self, "many", many)

        def _coerce_value(self, value, param, ctx):
            info = self.parameter_info
            try:
                if not self.many:
                    return self.leaf(value, info, param, ctx)
                if isinstance(value, (list, tuple)):
                    return [self.leaf(v, info, param, ctx) for v in value]
                raise _Slow
            except _Slow:
                full = _coercion.build_runtime_param(self.descriptor)
                param._runtime_param = full
                return full._coerce_value(value, param=param, ctx=ctx)

    def lean_param(descriptor):
        if descriptor.file_annotation is not None or descriptor.choices is not None:
            return None
        annotation = descriptor.annotation
        many = typing.get_origin(annotation) is list
        if many:
            args = typing.get_args(annotation)
            if len(args) != 1:
                return None
            annotation = args[0]
        leaf = leaf_of(annotation, descriptor.parameter_info)
        return None if leaf is None else Lean(descriptor, leaf, many)

    def get_runtime_param(self):
        if self._runtime_param is None:
            self._runtime_param = (lean_param(self.type_descriptor)
                                   or _coercion.build_runtime_param(self.type_descriptor))
        return self._runtime_param

    _TyperParameter.get_runtime_param = get_runtime_param


_lean_coercion()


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
        from rptcal import __version__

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


# --- the shapes of the commands' parameters (``Annotated`` types for their signatures) --------

def argument(help: str, metavar: str, kind: Any = Path) -> Any:
    """A positional argument of a command (``kind``: its type, ``list[Path]`` for several)."""
    return Annotated[kind, typer.Argument(help=help, metavar=metavar, show_default=False)]


def option(*flags: str, help: str, kind: Any = Path, **kwargs: Any) -> Any:
    """An option of a command, its default not shown unless ``show_default=True`` (``**kwargs``:
    of ``typer.Option``)."""
    kwargs.setdefault("show_default", False)
    return Annotated[kind, typer.Option(*flags, help=help, **kwargs)]


def output_option(help: str) -> Any:
    """``-o/--output``: the command's output."""
    return option("-o", "--output", help=help)


def plot_option(what: str) -> Any:
    """``--plot``: the command's figure, ``what`` (``"the Fig. 6 analogue"``)."""
    return option("--plot", help=f"Also write {what} (.png, .pdf or .svg).", kind=Path | None)


def emit_summary(summary: Any, *outputs: Any) -> None:
    """:func:`emit_json` of a command's result (a mapping) with the files it wrote."""
    import rptcal.cli as cli

    cli.emit_json(dict(summary), output=_paths(*outputs))

def main() -> None:
    """Console-script entry point.

    Here the process ends with the command, so SIGINT stays ignored after the work (see
    :func:`guarded`); an interrupt outside any command's work exits 130, never by the signal.
    The objects the command leaves are frozen out of the interpreter's last garbage collection
    (:func:`_spare_final_collection`).
    """
    _state["process"] = True
    try:
        with invoked_only(app, sys.argv[1:]):
            app()
    except KeyboardInterrupt:
        _ignore_sigint()
        print("error: interrupted", file=sys.stderr)
        sys.exit(130)
    finally:
        _spare_final_collection()


@contextlib.contextmanager
def invoked_only(typer_app: typer.Typer, args: list[str]):
    """Register only the command that ``args`` invoke while the app runs (a process runs one).

    Typer builds the Click command of every registered command (their options and help texts)
    before it parses the command line: some 30 ms of every process, for commands that will not
    run. When ``args`` name a command (its name first, after root flags such as ``-q``), the
    others are left out for the call and put back after it; the invoked command, its help and
    its errors are the same. Anything else (no command, ``--help`` or ``--version`` first, an
    unknown name, an option the root does not know) keeps every command, so the top-level help
    and Click's "No such command" are unchanged.
    """
    name = None
    stop = args.index("--") if "--" in args else len(args)
    for arg in args[:stop]:
        if arg in _ROOT_FLAGS:
            continue
        if not arg.startswith("-"):
            name = arg
        break
    commands, groups = typer_app.registered_commands, typer_app.registered_groups
    keep_c = [c for c in commands if c.name == name]
    keep_g = [g for g in groups if g.name == name]
    if name is None or len(keep_c) + len(keep_g) != 1:
        yield
        return
    typer_app.registered_commands, typer_app.registered_groups = keep_c, keep_g
    try:
        yield
    finally:
        typer_app.registered_commands, typer_app.registered_groups = commands, groups


def _spare_final_collection() -> None:
    """Leave the objects of the finished command out of the garbage collection at exit.

    The interpreter's shutdown ends with a full collection that traverses every object still
    alive (the modules of numpy, h5py, pyarrow, the run's arrays): some 35 ms of a 1-s
    ``rptcal emulate``, 50–90 ms on a busy machine. :func:`gc.freeze` moves them to the
    permanent generation, which no collection visits; everything else of the shutdown runs as
    before (``atexit`` handlers, the joining of threads, the modules' teardown). Only a
    reference cycle among them is not broken, and the process's end frees its memory; the
    command's outputs are complete and closed by then (every file is written through
    :func:`rptcal.io.atomic.atomic_write` and closed before the command returns).
    """
    import gc

    gc.freeze()

