"""Command-level functions of ``rptcal bundle build|inspect|validate|diff|export``.

Each calls :mod:`rptcal.bundle`, prints its human summary on stderr (:mod:`rptcal.console`) and
returns the ``--json`` summary; ``inspect``, ``validate`` and ``diff`` as a result object, a
mapping over that summary with ``.to_frame()`` (:mod:`rptcal.commands.bundle_results`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rptcal import bundle as _bundle
from rptcal.commands.bundle_results import DiffResult, InspectResult, ValidationResult
from rptcal.commands.outputs import check_outputs
from rptcal.console import info, warn
from rptcal.units import unit_of

__all__ = ["bundle_build", "bundle_inspect", "bundle_validate", "bundle_diff", "bundle_export"]


def _g(x: Any, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, int | float):
        return f"{x:.{digits}g}" if math.isfinite(x) else str(x)
    return str(x)


def bundle_build(fragments: Sequence[str | Path], *, rig: str | Path, name: str,
                 out_dir: str | Path, prefer: Sequence[str | Path] = (),
                 require_complete: bool = False) -> dict[str, Any]:
    """Merge fragments and the rig into ``OUT_DIR/NAME-vNNNN.h5`` (``rptcal bundle build``).

    The parameters are those of :func:`rptcal.bundle.build` (``out_dir``: its ``out_dir``); the
    notes of the merge and the written version are told on stderr.

    Returns
    -------
    dict
        ``path``, ``version``, ``content_sha256`` (SPEC §4).
    """
    result = _bundle.build(fragments, rig, name, out_dir, prefer=prefer,
                           require_complete=require_complete)
    for note in result.notes:
        info(note)
    parent = f", parent {result.parent_sha256[:12]}" if result.parent_sha256 else ""
    info(f"wrote {result.path} (version {result.version}, content_sha256 "
         f"{result.content_sha256[:12]}{parent}; {len(result.report.present)} of "
         f"{len(result.report.present) + len(result.report.missing)} stage groups)")
    return result.summary()


def _v(x: Any, digits: int = 4) -> str:
    """A value of ``bundle diff``: ``absent`` for a missing (None or NaN) value."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "absent"
    return _g(x, digits)


def _unit(name: str) -> str:
    """`` [unit]`` of a bundle item for human output ('' when dimensionless or unknown)."""
    u = unit_of(name)
    return f" [{u}]" if u not in (None, "1") else ""


def _pm(value: float, u: float) -> str:
    """``value ± u`` with ``u`` to 2 significant digits (1 when the second is 0) and ``value`` to
    the same decimal place (``0.5118 ± 0.0012``); 4 significant digits when ``u`` is not a
    positive number."""
    if not (isinstance(u, int | float) and math.isfinite(u) and u > 0.0
            and isinstance(value, int | float) and math.isfinite(value)):
        return f"{_g(value)} ± {_g(u, 2)}"
    d = max(0, 1 - math.floor(math.log10(u)))
    if d > 0 and f"{u:.{d}f}".endswith("0"):
        d -= 1
    return f"{value:.{d}f} ± {u:.{d}f}"


def _format_param(value: Any) -> str:
    if isinstance(value, dict) and "value" in value:
        return _pm(value["value"], value["std"])
    if isinstance(value, dict) and "shape" in value:
        return f"array {value['shape']}"
    if isinstance(value, list):
        return ", ".join(_g(v) for v in value)
    return _g(value)


def _format_dataset(name: str, d: dict[str, Any]) -> str:
    shape = "×".join(str(n) for n in d["shape"]) or "scalar"
    if d.get("min") is None:
        rng = "" if "n_finite" not in d else " (no finite value)"
    else:
        rng = f" {_g(d['min'])} … {_g(d['max'])}"
    nan = f", {d['n_nan']} NaN" if d.get("n_nan") else ""
    return f"{name} [{shape}]{rng}{nan}"


def bundle_inspect(path: str | Path) -> InspectResult:
    """A readable summary of a bundle (``rptcal bundle inspect``).

    Returns
    -------
    InspectResult
        A mapping over :func:`rptcal.bundle.inspect`; ``.to_frame()``: one row per parameter.
    """
    s = _bundle.inspect(path)
    info(f"bundle {s['path']}: {s['name']} version {s['version']} (schema {s['schema_version']})")
    info(f"  created {s['created']} by rptcal {s['creator_version']}"
         + (f", git {s['git_revision']}" if s.get("git_revision") else ""))
    info(f"  content_sha256 {s['content_sha256']} "
         f"({'ok' if s['hash_ok'] else 'MISMATCH: the file was modified'})")
    info(f"  parent_sha256  {s['parent_sha256'] or '(none: first version)'}")
    if s["rig"] is not None:
        for section, values in s["rig"].items():
            parts = []
            for k, v in values.items():
                if isinstance(v, dict):
                    parts.append(f"{k} {{" + ", ".join(f"{a} {_g(b)}" for a, b in v.items()) + "}")
                elif isinstance(v, list):
                    parts.append(f"{k} " + "; ".join(
                        ", ".join(f"{a} {_g(b)}" for a, b in seg.items()) if isinstance(seg, dict)
                        else _g(seg) for seg in v))
                else:
                    parts.append(f"{k} {_g(v)}{_unit(k)}")
            info(f"  rig.{section}: " + ", ".join(parts))
    for gp, g in s["groups"].items():
        params = ", ".join(f"{k} = {_format_param(v)}{_unit(k)}"
                           for k, v in g["parameters"].items())
        info(f"  {gp}: {params}" if params else f"  {gp}:")
        for name, d in g["datasets"].items():
            info(f"      {_format_dataset(name, d)}{_unit(name)}")
    if s["groups_missing"]:
        info(f"  absent: {', '.join(s['groups_missing'])}")
    for u in s["unresolved"]:
        info(f"  unresolved: {u}")
    info(f"  provenance: {len(s['provenance'])} rows")
    for row in s["provenance"]:
        role = f"{row.get('role', '')}: " if row.get("role") else ""
        frag = f" (fragment {row['fragment']})" if row.get("fragment") and \
            row.get("role") != "fragment" else ""
        info(f"      {role}{row.get('path', '')} sha256 {row.get('sha256', '')[:12]}{frag}")
    if not s["valid"]:
        warn(f"{s['path']}: fails validation: {s['errors'][0] if s['errors'] else 'hash'}")
    return InspectResult(s)


def bundle_validate(path: str | Path, *, require_complete: bool = False,
                    chain: bool = False) -> ValidationResult:
    """Check a bundle (``rptcal bundle validate``): hash, schema, layout, physics.

    The caller (the CLI) exits 1 with ``summary["error"]`` when ``summary["valid"]`` is false.
    With ``chain`` the parent chain is checked too (:func:`rptcal.bundle.validate_chain`), under
    ``summary["chain"]``; a break makes the bundle invalid, with the break as the error.

    Returns
    -------
    ValidationResult
        A mapping over :func:`rptcal.bundle.validate`, true when the bundle is valid;
        ``.to_frame()``: one row per error, warning, absent or unresolved group.
    """
    s = _bundle.validate(path, require_complete=require_complete)
    if chain:
        c = _bundle.validate_chain(path)
        s["chain"] = c
        s["warnings"] = [*s["warnings"], *c["warnings"]]
        if c["breaks"]:
            s["errors"] = [*s["errors"], *c["breaks"]]
            if s["valid"]:
                s["valid"], s["error"] = False, c["breaks"][0]
        elif s["valid"]:
            info(f"{path}: parent chain intact over {len(c['checked'])} version(s)"
                 + ("" if c["complete"] else " (the older versions are not beside it)"))
    for w in s["warnings"]:
        warn(w)
    if s["valid"]:
        info(f"{s['path']}: valid ({s['name']} version {s['version']}, schema "
             f"{s['schema_version']}, content_sha256 {str(s['content_sha256'])[:12]}; "
             f"{len(s['groups_present'])} of "
             f"{len(s['groups_present']) + len(s['groups_missing'])} stage groups"
             f"{'' if s['complete'] else ', incomplete'})")
        if s["groups_missing"]:
            info(f"  absent: {', '.join(s['groups_missing'])}")
        for u in s["unresolved"]:
            info(f"  unresolved: {u}")
    else:
        for e in s["errors"][1:]:
            info(f"  also: {e}")
    return ValidationResult(s)


def bundle_diff(a: str | Path, b: str | Path) -> DiffResult:
    """What changed from bundle ``a`` to bundle ``b`` (``rptcal bundle diff``).

    Returns
    -------
    DiffResult
        A mapping over :func:`rptcal.bundle.diff`, true when the bundles differ;
        ``.to_frame()``: one row per change.
    """
    d = _bundle.diff(a, b)
    for label in ("a", "b"):
        if not d["hash_ok"][label]:
            warn(f"{d[label]}: content hash mismatch (the file was modified after it was written)")
    if d["identical"]:
        info(f"{a} and {b}: identical content")
        return DiffResult(d)
    info(f"{a} → {b}" + (" (same content apart from created, version, parent)"
                          if d["same_content"] else ""))
    for k, v in d["bundle"].items():
        info(f"  {k}: {_v(v['old'])} → {_v(v['new'])}")
    for p in d["parameters"]:
        rel = f" ({p['rel_change'] * 100:+.3g} %)" if p.get("rel_change") is not None else ""
        info(f"  {p['group']} {p['name']}: {_v(p['old'], 6)} → {_v(p['new'], 6)}"
             f"{_unit(p['name'])}{rel}")
    for t in d["tables"]:
        where = f"  {t['group']} {t['name']}"
        if t["shape_changed"]:
            info(f"{where}: shape {t['shape_old']} → {t['shape_new']}")
        elif t["max_abs_change"] is not None:
            nan = ""
            if t["n_became_nan"] or t["n_became_finite"]:
                nan = f"; {t['n_became_nan']} became NaN, {t['n_became_finite']} became finite"
            info(f"{where}: max |Δ| {_g(t['max_abs_change'])} at {t['at']} "
                 f"({_v(t['old'], 6)} → {_v(t['new'], 6)}), {t['n_changed']} element(s) "
                 f"changed{nan}")
        else:
            info(f"{where}: {t['n_changed']} element(s) changed")
    for item in d["added"]:
        info(f"  added: {item}")
    for item in d["removed"]:
        info(f"  removed: {item}")
    for r in d["provenance"]["added"]:
        info(f"  new input: {r['path']} ({r['sha256'][:12]})")
    for r in d["provenance"]["removed"]:
        info(f"  input gone: {r['path']} ({r['sha256'][:12]})")
    return DiffResult(d)


def bundle_export(path: str | Path, out: str | Path, fmt: str | None = None, *,
                  force: bool = False) -> dict[str, Any]:
    """Export a bundle as ``.mat``, JSON, C99 sources of the step or an FMI 2.0 FMU
    (``rptcal bundle export``).

    The output is checked first (:func:`rptcal.commands.outputs.check_outputs`): never the bundle
    itself nor another bundle version, and a suffix that matches the format. With ``fmt="c"`` the
    output is a folder (:func:`rptcal.codegen.c_export.check_c_output`, which applies
    :func:`rptcal.commands.outputs.check_output_folder`).

    Returns
    -------
    dict
        :func:`rptcal.bundle.export`.
    """
    suffixes = {"mat": (".mat",), "json": (".json",), "fmu": (".fmu",)}
    if fmt == "c":   # a folder of C sources (rptcal.codegen)
        from rptcal.codegen.c_export import check_c_output

        check_c_output(out, path, force=force)
    elif fmt in suffixes:
        written = {"mat": "a MATLAB .mat export", "json": "a JSON export", "fmu": "an FMU"}[fmt]
        check_outputs(out, None, force, [path], suffixes=suffixes[fmt], written=written)
    else:  # the format comes from the suffix (bundle.export says when it cannot)
        check_outputs(out, None, force, [path])
    s = _bundle.export(path, out, fmt, force=force)
    info(f"wrote {s['path']} ({s['format']}) from {s['bundle']}")
    return s
