"""``bundle export``: a bundle as MATLAB ``.mat`` (for Simulink) or as JSON (for scripts).

Both formats hold the same nested structure, one level per group of the bundle path:

* ``bundle`` — the root attributes (``name``, ``version``, ``content_sha256``…) and ``source``, the
  exported file;
* ``rig.machine``, ``rig.conduit`` (with ``segment_length``, ``segment_diameter`` and the struct
  ``minor_losses``), ``rig.limits``;
* ``tables.<mode>.<runner>``, ``friction.<setup>.<runner>``, ``inertia.<setup>.<runner>``,
  ``dtc.<runner>``: every attribute and dataset of the group as a field;
* ``provenance`` — in ``.mat`` a struct of n×1 cell arrays (one per column), in JSON a list of
  row objects.

Tables are stored as the breakpoint vectors and table data of a Simulink n-D Lookup Table block,
rows along the first breakpoint vector. Each table group has a char field ``layout`` that says so:

* ``tables.<mode>.<runner>``: ``Ch``, ``eta`` are n_zeta × n_lambda, Breakpoints 1 = ``zeta``,
  Breakpoints 2 = ``lambda``. They are NaN outside each ζ line's measured λ range
  (``lambda_min``, ``lambda_max``). Simulink tables must not hold NaN, so ``Ch_filled`` and
  ``eta_filled`` are exported too: along each ζ line the end segments are continued linearly
  outside the measured range (and interior gaps, if any, are interpolated linearly in λ), the
  same filled table as rptcal's own runtime (:func:`rptcal.tables.fill.fill_lines`). Inside the
  stability limits they equal ``Ch``, ``eta``; outside them they are a finite guard only — the
  emulator keeps λ inside the limits (SPEC §6). ``usable_zeta``, ``usable_lambda_min``,
  ``usable_lambda_max`` are the stability limits as the runtime uses them, as 1-D tables over ζ
  exact with linear interpolation and clipping (:func:`rptcal.bundle.simulink_tables.
  usable_limits`): on a ζ line its range, between two lines the intersection of both.
* ``dtc.<runner>``: ``tau_setpoint`` is n_tau × n_omega with Breakpoints 1 = ``tau_target``,
  Breakpoints 2 = ``omega`` (use linear extrapolation, SPEC §4.3); the measured ``error`` is
  n_tau_set_meas × n_omega_meas with Breakpoints 1 = ``tau_set_meas``, Breakpoints 2 =
  ``omega_meas`` (NaN where a point was not measured).
* ``friction.emulator.<runner>``: 1-D tables, Breakpoints 1 = ``omega`` / ``omega_im`` /
  ``omega_pmsm`` / ``omega_fb`` with table data ``tau`` / ``tau_im`` / ``tau_pmsm`` / ``tau_fb``
  (linear inter- and extrapolation); ``tau_fb`` is eq. (9)'s τ_fb (``eq9_friction`` says which).

In ``.mat`` (v5, compressed; :func:`scipy.io.savemat`) vectors are row vectors, numbers are
doubles, booleans 0/1, text char arrays, lists of text cell arrays; names that are not MATLAB
identifiers are changed (``[^A-Za-z0-9_]`` → ``_``, an ``x`` in front of a leading non-letter).
In JSON, NaN and ±inf become ``null`` and names are kept.

Beside ``X.mat`` the export writes ``X_init.m`` (:mod:`rptcal.bundle.matlab_init`), a MATLAB
script that loads it and creates ``Simulink.Breakpoint`` and ``Simulink.LookupTable`` objects for
every table with units, descriptions and the extrapolation the runtime uses, and a struct of the
scalar parameters with units.
"""

from __future__ import annotations

import io
import json
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rptcal.bundle.layout import PROVENANCE, ROOT, split_group
from rptcal.bundle.schema import EMULATOR_TABLES
from rptcal.console import info
from rptcal.errors import BundleError, InputError
from rptcal.io.atomic import atomic_write_bytes, ensure_can_write
from rptcal.io.fragment import read_provenance
from rptcal.io.hdf5tree import Node, Tree, norm_path
from rptcal.tables.fill import empty_line, fill_lines

__all__ = ["FORMATS", "TABLE_LAYOUT", "DTC_LAYOUT", "FRICTION_LAYOUT", "filled_table",
           "hold_line_ends", "export_structure", "mat_variables", "mat_bytes", "write_mat",
           "json_text", "write_export"]

FORMATS = ("mat", "json")
TABLE_LAYOUT = ("Ch, eta, Ch_filled, eta_filled: n_zeta x n_lambda; rows = Breakpoints 1 = zeta, "
                "columns = Breakpoints 2 = lambda (Simulink 2-D Lookup Table, linear). Ch and eta "
                "are NaN outside each zeta line's measured lambda range [lambda_min, lambda_max]; "
                "Ch_filled and eta_filled continue each line's end segments linearly there (no "
                "NaN), as rptcal's runtime does. usable_lambda_min, usable_lambda_max over "
                "usable_zeta: the stability limits as the runtime uses them (on a zeta line its "
                "range, between lines the intersection), exact with linear interpolation and "
                "clipping.")
DTC_LAYOUT = ("tau_setpoint: n_tau x n_omega; rows = Breakpoints 1 = tau_target, columns = "
              "Breakpoints 2 = omega (linear interpolation and extrapolation). error: "
              "n_tau_set_meas x n_omega_meas; rows = tau_set_meas, columns = omega_meas.")
FRICTION_LAYOUT = ("1-D tables: Breakpoints 1 = omega, omega_im, omega_pmsm, omega_fb; table data "
                   "= tau, tau_im, tau_pmsm, tau_fb (linear interpolation and extrapolation); "
                   "tau_fb is the eq. (9) friction term (eq9_friction).")
_ROOT_FIELDS = ("schema", "schema_version", "name", "version", "created", "creator",
                "creator_version", "git_revision", "parent_sha256", "content_sha256")


def filled_table(table: np.ndarray, breakpoints: np.ndarray, where: str = "table") -> np.ndarray:
    """A 2-D table without NaN: each row's end segments continued linearly beyond its finite range.

    The rule of rptcal's runtime (:func:`rptcal.tables.fill.fill_lines`), so that a Simulink
    model of the export and ``rptcal emulate`` see the same table outside the stability limits.

    Parameters
    ----------
    table : numpy.ndarray
        n_rows × n_cols, NaN outside each row's valid range.
    breakpoints : numpy.ndarray
        The column breakpoints (n_cols), strictly increasing; interior gaps of a row are
        interpolated linearly in them.
    where : str
        Name for error messages.

    Returns
    -------
    numpy.ndarray
        The filled table (equal to ``table`` where it is finite).

    Raises
    ------
    BundleError
        If a row has no finite value.
    """
    i = empty_line(table)
    if i is not None:
        raise BundleError(f"{where}: line [{i}] has no finite value to fill from")
    return fill_lines(table, breakpoints)


#: The former name of :func:`filled_table` (the end values were held constant before rptcal
#: used the runtime's rule in the export too).
hold_line_ends = filled_table


def _root_struct(attrs: Mapping[str, Any], source: str) -> dict[str, Any]:
    out = {k: attrs[k] for k in _ROOT_FIELDS if k in attrs}
    out.update({k: v for k, v in attrs.items() if k not in out})
    out["source"] = source
    return out


def _group_fields(gp: str, node: Node) -> dict[str, Any]:
    fields: dict[str, Any] = {}
    for k, v in node.attrs.items():
        fields[k] = v
    for k, v in node.datasets.items():
        fields[k if k not in fields else f"{k}_data"] = np.asarray(v)
    parts = split_group(gp)
    if parts[0] == "tables" and len(parts) == 3 and {"Ch", "eta", "lambda"} <= node.datasets.keys():
        lam = np.asarray(node.datasets["lambda"], dtype=float)
        for name in ("Ch", "eta"):
            fields[f"{name}_filled"] = filled_table(node.datasets[name], lam, f"{gp} {name}")
        if {"zeta", "lambda_min", "lambda_max"} <= node.datasets.keys():
            from rptcal.bundle.simulink_tables import usable_limits

            bp, lo, hi = usable_limits(node.datasets["zeta"], node.datasets["lambda_min"],
                                       node.datasets["lambda_max"])
            fields.update(usable_zeta=bp, usable_lambda_min=lo, usable_lambda_max=hi)
        fields["layout"] = TABLE_LAYOUT
    elif parts[0] == "dtc" and len(parts) == 2:
        fields["layout"] = DTC_LAYOUT
    elif parts[:2] == ["friction", "emulator"] and len(parts) == 3 and \
            any(w in node.datasets for w, _ in EMULATOR_TABLES.values()):
        fields["layout"] = FRICTION_LAYOUT
    return fields


def export_structure(tree: Mapping[str, Node], source: str = "") -> dict[str, Any]:
    """The nested structure exported from a bundle tree (see the module docstring).

    Parameters
    ----------
    tree : dict
        A bundle tree.
    source : str
        The bundle file, stored as ``bundle.source``.

    Returns
    -------
    dict
        ``{"bundle": {...}, "rig": {...}, "tables": {...}, ..., "provenance": [row dicts]}``;
        values are numpy arrays, numbers, booleans and text.
    """
    tree = {norm_path(k): v for k, v in tree.items()}
    out: dict[str, Any] = {"bundle": _root_struct(tree.get(ROOT, Node()).attrs, source)}
    for gp in sorted(tree):
        if gp == ROOT or gp == PROVENANCE:
            continue
        d = out
        for part in split_group(gp):
            sub = d.get(part)
            if not isinstance(sub, dict):
                part = part if sub is None else f"{part}_group"
                sub = d.setdefault(part, {})
            d = sub
        d.update(_group_fields(gp, tree[gp]))
    prov = tree.get(PROVENANCE)
    if prov is not None:
        rows = read_provenance(prov)
        extra = [c for c in prov.datasets if c not in ("path", "sha256", "fragment", "command",
                                                       "creator_version")]
        out["provenance"] = []
        for i, r in enumerate(rows):
            row = {"path": r.path, "sha256": r.sha256, "fragment": r.fragment,
                   "command": r.command, "creator_version": r.creator_version}
            for c in extra:
                col = np.asarray(prov.datasets[c]).ravel()
                row[c] = str(col[i]) if i < col.size else ""
            out["provenance"].append(row)
    return out


# --------------------------------------------------------------------------------------------------
# MATLAB
# --------------------------------------------------------------------------------------------------


def _mat_name(name: str, taken: set[str]) -> str:
    s = re.sub(r"[^A-Za-z0-9_]", "_", str(name)) or "x"
    if not s[0].isalpha():
        s = "x" + s
    s = s[:63]
    base, n = s, 2
    while s in taken:
        suffix = f"_{n}"
        s = base[: 63 - len(suffix)] + suffix
        n += 1
    taken.add(s)
    return s


def _mat_value(v: Any) -> Any:
    if isinstance(v, Mapping):
        taken: set[str] = set()
        return {_mat_name(k, taken): _mat_value(x) for k, x in v.items()}
    if isinstance(v, bool | np.bool_):
        return np.bool_(v)
    if isinstance(v, str):
        return v
    if isinstance(v, list | tuple):
        if all(isinstance(x, str) for x in v):
            return np.array(list(v), dtype=object).reshape(-1, 1) if v else np.zeros((0, 1))
        return np.asarray(v, dtype=float)
    if isinstance(v, np.ndarray):
        if v.dtype.kind in ("O", "U", "S"):
            return np.array([str(x) for x in v.ravel()], dtype=object).reshape(v.shape)
        if v.dtype.kind in ("i", "u"):
            return v.astype(float)
        return v
    if isinstance(v, int | np.integer | float | np.floating):
        return float(v)
    return v


def _mat_provenance(rows: list[dict[str, str]]) -> dict[str, Any]:
    cols = list(rows[0]) if rows else ["path", "sha256", "fragment", "command", "creator_version"]
    taken: set[str] = set()
    return {_mat_name(c, taken): np.array([r.get(c, "") for r in rows], dtype=object)
            .reshape(-1, 1) for c in cols}


def mat_variables(structure: Mapping[str, Any]) -> dict[str, Any]:
    """The variables of the ``.mat`` file: the exported structure with MATLAB names and types."""
    taken: set[str] = set()
    variables: dict[str, Any] = {}
    for key, value in structure.items():
        if key == "provenance":
            variables[_mat_name(key, taken)] = _mat_provenance(value)
        else:
            variables[_mat_name(key, taken)] = _mat_value(value)
    return variables


def mat_bytes(structure: Mapping[str, Any], variables: Mapping[str, Any] | None = None) -> bytes:
    """The exported structure as the bytes of a MATLAB v5 ``.mat`` file (compressed)."""
    import scipy.io

    if variables is None:
        variables = mat_variables(structure)
    buf = io.BytesIO()
    scipy.io.savemat(buf, variables, do_compression=True, format="5", oned_as="row",
                     long_field_names=True)
    return buf.getvalue()


# --------------------------------------------------------------------------------------------------
# JSON
# --------------------------------------------------------------------------------------------------


def _json_value(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _json_value(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_value(x) for x in v]
    if isinstance(v, np.ndarray):
        if v.dtype.kind in ("O", "U", "S"):
            return np.vectorize(str, otypes=[object])(v).tolist() if v.size else v.tolist()
        return _json_value(v.tolist()) if v.ndim else _json_value(v[()])
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, complex | np.complexfloating):
        return [_json_value(v.real), _json_value(v.imag)]
    return v


def json_text(structure: Mapping[str, Any]) -> str:
    """The exported structure as JSON text (NaN and ±inf as ``null``)."""
    return json.dumps(_json_value(structure), indent=1, allow_nan=False) + "\n"


def write_export(tree: Tree, out: str | Path, fmt: str | None = None, *, force: bool = False,
                 source: str = "") -> tuple[Path, str]:
    """Write a bundle tree as ``.mat`` or JSON, atomically.

    Parameters
    ----------
    tree : dict
        A (validated) bundle tree.
    out : path
        Output file; refused if it exists unless ``force``.
    fmt : {"mat", "json", "c", "fmu"} or None
        The format; ``None`` takes it from the suffix of ``out``. ``"c"``: ``out`` is a folder of
        C99 sources of the emulator step (:func:`rptcal.codegen.c_export.write_c_sources`);
        ``"fmu"``: an FMI 2.0 co-simulation FMU (:func:`rptcal.codegen.fmu.write_fmu`).
    force : bool
        Overwrite an existing output.
    source : str
        The bundle file, recorded in the export.

    Returns
    -------
    (Path, str)
        The file written and its format.
    """
    out = Path(out)
    if fmt == "c":   # a folder of C99 sources of the step (rptcal.codegen, issue #17)
        from rptcal.bundle import Bundle
        from rptcal.codegen.c_export import write_c_sources

        write_c_sources(Bundle(source or "bundle", tree), out, force=force)
        return out, fmt
    if fmt == "fmu" or (fmt is None and out.suffix.lower() == ".fmu"):
        # an FMI 2.0 co-simulation FMU of the step (rptcal.codegen.fmu, issue #17); its
        # warnings (no compiler: a source FMU) are printed by write_fmu
        from rptcal.bundle import Bundle
        from rptcal.codegen.fmu import write_fmu

        path, _ = write_fmu(Bundle(source or "bundle", tree), out, force=force)
        return path, "fmu"
    if fmt is None:
        fmt = out.suffix.lower().lstrip(".")
        if fmt not in FORMATS:
            raise InputError(f"{out}: cannot tell the export format from the suffix "
                             f"'{out.suffix}' (give --format mat, json, c or fmu)")
    if fmt not in FORMATS:
        raise InputError(f"--format {fmt!r}: expected one of {', '.join((*FORMATS, 'c', 'fmu'))}")
    structure = export_structure(tree, source)
    if fmt == "mat":
        write_mat(out, structure, force=force)
        return out, fmt
    atomic_write_bytes(out, json_text(structure).encode("utf-8"), force=force)
    return out, fmt


def write_mat(out: str | Path, structure: Mapping[str, Any], *, force: bool = False) \
        -> tuple[Path, Path]:
    """Write the ``.mat`` export and its ``*_init.m`` script (:mod:`rptcal.bundle.matlab_init`).

    Both outputs are checked before either is written (refused if one exists unless ``force``);
    each is written atomically, and the script is removed again if the ``.mat`` cannot be written.

    Parameters
    ----------
    out : path
        The ``.mat`` file.
    structure : mapping
        :func:`export_structure` of the bundle.
    force : bool
        Overwrite existing outputs.

    Returns
    -------
    (Path, Path)
        The ``.mat`` file and the script.
    """
    from rptcal.bundle.matlab_init import init_script, init_script_path  # (mat exports only)

    out = Path(out)
    script = init_script_path(out)
    ensure_can_write(out, force)
    ensure_can_write(script, force)
    variables = mat_variables(structure)
    data = mat_bytes(structure, variables)
    text = init_script(variables, out.name, script_name=script.name)
    existed = script.exists()
    atomic_write_bytes(script, text.encode("ascii"), force=force)
    try:
        atomic_write_bytes(out, data, force=force)
    except BaseException:
        if not existed:
            script.unlink(missing_ok=True)
        raise
    info(f"wrote {script} (run it in MATLAB to create the Simulink lookup-table objects of "
         f"{out.name})")
    return out, script
