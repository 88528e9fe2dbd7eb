"""The ``rptcal`` command line: a thin Typer layer over the Python API.

No computation happens here. Each command parses its options, calls the library function of the
same name with the same arguments and prints the result: ``--json`` prints one JSON object on
stdout, human output goes to stderr. Errors derived from :class:`rptcal.errors.RptcalError`
become one line ``error: …`` on stderr and exit code 1 (a traceback only with ``--debug``);
a malformed command line exits 2.
"""

from __future__ import annotations

import functools
import json
import math
import sys
import traceback
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from rptcal import __version__
from rptcal.console import set_quiet
from rptcal.errors import RptcalError

app = typer.Typer(
    name="rptcal",
    help="Calibrate and run HIL emulators of contra-rotating reversible pump-turbines.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},
)

_state = {"debug": False}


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


def emit_json(obj: Any) -> None:
    """Print ``obj`` as one JSON object on stdout (NaN/inf become null)."""
    sys.stdout.write(json.dumps(_jsonable(obj), sort_keys=False) + "\n")
    sys.stdout.flush()


def guarded(fn):
    """Turn library errors into one ``error: …`` line and exit code 1."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (typer.Exit, typer.Abort, SystemExit):
            raise
        except RptcalError as exc:
            if _state["debug"]:
                traceback.print_exc()
            msg = str(exc).replace("\n", " ")
            print(f"error: {msg}", file=sys.stderr)
            raise typer.Exit(1) from None
        except KeyboardInterrupt:
            print("error: interrupted", file=sys.stderr)
            raise typer.Exit(130) from None
        except Exception as exc:  # a bug: say so in one line, traceback with --debug
            if _state["debug"]:
                traceback.print_exc()
            print(f"error: internal error ({type(exc).__name__}: {exc}); "
                  "rerun with --debug for the traceback", file=sys.stderr)
            raise typer.Exit(1) from None

    return wrapper


JsonOpt = Annotated[bool, typer.Option("--json", help="Print the result summary as JSON on stdout.")]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite an existing output.")]


# --- commands -----------------------------------------------------------------------------------
# Each command: @app.command(...) + @guarded, parse options, call the library, print.
# (insert new commands below this line, one block each)


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":
    main()
