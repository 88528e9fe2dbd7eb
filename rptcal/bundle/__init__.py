"""The parameter bundle (SPEC §5): build, load, inspect, validate, diff and export.

A bundle ``NAME-vNNNN.h5`` is one immutable, content-hashed HDF5 file with everything the emulator
runtime needs: the rig, the C_h/η tables, friction, inertia and the DTC map, and the provenance of
every input. See docs/bundle-schema.md for the layout and the exact hash definition.

>>> b = load("build/calib-v0003.h5")                  # doctest: +SKIP
>>> b.inertia["emulator"][1].attrs["J"]               # doctest: +SKIP
1.46

The group paths are those of :mod:`rptcal.bundle.layout`; the typed accessors ``.tables``,
``.friction``, ``.inertia``, ``.dtc`` and ``.rig`` read them through its readers.
"""

from __future__ import annotations

import functools
import numbers
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rptcal.bundle.build import BuildResult
from rptcal.bundle.build import build as _build
from rptcal.bundle.canonical import content_hash
from rptcal.bundle.diff import diff_trees
from rptcal.bundle.export import write_export
from rptcal.bundle.layout import (
    PROVENANCE,
    ROOT,
    DTCGroup,
    FrictionGroup,
    InertiaGroup,
    is_stage_group,
    read_dtc,
    read_friction,
    read_inertia,
    read_tables,
)
from rptcal.bundle.schema import (
    SCHEMA,
    SCHEMA_VERSION,
    check_content,
    check_root,
    problems_message,
    rig_from_bundle,
)
from rptcal.conventions import SETUPS
from rptcal.errors import BundleError
from rptcal.io.fragment import read_provenance
from rptcal.io.hdf5tree import Node, Tree, norm_path, read_tree
from rptcal.provenance import ProvenanceRow
from rptcal.rig import Rig

__all__ = [
    "SCHEMA",
    "SCHEMA_VERSION",
    "Bundle",
    "BuildResult",
    "build",
    "load",
    "inspect",
    "validate",
    "validate_chain",
    "diff",
    "export",
    "content_hash",
    "rig_from_bundle",
]


class Bundle:
    """A loaded, verified parameter bundle.

    Attributes
    ----------
    path : Path
        The bundle file.
    tree : dict
        ``{group path: Node}`` of every group (``Node.attrs``, ``Node.datasets``).
    """

    def __init__(self, path: str | Path, tree: Tree) -> None:
        self.path = Path(path)
        self.tree = {norm_path(k): v for k, v in tree.items()}

    def __repr__(self) -> str:
        return (f"Bundle({str(self.path)!r}, name={self.name!r}, version={self.version}, "
                f"content_sha256={self.content_sha256[:12]!r}…)")

    @property
    def attrs(self) -> dict[str, Any]:
        """The root attributes (``name``, ``version``, ``created``, ``content_sha256``…)."""
        return self.tree[ROOT].attrs

    @property
    def name(self) -> str:
        """The bundle name."""
        return str(self.attrs.get("name", ""))

    @property
    def version(self) -> int:
        """The version N."""
        return int(self.attrs.get("version", 0))

    @property
    def content_sha256(self) -> str:
        """The content hash."""
        return str(self.attrs.get("content_sha256", ""))

    @property
    def parent_sha256(self) -> str:
        """The content hash of version N − 1 (``""`` for version 1)."""
        return str(self.attrs.get("parent_sha256", ""))

    @functools.cached_property
    def rig(self) -> Rig:
        """The rig stored in ``/rig``."""
        return rig_from_bundle(self.tree, source=str(self.path))

    @functools.cached_property
    def tables(self):
        """The C_h, η tables of both modes (:class:`~rptcal.tables.TableSet`; BundleError if
        the bundle holds none or an invalid one)."""
        return read_tables(self.tree, source=str(self.path))

    @functools.cached_property
    def friction(self) -> dict[str, dict[int, FrictionGroup]]:
        """The friction groups: ``{setup: {runner number: FrictionGroup}}`` (the ones present)."""
        return {s: read_friction(self.tree, s) for s in SETUPS}

    @functools.cached_property
    def inertia(self) -> dict[str, dict[int, InertiaGroup]]:
        """The inertia groups: ``{setup: {runner number: InertiaGroup}}`` (the ones present)."""
        return {s: read_inertia(self.tree, s) for s in SETUPS}

    @functools.cached_property
    def dtc(self) -> dict[int, DTCGroup]:
        """The DTC groups: ``{runner number: DTCGroup}`` (the ones present)."""
        return read_dtc(self.tree)

    @property
    def provenance(self) -> list[ProvenanceRow]:
        """The rows of ``/provenance``."""
        return read_provenance(self.tree.get(PROVENANCE))

    def has(self, path: str) -> bool:
        """True if the bundle holds the group ``path`` (e.g. ``/dtc/runner1``)."""
        return norm_path(path) in self.tree

    def group(self, path: str) -> Node:
        """The group ``path``; BundleError naming the bundle and the group if absent."""
        key = norm_path(path)
        if key not in self.tree:
            raise BundleError(f"{self.path}: no group {key}")
        return self.tree[key]


def _read(path: str | Path) -> tuple[Tree, list[str]]:
    """The tree of a bundle file and the problems of its root (schema name first)."""
    tree = read_tree(path)
    tree.setdefault(ROOT, Node())
    return tree, check_root(tree[ROOT].attrs)


def _foreign_objects(path: str | Path) -> list[str]:
    """Objects in the file that the tree (and so the hash) does not cover.

    Every link, in the order of ``visititems_links``, through HDF5's link and object
    information: soft and external links, named datatypes, and dataset attributes other than the
    derived table labels (:func:`rptcal.bundle.layout.labels.foreign_objects`).
    """
    from rptcal.bundle.layout.labels import foreign_objects

    return foreign_objects(path)


def load(path: str | Path, *, check: bool = True) -> Bundle:
    """Load a bundle for use, refusing anything not exactly as written.

    Parameters
    ----------
    path : path
        The bundle file.
    check : bool
        Also run the layout and physics checks of SPEC §5 (as ``bundle validate`` does).

    Returns
    -------
    Bundle

    Raises
    ------
    InputError
        The file is missing or not HDF5.
    BundleError
        Not an rptcal bundle (schema name), an unknown schema major version, a content hash
        that does not match (the file was modified), or, with ``check``, a failed check.
    """
    tree, problems = _read(path)
    if problems and (problems[0].startswith("not an rptcal bundle")
                     or "schema version" in problems[0]):
        raise BundleError(f"{path}: {problems[0]}")
    stored = tree[ROOT].attrs.get("content_sha256")
    computed = content_hash(tree)
    if stored != computed:
        raise BundleError(f"{path}: content hash mismatch (stored {str(stored)[:16]}…, computed "
                          f"{computed[:16]}…): the file was modified after it was written")
    if check:
        problems += _foreign_objects(path) + check_content(tree).errors
        if problems:
            raise BundleError(problems_message(str(path), problems))
    return Bundle(path, tree)


def validate(path: str | Path, *, require_complete: bool = False) -> dict[str, Any]:
    """Check a bundle: content hash, schema, layout and the physics of SPEC §5.

    Parameters
    ----------
    path : path
        The bundle file.
    require_complete : bool
        Count an incomplete bundle (a stage group absent, eq. 9's τ_fb unresolved) as invalid.

    Returns
    -------
    dict
        ``path``, ``valid``, ``error`` (one line, ``""`` if valid), ``errors``, ``warnings``,
        ``hash_ok``, ``content_sha256`` (stored), ``computed_sha256``, ``schema``,
        ``schema_version``, ``name``, ``version``, ``groups_present``, ``groups_missing``,
        ``unresolved``, ``complete``.

    Raises
    ------
    InputError
        The file is missing or not HDF5.
    """
    tree, root_problems = _read(path)
    attrs = tree[ROOT].attrs
    stored = attrs.get("content_sha256")
    computed = content_hash(tree)
    errors: list[str] = []
    hash_ok = stored == computed
    if not hash_ok:
        errors.append(f"content hash mismatch (stored {str(stored)[:16]}…, computed "
                      f"{computed[:16]}…): the file was modified after it was written")
    errors += root_problems
    errors += _foreign_objects(path)
    rep = check_content(tree)
    errors += rep.errors
    if require_complete and not rep.complete:
        errors += [f"incomplete (--require-complete): {g} missing" for g in rep.missing]
        errors += [f"incomplete (--require-complete): {u}" for u in rep.unresolved]
    return {
        "path": str(path),
        "valid": not errors,
        "error": problems_message(str(path), errors) if errors else "",
        "errors": errors,
        "warnings": rep.warnings,
        "hash_ok": hash_ok,
        "content_sha256": stored,
        "computed_sha256": computed,
        "schema": attrs.get("schema"),
        "schema_version": attrs.get("schema_version"),
        "name": attrs.get("name"),
        "version": attrs.get("version"),
        "groups_present": rep.present,
        "groups_missing": rep.missing,
        "unresolved": rep.unresolved,
        "complete": rep.complete,
    }


def _chain_attrs(path: Path) -> tuple[dict[str, Any], str]:
    """Root attributes of a bundle file and its recomputed content hash."""
    tree, _ = _read(path)
    return dict(tree[ROOT].attrs), content_hash(tree)


def validate_chain(path: str | Path) -> dict[str, Any]:
    """Check the parent chain of a bundle where its earlier versions lie beside it.

    Going down from the bundle (version N), each version's ``parent_sha256`` must equal the
    ``content_sha256`` of version N − 1 in the same folder (``NAME-v{N-1:04d}.h5``), that
    version must hold its own name and number and pass its content hash, and version 1 must have
    no parent. The walk stops where a version is not beside it (a warning, not a break).

    Parameters
    ----------
    path : path
        The bundle file.

    Returns
    -------
    dict
        ``checked`` (the files walked, newest first), ``breaks`` (one line each, naming both
        files), ``warnings``, ``complete`` (the walk reached version 1), ``valid``.

    Raises
    ------
    InputError
        The file is missing or not HDF5.
    """
    from rptcal.bundle.build import existing_versions

    child = Path(path)
    attrs, _ = _chain_attrs(child)
    name, version = attrs.get("name"), attrs.get("version")
    breaks: list[str] = []
    warnings: list[str] = []
    checked = [str(child)]
    if not isinstance(name, str) or not isinstance(version, numbers.Integral):
        breaks.append(f"{child}: no bundle name and version in the root attributes; cannot "
                      "follow its parent chain")
        return {"checked": checked, "breaks": breaks, "warnings": warnings, "complete": False,
                "valid": False}
    versions = existing_versions(child.parent, name)
    v = int(version)
    while v > 1:
        parent = versions.get(v - 1)
        if parent is None:
            warnings.append(f"{child}: version {v - 1} of {name} ({name}-v{v - 1:04d}.h5) is not "
                            f"beside it; the chain is checked down to version {v}")
            break
        p_attrs, p_computed = _chain_attrs(parent)
        checked.append(str(parent))
        p_stored = str(p_attrs.get("content_sha256", ""))
        if p_attrs.get("name") != name or p_attrs.get("version") != v - 1:
            breaks.append(f"{parent}: holds bundle {p_attrs.get('name')!r} version "
                          f"{p_attrs.get('version')!r}, not {name!r} version {v - 1} (the "
                          f"parent of {child})")
        elif p_stored != p_computed:
            breaks.append(f"{parent}: content hash mismatch (the file was modified after it "
                          f"was written), so it is not the parent of {child}")
        child_parent = str(attrs.get("parent_sha256", ""))
        if child_parent != p_stored:
            breaks.append(f"{child}: parent_sha256 {child_parent[:16] or '(empty)'}… is not the "
                          f"content_sha256 {p_stored[:16]}… of {parent}: the chain is broken")
        child, attrs, v = parent, p_attrs, v - 1
    complete = v == 1
    if complete and str(attrs.get("parent_sha256", "")):
        breaks.append(f"{child}: version 1 has a parent_sha256 "
                      f"({str(attrs['parent_sha256'])[:16]}…); the chain is broken")
    return {"checked": checked, "breaks": breaks, "warnings": warnings, "complete": complete,
            "valid": not breaks}


def _value_summary(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return _array_summary(v)
    if isinstance(v, np.generic):
        return v.item()
    return v


def _array_summary(a: Any) -> dict[str, Any]:
    arr = np.asarray(a)
    out: dict[str, Any] = {"shape": list(arr.shape), "dtype": str(arr.dtype)}
    if arr.dtype.kind in "biuf":
        f = arr.astype(float)
        fin = np.isfinite(f)
        out["n_finite"] = int(fin.sum())
        out["n_nan"] = int(np.isnan(f).sum())
        out["min"] = float(f[fin].min()) if fin.any() else None
        out["max"] = float(f[fin].max()) if fin.any() else None
    return out


def _group_summary(node: Node) -> dict[str, Any]:
    params: dict[str, Any] = {}
    for k, v in node.attrs.items():
        # the standard uncertainty ``<name>_u`` (else the standard error ``<name>_std``) goes
        # with its value; a ``_std`` beside a ``_u`` (a sample spread) stays a parameter
        if k.endswith("_u") and k[:-2] in node.attrs:
            continue
        if k.endswith("_std") and k[:-4] in node.attrs and f"{k[:-4]}_u" not in node.attrs:
            continue
        std = node.attrs.get(f"{k}_u", node.attrs.get(f"{k}_std"))
        if isinstance(v, numbers.Real) and not isinstance(v, bool) and std is not None:
            params[k] = {"value": float(v), "std": float(std)}
        else:
            params[k] = _value_summary(v)
    return {"parameters": params,
            "datasets": {k: _array_summary(v) for k, v in node.datasets.items()}}


def inspect(path: str | Path) -> dict[str, Any]:
    """A summary of a bundle: parameters with uncertainties, table sizes and ranges, provenance.

    Works on a bundle that fails its checks too (``hash_ok`` and ``valid`` say so).

    Parameters
    ----------
    path : path
        The bundle file.

    Returns
    -------
    dict
        ``path``, the root attributes (``name``, ``version``, ``created``, ``schema_version``,
        ``creator_version``, ``git_revision``, ``content_sha256``, ``parent_sha256``),
        ``hash_ok``, ``valid``, ``rig`` (as the rig file's tables, or ``None`` if invalid),
        ``groups`` (``{group: {"parameters": {name: value or {"value", "std"}}, "datasets":
        ...}}``; ``std`` is the standard uncertainty ``<name>_u`` where the group has one, else
        the standard error ``<name>_std``; ``{"datasets":
        {name: {shape, dtype, n_finite, n_nan, min, max}}}}`` for every stage group),
        ``groups_missing`` and ``provenance`` (row dicts).

    Raises
    ------
    InputError
        The file is missing or not HDF5.
    BundleError
        The file is not an rptcal bundle.
    """
    tree, problems = _read(path)
    if problems and problems[0].startswith("not an rptcal bundle"):
        raise BundleError(f"{path}: {problems[0]}")
    attrs = tree[ROOT].attrs
    hash_ok = attrs.get("content_sha256") == content_hash(tree)
    rep = check_content(tree)
    try:
        rig: dict | None = rig_from_bundle(tree, source=str(path)).to_dict()
    except BundleError:
        rig = None
    groups = {gp: _group_summary(node) for gp, node in sorted(tree.items())
              if is_stage_group(gp) and (node.attrs or node.datasets)}
    cols = tree.get(PROVENANCE, Node()).datasets
    n = max((np.asarray(c).size for c in cols.values()), default=0)
    prov = [{k: str(np.asarray(c).ravel()[i]) if i < np.asarray(c).size else ""
             for k, c in cols.items()} for i in range(n)]
    out = {"path": str(path)}
    out.update({k: _value_summary(attrs.get(k)) for k in (
        "name", "version", "created", "schema_version", "creator_version", "git_revision",
        "content_sha256", "parent_sha256")})
    out.update({"hash_ok": hash_ok, "valid": hash_ok and not problems and not rep.errors,
                "errors": problems + rep.errors, "rig": rig, "groups": groups,
                "groups_missing": rep.missing, "unresolved": rep.unresolved, "provenance": prov})
    return out


def diff(a: str | Path, b: str | Path) -> dict[str, Any]:
    """What changed from bundle ``a`` to bundle ``b`` (see :mod:`rptcal.bundle.diff`).

    Both files must be rptcal bundles; a bundle that fails its content hash is compared all the
    same (``hash_ok`` says which one).

    Returns
    -------
    dict
        ``a``, ``b``, ``hash_ok`` (``{"a": bool, "b": bool}``) and the keys of
        :func:`rptcal.bundle.diff.diff_trees`.
    """
    trees, ok = [], {}
    for label, p in (("a", a), ("b", b)):
        tree, problems = _read(p)
        if problems and problems[0].startswith("not an rptcal bundle"):
            raise BundleError(f"{p}: {problems[0]}")
        ok[label] = tree[ROOT].attrs.get("content_sha256") == content_hash(tree)
        trees.append(tree)
    return {"a": str(a), "b": str(b), "hash_ok": ok, **diff_trees(*trees)}


def export(path: str | Path, out: str | Path, fmt: str | None = None, *,
           force: bool = False) -> dict[str, Any]:
    """Export a bundle as MATLAB ``.mat`` or JSON (see :mod:`rptcal.bundle.export`).

    The bundle is loaded with :func:`load` first, so an invalid bundle is never exported.

    Parameters
    ----------
    path : path
        The bundle file.
    out : path
        The output file (atomic; refused if it exists unless ``force``).
    fmt : {"mat", "json"} or None
        The format; ``None`` takes it from the suffix of ``out``.
    force : bool
        Overwrite an existing output.

    Returns
    -------
    dict
        ``path`` (the output), ``format``, ``bundle`` (the input), ``content_sha256``.
    """
    bundle = load(path)
    written, fmt_used = write_export(bundle.tree, out, fmt, force=force, source=str(path))
    return {"path": str(written), "format": fmt_used, "bundle": str(path),
            "content_sha256": bundle.content_sha256}


def build(fragments: Sequence[str | Path], rig: str | Path, name: str, out_dir: str | Path, *,
          prefer: Sequence[str | Path] = (), require_complete: bool = False) -> BuildResult:
    """Merge fragments and the rig into the next bundle version (see :mod:`rptcal.bundle.build`).

    Parameters
    ----------
    fragments : sequence of path
        Stage fragments.
    rig : path
        The rig file.
    name : str
        Bundle name (file ``DIR/NAME-vNNNN.h5``).
    out_dir : path
        Folder of the versions.
    prefer : sequence of path
        Fragments whose values win conflicts.
    require_complete : bool
        Fail unless every stage group is present and resolved.

    Returns
    -------
    BuildResult
        ``.path``, ``.version``, ``.content_sha256``, ``.summary()`` …
    """
    return _build(fragments, rig, name, out_dir, prefer=prefer,
                  require_complete=require_complete)

