"""The rig in a bundle (SPEC §5 ``/rig``): writer and reader."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rptcal.bundle.layout.paths import RIG, RIG_SECTIONS, rig_group, rig_subgroup
from rptcal.errors import BundleError, ConfigError
from rptcal.io.hdf5tree import Node, Tree, norm_path
from rptcal.rig import Rig

__all__ = ["write_rig", "read_rig", "rig_tree", "rig_from_bundle"]

# Rig-file lists stored as datasets (the rest are attributes).
_RIG_DATASETS = {("conduit", "length"): "segment_length", ("conduit", "diameter"): "segment_diameter"}
_RIG_KEYS = {(s, d): k for (s, k), d in _RIG_DATASETS.items()}


def write_rig(rig: Rig) -> Tree:
    """The ``/rig`` groups of a bundle from a rig (SPEC §5).

    Parameters
    ----------
    rig : Rig
        The rig (every value in SI units).

    Returns
    -------
    dict
        ``{"/rig/machine": Node, "/rig/conduit": Node, "/rig/conduit/minor_losses": Node,
        "/rig/limits": Node}``: every rig-file value as an attribute, the conduit segments as the
        datasets ``segment_length`` and ``segment_diameter`` [m], the minor losses as attributes
        name → k [-].
    """
    tree: Tree = {}
    for section, values in rig.to_dict(segment_arrays=True).items():
        node = Node()
        for key, value in values.items():
            if isinstance(value, Mapping):
                tree[rig_subgroup(section, key)] = Node(attrs={str(k): v for k, v in value.items()})
            elif isinstance(value, list | tuple | np.ndarray):
                node.datasets[_RIG_DATASETS.get((section, key), key)] = np.asarray(value)
            else:
                node.attrs[key] = value
        tree[rig_group(section)] = node
    return tree


def read_rig(tree: Mapping[str, Node], source: str = "bundle") -> Rig:
    """The rig stored in a bundle tree (the inverse of :func:`write_rig`).

    Parameters
    ----------
    tree : dict
        A bundle tree (``{group path: Node}``).
    source : str
        The bundle's name for error messages.

    Returns
    -------
    Rig

    Raises
    ------
    BundleError
        If a ``/rig`` group is missing or a value is invalid (the rig file's own checks apply).
    """
    data: dict[str, dict[str, Any]] = {}
    for section in RIG_SECTIONS:
        gp = rig_group(section)
        node = tree.get(gp)
        if node is None:
            raise BundleError(f"{source}: no group {gp} (the rig is required)")
        values: dict[str, Any] = dict(node.attrs)
        for name, arr in node.datasets.items():
            values[_RIG_KEYS.get((section, name), name)] = np.asarray(arr)
        for path, sub in tree.items():
            p = norm_path(path)
            if p.rpartition("/")[0] == gp:
                values[p.rpartition("/")[2]] = dict(sub.attrs)
        data[section] = values
    try:
        return Rig.from_dict(data, source=f"{source}: {RIG}")
    except ConfigError as exc:
        raise BundleError(str(exc)) from None


#: The names :mod:`rptcal.bundle.schema` has always exported.
rig_tree = write_rig
rig_from_bundle = read_rig
