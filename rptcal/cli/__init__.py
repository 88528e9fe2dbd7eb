"""The ``rptcal`` command line: a thin Typer layer over the Python API.

:mod:`rptcal.cli.core` holds the app (``rptcal.cli:app``, the entry point), the error handling
(:func:`guarded`) and the JSON output (:func:`emit_json`); the commands are registered by
:mod:`rptcal.cli.stages` (the stage commands, their options from :mod:`rptcal.options`),
:mod:`rptcal.cli.bundle`, :mod:`rptcal.cli.runs` and :mod:`rptcal.cli.warmup`. Every command
imports its library module only when it runs, so ``rptcal --help`` stays fast.

The commands call :func:`emit_json` through this package (``rptcal.cli.emit_json``), so that
replacing it here affects every command.
"""

from rptcal.cli import bundle, runs, stages, warmup  # registers the commands
from rptcal.cli.core import (
    ForceOpt,
    JsonOpt,
    _ignore_sigint,
    _jsonable,
    _paths,
    _state,
    app,
    emit_json,
    guarded,
    main,
)
from rptcal.cli.stages import _friction_keys

__all__ = ["app", "main", "emit_json", "guarded", "JsonOpt", "ForceOpt", "bundle", "runs", "stages",
           "warmup", "_friction_keys", "_ignore_sigint", "_jsonable", "_paths", "_state"]
