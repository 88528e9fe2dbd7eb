"""Stage fragments: HDF5 files with the bundle layout (SPEC §5) of one stage plus provenance.

Layout of a fragment::

    /            attrs schema="rptcal.fragment", schema_version, kind, created, creator,
                       creator_version, command, options (JSON text)
    /<groups>    the stage's own groups exactly as in the bundle (e.g. /tables/pump/runner1)
    /provenance  datasets path, sha256, fragment, command, creator_version (one row per input)
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from concurrent.futures import Future
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from rptcal.errors import BundleError
from rptcal.io.hdf5tree import Node, Tree, norm_path, read_tree, write_tree
from rptcal.provenance import (
    PROVENANCE_COLUMNS,
    ProvenanceRow,
    command_line,
    creator_version,
    file_sha256,
)

FRAGMENT_SCHEMA = "rptcal.fragment"
FRAGMENT_SCHEMA_VERSION = "1.0"
FRAGMENT_KINDS = ("tables", "friction", "inertia", "dtc")   # rptcal.bundle.layout.STAGES


@dataclass
class Fragment:
    """The result of one stage, ready to be written or merged into a bundle.

    Attributes
    ----------
    kind : str
        The stage: ``tables``, ``friction``, ``inertia`` or ``dtc``.
    groups : dict
        ``{group path: Node}`` in the bundle layout (no root, no ``/provenance``).
    options : dict
        The stage's options (JSON-serialisable), stored as the root attribute ``options``.
    command : str
        The command line that made the fragment.
    provenance : list of ProvenanceRow
        One row per input file.
    attrs : dict
        Root attributes as read (``created``, ``creator_version``…).
    """

    kind: str
    groups: Tree
    options: dict[str, Any] = field(default_factory=dict)
    command: str = ""
    provenance: list[ProvenanceRow] = field(default_factory=list)
    attrs: dict[str, Any] = field(default_factory=dict)
    path: str = ""

    def group(self, path: str) -> Node:
        """The node at ``path``; BundleError if the fragment does not hold it."""
        key = norm_path(path)
        if key not in self.groups:
            raise BundleError(f"{self.path or 'fragment'}: no group {key} "
                              f"(groups: {', '.join(sorted(self.groups)) or 'none'})")
        return self.groups[key]


def provenance_rows(inputs: list[str | Path], *, command: str, fragment: str = "",
                    hashes: Mapping[str, Future[str]] | None = None) -> list[ProvenanceRow]:
    """Provenance rows (path, SHA-256, command, version) for a stage's input files.

    ``hashes`` maps ``str(path)`` to a digest already being computed
    (:func:`~rptcal.provenance.file_sha256_later`); the other inputs are hashed here.
    """
    version = creator_version()
    pending = hashes or {}
    return [ProvenanceRow(str(p), pending[str(p)].result() if str(p) in pending
                          else file_sha256(p), fragment, command, version) for p in inputs]


def make_fragment(kind: str, groups: Tree, inputs: list[str | Path], *,
                  options: dict[str, Any] | None = None, command: str | None = None,
                  hashes: Mapping[str, Future[str]] | None = None) -> Fragment:
    """Assemble a fragment of ``kind`` from its groups and the input files it was made from.

    ``hashes``: digests of inputs started earlier, as for :func:`provenance_rows`.
    """
    if kind not in FRAGMENT_KINDS:
        raise ValueError(f"unknown fragment kind {kind!r}")
    cmd = command_line(default=command or f"rptcal.{kind}")
    return Fragment(kind=kind, groups={norm_path(k): v for k, v in groups.items()},
                    options=dict(options or {}), command=cmd,
                    provenance=provenance_rows(list(inputs), command=cmd, hashes=hashes))


def provenance_node(rows: list[ProvenanceRow]) -> Node:
    """The ``/provenance`` group: one string dataset per column."""
    cols = list(zip(*[r.as_tuple() for r in rows], strict=True)) if rows else [()] * 5
    return Node(attrs={"columns": list(PROVENANCE_COLUMNS)},
                datasets={name: np.array(list(col), dtype=object)
                          for name, col in zip(PROVENANCE_COLUMNS, cols, strict=True)})


def read_provenance(node: Node | None) -> list[ProvenanceRow]:
    """Rows of a ``/provenance`` group (empty when absent)."""
    if node is None or not node.datasets:
        return []
    cols = [list(np.asarray(node.datasets.get(c, [])).ravel()) for c in PROVENANCE_COLUMNS]
    n = max(len(c) for c in cols)
    cols = [c + [""] * (n - len(c)) for c in cols]
    return [ProvenanceRow(*(str(c[i]) for c in cols)) for i in range(n)]


def write_fragment(path: str | Path, fragment: Fragment, *, force: bool = False) -> Path:
    """Write a fragment atomically (refusing an existing file unless ``force``)."""
    from rptcal.bundle.layout import PROVENANCE, ROOT

    path = Path(path)
    rows = [ProvenanceRow(r.path, r.sha256, r.fragment or path.name, r.command, r.creator_version)
            for r in fragment.provenance]
    root = Node(attrs={
        "schema": FRAGMENT_SCHEMA,
        "schema_version": FRAGMENT_SCHEMA_VERSION,
        "kind": fragment.kind,
        "created": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "creator": "rptcal",
        "creator_version": creator_version(),
        "command": fragment.command,
        "options": json.dumps(fragment.options, sort_keys=True, default=str),
    })
    tree: Tree = {ROOT: root, **fragment.groups, PROVENANCE: provenance_node(rows)}
    return write_tree(path, tree, force=force)


def read_fragment(path: str | Path, *, kind: str | None = None) -> Fragment:
    """Read a fragment written by :func:`write_fragment`.

    Parameters
    ----------
    path : str or Path
        The fragment file.
    kind : str, optional
        Require this kind (e.g. ``friction``); BundleError otherwise.
    """
    from rptcal.bundle.layout import PROVENANCE, ROOT

    tree = read_tree(path)
    root = tree.pop(ROOT)
    if root.attrs.get("schema") != FRAGMENT_SCHEMA:
        raise BundleError(f"{path}: not an rptcal fragment (schema "
                          f"{root.attrs.get('schema', 'missing')!r})")
    major = str(root.attrs.get("schema_version", "")).split(".")[0]
    if major != FRAGMENT_SCHEMA_VERSION.split(".")[0]:
        raise BundleError(f"{path}: fragment schema version "
                          f"{root.attrs.get('schema_version')!r} is not supported "
                          f"(this rptcal reads {FRAGMENT_SCHEMA_VERSION})")
    fkind = str(root.attrs.get("kind", ""))
    if kind is not None and fkind != kind:
        raise BundleError(f"{path}: a '{fkind}' fragment, expected a '{kind}' fragment")
    prov = read_provenance(tree.pop(PROVENANCE, None))
    try:
        options = json.loads(root.attrs.get("options", "{}"))
    except json.JSONDecodeError:
        options = {}
    return Fragment(kind=fkind, groups=tree, options=options,
                    command=str(root.attrs.get("command", "")), provenance=prov,
                    attrs=dict(root.attrs), path=str(path))
