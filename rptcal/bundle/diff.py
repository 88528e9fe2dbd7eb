"""``bundle diff``: what changed between two bundle trees, parameter by parameter.

* ``bundle``: changed root attributes (``version``, ``created``, ``content_sha256``…), old → new;
* ``parameters``: every changed attribute of a group (α, β, J, the rig values, …) with old and
  new value and, for numbers, the absolute and relative change ``(new − old)/|old|``;
* ``tables``: every changed dataset, largest absolute change first: the shape (and a shape
  change), the largest ``|new − old|`` over the elements finite in both with its index and the
  two values, the number of changed elements, and the elements that became NaN or stopped being
  NaN;
* ``added``, ``removed``: groups, attributes and datasets only in one bundle;
* ``provenance``: input files (path and SHA-256) only in one bundle.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from rptcal.bundle.canonical import content_hash, values_equal
from rptcal.bundle.layout import PROVENANCE, ROOT
from rptcal.io.fragment import read_provenance
from rptcal.io.hdf5tree import Node, norm_path

__all__ = ["diff_trees", "SAME_CONTENT_EXCLUDE"]

#: Root attributes left out of ``same_content``: they differ between any two builds.
SAME_CONTENT_EXCLUDE = ("created", "version", "parent_sha256")


def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)


def _plain(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _rel(old: float, new: float) -> float | None:
    if old == new:
        return 0.0
    if old == 0.0 or not (math.isfinite(old) and math.isfinite(new)):
        return None
    return (new - old) / abs(old)


def _param_change(gp: str, name: str, old: Any, new: Any) -> dict[str, Any]:
    entry: dict[str, Any] = {"group": gp, "name": name, "old": _plain(old), "new": _plain(new)}
    if _is_number(old) and _is_number(new):
        o, n = float(old), float(new)
        entry["abs_change"] = n - o if math.isfinite(o) and math.isfinite(n) else None
        entry["rel_change"] = _rel(o, n)
    return entry


def _array_change(gp: str, name: str, old: Any, new: Any) -> dict[str, Any]:
    a, b = np.asarray(old), np.asarray(new)
    entry: dict[str, Any] = {"group": gp, "name": name, "shape_old": list(a.shape),
                             "shape_new": list(b.shape), "shape_changed": a.shape != b.shape,
                             "max_abs_change": None, "rel_change": None, "at": None,
                             "old": None, "new": None, "n_changed": None,
                             "n_became_nan": None, "n_became_finite": None}
    numeric = a.dtype.kind in "biuf" and b.dtype.kind in "biuf"
    if a.shape != b.shape:
        return entry
    if not numeric:
        entry["n_changed"] = int(np.sum(a.astype(str) != b.astype(str)))
        return entry
    fa, fb = a.astype(float), b.astype(float)
    na, nb = np.isnan(fa), np.isnan(fb)
    both = ~na & ~nb
    with np.errstate(invalid="ignore"):
        delta = np.where(both, np.abs(fb - fa), 0.0)
        changed = (both & (fa != fb)) | (na != nb)
    entry["n_changed"] = int(changed.sum())
    entry["n_became_nan"] = int(np.sum(~na & nb))
    entry["n_became_finite"] = int(np.sum(na & ~nb))
    if delta.size and both.any():
        delta = np.where(np.isnan(delta), np.inf, delta)  # inf − inf: a change of unknown size
        idx = np.unravel_index(int(np.argmax(delta)), delta.shape)
        entry["max_abs_change"] = float(delta[idx])
        entry["at"] = [int(i) for i in idx]
        entry["old"], entry["new"] = float(fa[idx]), float(fb[idx])
        scale = float(np.max(np.abs(fa[both & np.isfinite(fa)]), initial=0.0))
        entry["rel_change"] = float(delta[idx]) / scale if scale > 0 else None
    return entry


def _provenance_keys(node: Node | None) -> set[tuple[str, str]]:
    return {(r.path, r.sha256) for r in read_provenance(node)}


def diff_trees(a: Mapping[str, Node], b: Mapping[str, Node]) -> dict[str, Any]:
    """Compare two bundle trees.

    Parameters
    ----------
    a, b : dict
        The old and the new bundle tree.

    Returns
    -------
    dict
        ``identical`` (same content hash), ``same_content`` (same apart from ``created``,
        ``version`` and ``parent_sha256``), ``bundle``, ``parameters``, ``tables``, ``added``,
        ``removed`` and ``provenance`` as described in the module docstring.
    """
    ta = {norm_path(k): v for k, v in a.items()}
    tb = {norm_path(k): v for k, v in b.items()}
    ra, rb = ta.get(ROOT, Node()).attrs, tb.get(ROOT, Node()).attrs
    bundle = {k: {"old": _plain(ra.get(k)), "new": _plain(rb.get(k))}
              for k in sorted(set(ra) | set(rb))
              if not (k in ra and k in rb and values_equal(ra[k], rb[k], attribute=True))}
    params: list[dict[str, Any]] = []
    tables: list[dict[str, Any]] = []
    added: list[str] = []
    removed: list[str] = []
    for gp in sorted(set(ta) | set(tb)):
        if gp in (ROOT, PROVENANCE):
            continue
        if gp not in ta:
            added.append(gp)
            continue
        if gp not in tb:
            removed.append(gp)
            continue
        na, nb = ta[gp], tb[gp]
        for k in sorted(set(na.attrs) | set(nb.attrs)):
            if k not in na.attrs:
                added.append(f"{gp}@{k}")
            elif k not in nb.attrs:
                removed.append(f"{gp}@{k}")
            elif not values_equal(na.attrs[k], nb.attrs[k], attribute=True):
                old, new = na.attrs[k], nb.attrs[k]
                if isinstance(old, np.ndarray) or isinstance(new, np.ndarray):
                    tables.append(_array_change(gp, f"@{k}", old, new))
                else:
                    params.append(_param_change(gp, k, old, new))
        for k in sorted(set(na.datasets) | set(nb.datasets)):
            if k not in na.datasets:
                added.append(f"{gp}/{k}")
            elif k not in nb.datasets:
                removed.append(f"{gp}/{k}")
            elif not values_equal(na.datasets[k], nb.datasets[k]):
                tables.append(_array_change(gp, k, na.datasets[k], nb.datasets[k]))

    def order(e: dict[str, Any]) -> tuple:
        m = e["max_abs_change"]
        return (not e["shape_changed"], m is None, -(m or 0.0), e["group"], e["name"])

    tables.sort(key=order)
    pa, pb = _provenance_keys(ta.get(PROVENANCE)), _provenance_keys(tb.get(PROVENANCE))
    return {
        "identical": content_hash(ta) == content_hash(tb),
        "same_content": content_hash(ta, exclude=SAME_CONTENT_EXCLUDE)
        == content_hash(tb, exclude=SAME_CONTENT_EXCLUDE),
        "bundle": bundle,
        "parameters": params,
        "tables": tables,
        "added": added,
        "removed": removed,
        "provenance": {"added": [{"path": p, "sha256": s} for p, s in sorted(pb - pa)],
                       "removed": [{"path": p, "sha256": s} for p, s in sorted(pa - pb)]},
    }
