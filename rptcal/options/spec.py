"""The declaration of one command option: its flags, type, default, unit, help and check.

An options dataclass (:mod:`rptcal.options.stages`) declares each field with :func:`option`; from
the field's :class:`Spec` the command line (:mod:`rptcal.cli.builder`: the Typer parameter, same
flags, metavar, help and default), the project file (:mod:`rptcal.pipeline.project`: the key, with
the CLI's spelling, and its type check) and the validation (:func:`validate`: one line
``--flag …`` naming the option) are derived, so an option is declared once.

Only the standard library: the command line imports this module for ``rptcal --help``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rptcal.errors import InputError

__all__ = ["Spec", "option", "spec", "specs", "validate", "values"]


@dataclass(frozen=True)
class Spec:
    """What the command line, the project file and the checks know of one option.

    Parameters
    ----------
    flags : tuple of str
        The command-line flags (``("--zeta-tol",)``); the first long one names the option in
        messages.
    help : str
        The help text of ``rptcal <cmd> --help`` (units in brackets).
    annotation : type
        The option's type on the command line (``float | None``, ``list[Path] | None``…).
    kind : str
        Its type in a project file (:data:`rptcal.pipeline.project.KINDS`): ``real``, ``bool``,
        ``str``, ``choice``, ``path``, ``paths``, ``reals``, ``robust``, ``offset`` or ``whole``
        (an integer: ``--jobs``, ``--seed``; no project section takes one yet).
    unit : str
        Unit of the value (``"s"``, ``"rad/s"``, ``"N·m"``; empty: none).
    metavar, show_default, callback, min
        Passed to :func:`typer.Option` (``callback``: the command line's parse-time check, a usage
        error with exit code 2).
    check : callable, optional
        ``check(value)`` → the one-line error (naming the option as ``--flag``) or None.
    choices : tuple of str
        The values a ``choice`` accepts.
    cli, project : bool
        Whether the command line / a project file can set the option (False: Python API only,
        or implied by the project section).
    """

    flags: tuple[str, ...]
    help: str
    annotation: Any
    kind: str
    unit: str = ""
    metavar: str | None = None
    show_default: bool = True
    callback: Callable[[Any], Any] | None = None
    min: int | None = None
    check: Callable[[Any], str | None] | None = None
    choices: tuple[str, ...] = ()
    cli: bool = True
    project: bool = True


def option(default: Any, **kwargs: Any) -> Any:
    """A dataclass field with its :class:`Spec` (keyword arguments of :class:`Spec`).

    ``default`` :data:`dataclasses.MISSING` makes the option required.
    """
    return dataclasses.field(default=default, metadata={"spec": Spec(**kwargs)})


def spec(f: dataclasses.Field) -> Spec:
    """The :class:`Spec` of a field of an options dataclass."""
    return f.metadata["spec"]


def specs(cls: type) -> dict[str, tuple[dataclasses.Field, Spec]]:
    """``{name: (field, spec)}`` of an options dataclass, in declaration order."""
    return {f.name: (f, spec(f)) for f in dataclasses.fields(cls)}


def validate(obj: Any) -> None:
    """Check every field of an options dataclass in declaration order.

    Raises
    ------
    InputError
        The first bad value, one line naming the option (``--settle -1.0: expected …``).
    """
    for f in dataclasses.fields(obj):
        check = spec(f).check
        if check is not None and (msg := check(getattr(obj, f.name))) is not None:
            raise InputError(msg)


def values(obj: Any) -> dict[str, Any]:
    """Every field of an options dataclass as keyword arguments of its stage function."""
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
