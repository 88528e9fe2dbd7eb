"""The ``X_init.m`` beside a ``.mat`` export: Simulink lookup-table objects for every table.

``rptcal bundle export B --format mat -o X.mat`` writes ``X_init.m`` beside ``X.mat`` (the stem
made a MATLAB identifier: ``rig-v0001.mat`` → ``rig_v0001_init.m``). Run in MATLAB, the script

1. loads ``X.mat`` from its own folder into ``rptcal_data`` and checks that it is the bundle the
   script was written for (``content_sha256``) and that every array it uses has the size it had;
2. creates a ``Simulink.Breakpoint`` object for every breakpoint vector and a
   ``Simulink.LookupTable`` object (explicit breakpoint values) for every table of
   :func:`rptcal.bundle.simulink_tables.catalogue`, with ``Unit`` (SI, Simulink's syntax),
   ``FieldName`` and ``Description`` on the table and on each breakpoint set;
3. creates the struct ``rptcal_lookup`` with, per table object, the n-D Lookup Table block
   settings that reproduce rptcal's runtime (``InterpMethod``, ``ExtrapMethod``), whether the
   table must be mirrored for a negative speed (``Odd``), its breakpoint objects and the runtime
   quantity on each axis (``Inputs``);
4. creates the struct ``rptcal_params`` of the scalar parameters, each a struct with ``Value``,
   ``Unit`` and ``Description`` (the fields of a ``Simulink.Parameter``), per runner under
   ``runner1``, ``runner2``; and ``rptcal_bundle``, the bundle's name, version and hashes.

Without Simulink (``exist('Simulink.LookupTable', 'class')`` is not 8, e.g. in GNU Octave) the
objects are plain structs with the same fields, so the data can be used and checked anywhere.
The script is ASCII and runs in MATLAB and in Octave.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rptcal.bundle.simulink_tables import (
    INTERP,
    Axis,
    Lookup,
    Parameter,
    catalogue,
    simulink_unit,
)

__all__ = ["init_script_path", "init_script", "DATA_VARIABLE"]

#: The MATLAB variable the script loads the ``.mat`` into.
DATA_VARIABLE = "rptcal_data"
_MAX_NAME = 63


def init_script_path(mat_path: str | Path) -> Path:
    """The ``*_init.m`` beside a ``.mat`` export (its stem made a MATLAB identifier).

    Parameters
    ----------
    mat_path : path
        The ``.mat`` file.

    Returns
    -------
    Path
        ``DIR/<stem>_init.m``, ``[^A-Za-z0-9_]`` → ``_``, ``x`` before a leading non-letter, at
        most 63 characters before ``.m``.
    """
    p = Path(mat_path)
    stem = re.sub(r"[^A-Za-z0-9_]", "_", p.stem) or "x"
    if not stem[0].isalpha():
        stem = "x" + stem
    return p.with_name(f"{stem[:_MAX_NAME - 5]}_init.m")


def _q(text: str) -> str:
    """A MATLAB char literal (ASCII; quotes doubled)."""
    ascii_text = text.encode("ascii", "replace").decode("ascii")
    return "'" + ascii_text.replace("'", "''") + "'"


def _ref(path: Sequence[str]) -> str:
    return ".".join((DATA_VARIABLE, *path))


def _size(shape: Sequence[int]) -> str:
    return "[" + " ".join(str(int(n)) for n in shape) + "]"


def _object(name: str, cls: str) -> str:
    return f"if rptcal_simulink, {name} = {cls}; else, {name} = struct(); end"


def _axis_lines(a: Axis) -> list[str]:
    p = f"{a.name}.Breakpoints"
    return [f"% {a.name}: {a.description} [{simulink_unit(a.unit)}]",
            _object(a.name, "Simulink.Breakpoint"),
            f"{p}.Value = {_ref(a.source)};",
            f"{p}.Unit = {_q(simulink_unit(a.unit))};",
            f"{p}.FieldName = {_q(a.field)};",
            f"{p}.Description = {_q(a.description)};"]


def _lookup_lines(t: Lookup) -> list[str]:
    lines = [f"% {t.name}: {t.description} [{simulink_unit(t.unit)}]",
             _object(t.name, "Simulink.LookupTable"),
             f"{t.name}.BreakpointsSpecification = 'Explicit values';",
             f"{t.name}.Table.Value = {_ref(t.source)};",
             f"{t.name}.Table.Unit = {_q(simulink_unit(t.unit))};",
             f"{t.name}.Table.FieldName = {_q(t.field)};",
             f"{t.name}.Table.Description = {_q(t.description)};"]
    for k, a in enumerate(t.axes, start=1):
        p = f"{t.name}.Breakpoints({k})"
        lines += [f"{p}.Value = {_ref(a.source)};",
                  f"{p}.Unit = {_q(simulink_unit(a.unit))};",
                  f"{p}.FieldName = {_q(a.field)};",
                  f"{p}.Description = {_q(a.description)};"]
    cells = lambda items: "{{" + ", ".join(_q(s) for s in items) + "}}"  # noqa: E731
    lines.append(f"rptcal_lookup.{t.name} = struct('InterpMethod', {_q(INTERP)}, "
                 f"'ExtrapMethod', {_q(t.extrap)}, 'Odd', {'true' if t.odd else 'false'}, "
                 f"'Breakpoints', {cells(a.name for a in t.axes)}, "
                 f"'Inputs', {cells(t.inputs)});")
    return lines


def _parameter_lines(p: Parameter) -> list[str]:
    target = ".".join(("rptcal_params", *p.path))
    return [f"{target} = struct('Value', {_ref(p.source)}, 'Unit', {_q(simulink_unit(p.unit))}, "
            f"'Description', {_q(p.description)});"]


def _check_lines(refs: Mapping[tuple[str, ...], tuple[tuple[int, ...] | None, bool]],
                 mat_name: str) -> list[str]:
    out = []
    for path, (shape, text) in refs.items():
        ref = _ref(path)
        where = _q(f"{mat_name}: {'.'.join(path)}")
        if text:
            out.append(f"assert(ischar({ref}), 'rptcal:init', '%s is not text (the .mat does "
                       f"not match this script)', {where});")
        else:
            out.append(f"assert(isequal(size({ref}), {_size(shape or (1, 1))}), 'rptcal:init', "
                       f"'%s is not {'x'.join(str(n) for n in shape or (1, 1))} (the .mat does not "
                       f"match this script)', {where});")
    return out


def _references(lookups: Sequence[Lookup], params: Sequence[Parameter]) \
        -> dict[tuple[str, ...], tuple[tuple[int, ...] | None, bool]]:
    refs: dict[tuple[str, ...], tuple[tuple[int, ...] | None, bool]] = {}
    for t in lookups:
        for a in t.axes:
            refs.setdefault(a.source, ((1, a.size), False))
        refs.setdefault(t.source, ((1, t.shape[0]) if len(t.shape) == 1 else t.shape, False))
    for p in params:
        refs.setdefault(p.source, (p.shape, p.text))
    return refs


def init_script(variables: Mapping[str, Any], mat_name: str, *, script_name: str = "") -> str:
    """The text of the ``*_init.m`` script for an exported ``.mat`` (see the module docstring).

    Parameters
    ----------
    variables : mapping
        The ``.mat`` variables (:func:`rptcal.bundle.export.mat_variables`).
    mat_name : str
        The ``.mat`` file name, looked for in the script's own folder (then in the current one).
    script_name : str
        The script's file name, for its header.

    Returns
    -------
    str
        ASCII MATLAB source.
    """
    lookups, params = catalogue(variables)
    bundle = variables.get("bundle", {}) if isinstance(variables.get("bundle"), Mapping) else {}
    sha = str(bundle.get("content_sha256", ""))
    version = bundle.get("version", "?")
    version = f"{float(version):g}" if isinstance(version, int | float) else str(version)
    title = f"bundle {bundle.get('name', '?')} version {version} (content_sha256 {sha[:16]}...)"
    axes: dict[str, Axis] = {}
    for t in lookups:
        for a in t.axes:
            axes.setdefault(a.name, a)
    lines = [
        f"% {script_name or 'init script'} -- written by rptcal for {mat_name}, {title}.",
        "% Creates Simulink.Breakpoint and Simulink.LookupTable objects for every table of the",
        "% bundle, the struct rptcal_lookup (per table the n-D Lookup Table block settings that",
        "% reproduce rptcal's runtime: InterpMethod, ExtrapMethod; Odd = mirror the table for a",
        "% negative speed: -table(-u) for friction (0 at omega = 0), -table(-tau, -omega) for",
        "% the DTC map), the struct rptcal_params (Value, Unit, Description per parameter) and",
        "% rptcal_bundle. In an n-D Lookup Table block: Data specification 'Lookup table",
        "% object', the object's name, and InterpMethod/ExtrapMethod from rptcal_lookup.",
        "% Breakpoints 1 are the rows of the table data. Units are SI.",
        "% Without Simulink (e.g. GNU Octave) the objects are structs with the same fields.",
        "% Generated file: do not edit; export the bundle again instead.",
        "",
        f"rptcal_mat = fullfile(fileparts(mfilename('fullpath')), {_q(mat_name)});",
        f"if ~exist(rptcal_mat, 'file'), rptcal_mat = {_q(mat_name)}; end",
        f"{DATA_VARIABLE} = load(rptcal_mat);",
        f"if ~strcmp({DATA_VARIABLE}.bundle.content_sha256, {_q(sha)})",
        f"  error('rptcal:init', '%s holds another bundle than the one this script was written "
        f"for ({sha[:16]}...)', rptcal_mat);",
        "end",
        *_check_lines(_references(lookups, params), mat_name),
        "rptcal_simulink = exist('Simulink.LookupTable', 'class') == 8;",
        "rptcal_lookup = struct();",
        "rptcal_params = struct();",
        f"rptcal_bundle = {DATA_VARIABLE}.bundle;",
        "",
        "% --- breakpoint sets (for Prelookup blocks) ---",
    ]
    for a in axes.values():
        lines += _axis_lines(a)
    lines += ["", "% --- lookup tables (for n-D Lookup Table blocks) ---"]
    for t in lookups:
        lines += _lookup_lines(t)
    lines += ["", "% --- parameters ---"]
    for p in params:
        lines += _parameter_lines(p)
    lines += ["", "clear rptcal_mat", ""]
    text = "\n".join(lines)
    return text.encode("ascii", "replace").decode("ascii")
