"""Typer commands whose options come from an options dataclass (:mod:`rptcal.options`).

:func:`stage_command` gives a command function the Typer parameters of every command-line field
of the dataclass (flag, metavar, help, default as declared there) beside its own parameters
(inputs, outputs, ``--json``, ``--force``), in the order the command lists them, so that
``rptcal <cmd> --help`` shows the options as they are declared once.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import typing
from collections.abc import Callable, Sequence
from typing import Annotated, Any

import typer

from rptcal.cli.core import ForceOpt, JsonOpt, app, emit_summary, guarded
from rptcal.options.spec import Spec, specs

#: The parameters every stage command has, given by :func:`stage_command` (annotation, default).
_COMMON = {"json_out": (JsonOpt, False), "force": (ForceOpt, False)}


def _parameter(name: str, default: Any, s: Spec) -> inspect.Parameter:
    info = typer.Option(*s.flags, help=s.help, metavar=s.metavar, show_default=s.show_default,
                        callback=s.callback, min=s.min)
    return inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default,
                             annotation=Annotated[s.annotation, info])


def stage_command(name: str, options: type, order: Sequence[str], *, help: str,
                  parent: typer.Typer = app) -> Callable:
    """Register ``fn(values, **own)`` as the command ``name`` of ``parent``.

    Parameters
    ----------
    name : str
        The command (``"fit-friction"``).
    options : type
        The options dataclass; its fields with ``cli=True`` become options of the command.
    order : sequence of str
        Every parameter of the command in the order of ``--help``: the names of the function's
        own parameters, of the dataclass fields and of ``json_out`` (``--json``) and ``force``
        (``--force``).
    help : str
        The command's help text.
    parent : typer.Typer
        The app or group the command joins.

    Notes
    -----
    The decorated function receives ``values``, the dataclass fields given on the command line
    as a dict (creating the dataclass, which checks them, is the function's call), its own
    parameters and ``force`` by keyword. It returns ``(summary, outputs)``: with ``--json`` the
    command prints ``summary`` with the files ``outputs`` it wrote
    (:func:`rptcal.cli.core.emit_summary`). It is wrapped in :func:`rptcal.cli.core.guarded`.
    """
    fields = {n: (f, s) for n, (f, s) in specs(options).items() if s.cli}

    def decorate(fn: Callable) -> Callable:
        own = inspect.signature(fn).parameters
        hints = typing.get_type_hints(fn, include_extras=True)
        params = []
        for pname in order:
            if pname in fields:
                f, s = fields[pname]
                default = (... if f.default is dataclasses.MISSING
                           else None if f.default == () else f.default)
                params.append(_parameter(pname, default, s))
            elif pname in _COMMON:
                annotation, default = _COMMON[pname]
                params.append(inspect.Parameter(pname, inspect.Parameter.KEYWORD_ONLY,
                                                default=default, annotation=annotation))
            else:
                p = own[pname]
                params.append(inspect.Parameter(pname, inspect.Parameter.KEYWORD_ONLY,
                                                default=p.default, annotation=hints[pname]))
        missing = set(fields) - set(order)
        if missing:
            raise TypeError(f"{name}: options not placed in the command: {sorted(missing)}")

        @functools.wraps(fn)
        def command(**kwargs: Any) -> None:
            values = {k: kwargs.pop(k) for k in fields}
            json_out = kwargs.pop("json_out", False)
            summary, outputs = fn(values, **kwargs)
            if json_out:
                emit_summary(summary, *outputs)

        command.__signature__ = inspect.Signature(params)
        command.__annotations__ = {p.name: p.annotation for p in params}
        del command.__wrapped__       # Typer reads the signature above, not fn's
        parent.command(name, help=help)(guarded(command))
        return fn

    return decorate
