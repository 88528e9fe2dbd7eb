"""Which file holds what: the schema names of bundles and fragments, and reading the stage
groups of a file that may be either (``--friction`` takes a friction fragment or a bundle)."""

from __future__ import annotations

import os
from typing import Any

from rptcal.bundle.layout.paths import ROOT
from rptcal.io.fragment import FRAGMENT_SCHEMA, read_fragment
from rptcal.io.hdf5tree import Tree, read_tree

__all__ = ["BUNDLE_SCHEMA", "FRAGMENT_SCHEMA", "read_stage_file"]

#: The root ``schema`` attribute of a bundle.
BUNDLE_SCHEMA = "rptcal.bundle"


def read_stage_file(path: str | os.PathLike, kind: str) -> tuple[Tree | None, Any]:
    """The groups of a fragment of ``kind`` or of a bundle, and the file's schema.

    Parameters
    ----------
    path : path
        A fragment or bundle file.
    kind : str
        The fragment kind required of a fragment (e.g. ``friction``; BundleError otherwise).

    Returns
    -------
    (dict or None, schema)
        ``{group path: Node}`` (None if the file is neither a fragment nor a bundle) and the
        root ``schema`` attribute (None if absent).
    """
    tree = read_tree(path)
    schema = tree[ROOT].attrs.get("schema") if ROOT in tree else None
    if schema == FRAGMENT_SCHEMA:
        return read_fragment(path, kind=kind).groups, schema
    if schema == BUNDLE_SCHEMA:
        return tree, schema
    return None, schema
