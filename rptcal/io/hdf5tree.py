"""HDF5 files as trees: ``{group path: Node(attrs, datasets)}``.

Fragments and bundles are both written and read through this module, so the file layout rules
(string encoding, compression, attribute types) live in one place.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from h5py import h5s

from rptcal.errors import InputError
from rptcal.io.atomic import atomic_write

_STR = h5py.string_dtype("utf-8")


@dataclass
class Node:
    """One HDF5 group: its attributes and its datasets (numpy arrays)."""

    attrs: dict[str, Any] = field(default_factory=dict)
    datasets: dict[str, np.ndarray] = field(default_factory=dict)


Tree = dict[str, Node]


def norm_path(path: str) -> str:
    """Normalise a group path to ``/a/b`` form (root is ``/``)."""
    parts = [p for p in str(path).split("/") if p]
    return "/" + "/".join(parts)


def _attr_value(value: Any) -> Any:
    if isinstance(value, (bool, np.bool_)):
        return np.bool_(value)
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, str) for v in value):
        return np.array(value, dtype=_STR)
    if isinstance(value, (list, tuple)) and not value:
        return np.array([], dtype=float)
    return value


def _read_attr(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray):
        if value.dtype.kind in ("O", "S"):
            return [v.decode("utf-8") if isinstance(v, bytes) else str(v) for v in value.tolist()]
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def _write_dataset(group: h5py.Group, name: str, data: Any) -> None:
    arr = np.asarray(data)
    if arr.dtype.kind in ("U", "O", "S"):
        group.create_dataset(name, data=np.array([str(v) for v in arr.ravel()], dtype=_STR)
                             .reshape(arr.shape), dtype=_STR)
    elif arr.ndim == 0 or arr.size < 64:
        group.create_dataset(name, data=arr)
    else:
        group.create_dataset(name, data=arr, compression="gzip", compression_opts=4, shuffle=True)


def write_tree(path: str | Path, tree: Tree, *, force: bool = False) -> Path:
    """Write a tree to an HDF5 file atomically.

    Parameters
    ----------
    path : str or Path
        Output file; refused if it exists unless ``force``.
    tree : dict
        ``{group path: Node}``; parents are created as needed.
    force : bool
        Overwrite an existing file.
    """
    path = Path(path)
    with atomic_write(path, force=force) as tmp, h5py.File(tmp, "w", track_order=True) as fh:
        for gpath in sorted(tree, key=lambda p: (norm_path(p).count("/"), norm_path(p))):
            node = tree[gpath]
            gp = norm_path(gpath)
            grp = fh if gp == "/" else fh.require_group(gp)
            for key, value in node.attrs.items():
                grp.attrs[key] = _attr_value(value)
            for name, data in node.datasets.items():
                _write_dataset(grp, name, data)
    return path


def read_tree(path: str | Path) -> Tree:
    """Read every group of an HDF5 file into a tree.

    Raises
    ------
    InputError
        If the file is missing, truncated or not HDF5.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: file not found")
    try:
        with h5py.File(path, "r") as fh:
            tree = _read_plain(fh) if _hard_links_only(fh) else None
            if tree is None:
                # soft, external or repeated links: a group's datasets as its members
                tree = {}

                def visit(name: str, obj: Any) -> None:
                    if isinstance(obj, h5py.Group):
                        tree[norm_path(name)] = _read_group(obj)
                tree["/"] = _read_group(fh)
                fh.visititems(visit)
    except OSError as exc:
        raise InputError(f"{path}: not a readable HDF5 file ({exc})") from None
    return tree


def _hard_links_only(fh: h5py.File) -> bool:
    """Whether every link in the file is a hard link (HDF5's link information, no objects
    opened)."""
    from h5py import h5l

    kinds: set[int] = set()
    fh.id.links.visit(lambda name, info: kinds.add(info.type), info=True)
    return kinds <= {h5l.TYPE_HARD}


class _Repeated(Exception):
    """A dataset with more than one link: the one-pass reading would list it once only."""


def _read_plain(fh: h5py.File) -> Tree | None:
    """The tree of a file of hard links only, in one pass (each object opened once, a group's
    datasets in the name order in which :func:`_read_group` lists them); None if a dataset has
    several links."""
    from h5py import h5o

    tree: Tree = {"/": Node(attrs=_read_attrs(fh))}

    def visit(name: str, obj: Any) -> None:
        if isinstance(obj, h5py.Group):
            tree[norm_path(name)] = Node(attrs=_read_attrs(obj))
        elif isinstance(obj, h5py.Dataset):
            if h5o.get_info(obj.id).rc > 1:
                raise _Repeated(name)
            parent, _, leaf = name.rpartition("/")
            tree[norm_path(parent)].datasets[leaf] = _read_dataset(obj)
    try:
        fh.visititems(visit)
    except _Repeated:
        return None
    return tree


def _read_attrs(obj: h5py.HLObject) -> dict[str, Any]:
    return {k: _read_attr(v) for k, v in obj.attrs.items()}


def _read_group(grp: h5py.Group) -> Node:
    node = Node(attrs=_read_attrs(grp))
    for name, obj in grp.items():
        if isinstance(obj, h5py.Dataset):
            node.datasets[name] = _read_dataset(obj)
    return node


def _read_dataset(obj: h5py.Dataset) -> Any:
    """A dataset's value as ``obj[()]`` gives it (strings as ``str`` objects).

    A non-empty plain numeric dataset is read straight into an array (h5py's selection
    machinery costs more than the read for the small datasets of a bundle).
    """
    dt = obj.dtype
    shape = obj.shape
    if shape is not None and dt.kind in "fiu" and dt.fields is None and dt.metadata is None \
            and dt.subdtype is None and obj.size:
        arr = np.empty(shape, dtype=dt)
        obj.id.read(h5s.ALL, h5s.ALL, arr)
        return arr[()] if shape == () else arr
    data = obj[()]
    if dt.kind in ("O", "S"):
        data = np.array([v.decode("utf-8") if isinstance(v, bytes) else str(v)
                         for v in np.asarray(data).ravel()], dtype=object) \
            .reshape(np.shape(data))
    return data
