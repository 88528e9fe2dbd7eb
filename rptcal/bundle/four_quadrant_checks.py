"""The checks of the four-quadrant groups of a bundle (schema 1.1, issue #16).

``/tables/{pump,turbine}/runner{1,2}/four_quadrant``: both runners of a mode or neither, beside the
mode's C_h/η groups; the datasets ``x, psi, WH, WB, source`` and their checks
(:func:`rptcal.tables.four_quadrant.table_problems`: finite, axes increasing and spanning
x = ±π/2, ψ = ±π, periodic ψ ends equal, pole columns constant, source ∈ {0, 1}); the same
breakpoints for both runners; the attributes ``frame`` (the mode), ``extrapolated_zones`` (keys of
:data:`rptcal.four_quadrant.ZONES`) and ``units_<dataset>``; and a root ``schema_version`` of at
least 1.1 where the tree has one.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from rptcal.bundle.layout import (
    FOUR_QUADRANT_GROUPS,
    FOUR_QUADRANT_UNITS,
    ROOT,
    four_quadrant_group,
    tables_group,
)
from rptcal.conventions import MODES, RUNNERS
from rptcal.four_quadrant import ZONES
from rptcal.io.hdf5tree import Node
from rptcal.tables.four_quadrant import FOUR_QUADRANT_DATASETS, table_problems

__all__ = ["four_quadrant_problems"]


def _version_tuple(text: Any) -> tuple[int, ...] | None:
    try:
        return tuple(int(p) for p in str(text).split("."))
    except ValueError:
        return None


def four_quadrant_problems(tree: Mapping[str, Node], schema_version: str) -> list[str]:
    """Problems of the four-quadrant groups of a bundle tree (one line each; empty if none).

    Parameters
    ----------
    tree : mapping
        ``{group path: Node}`` (normalised paths).
    schema_version : str
        The version that introduced the groups (``"1.1"``).

    Returns
    -------
    list of str
    """
    errors: list[str] = []
    groups = [g for g in FOUR_QUADRANT_GROUPS if g in tree]
    if not groups:
        return errors
    root = tree.get(ROOT)
    if root is not None and "schema_version" in root.attrs:
        v = _version_tuple(root.attrs["schema_version"])
        if v is not None and v < _version_tuple(schema_version):
            errors.append(f"{groups[0]}: four-quadrant tables need schema "
                          f"{schema_version}, the bundle says {root.attrs['schema_version']}")
    for mode in MODES:
        here = [r for r in RUNNERS if four_quadrant_group(mode, r) in tree]
        if here and len(here) != len(RUNNERS):
            missing = next(r for r in RUNNERS if r not in here)
            errors.append(f"{four_quadrant_group(mode, missing)}: missing (the other "
                          f"runner's {four_quadrant_group(mode, here[0])} is present)")
        if here and tables_group(mode, here[0]) not in tree:
            errors.append(f"{four_quadrant_group(mode, here[0])}: present without the "
                          f"C_h/η tables {tables_group(mode, here[0])}")
        axes = []
        for r in here:
            gp = four_quadrant_group(mode, r)
            node = tree[gp]
            missing = [n for n in FOUR_QUADRANT_DATASETS if n not in node.datasets]
            if missing:
                errors.append(f"{gp}: missing dataset(s) {', '.join(missing)}")
                continue
            ds = node.datasets
            problems = table_problems(*(ds[n] for n in FOUR_QUADRANT_DATASETS))
            errors += [f"{gp}: {p}" for p in problems]
            if not problems:
                axes.append((gp, np.asarray(ds["x"], dtype=float),
                             np.asarray(ds["psi"], dtype=float)))
            frame = node.attrs.get("frame")
            if frame != mode:
                errors.append(f"{gp}: attribute 'frame' = {frame!r}, expected {mode!r}")
            zones = node.attrs.get("extrapolated_zones", None)
            if zones is None:
                errors.append(f"{gp}: missing attribute 'extrapolated_zones'")
            else:
                names = [] if isinstance(zones, np.ndarray) and zones.size == 0 else (
                    [zones] if isinstance(zones, str) else [str(z) for z in zones])
                bad = [z for z in names if z not in ZONES]
                if bad:
                    errors.append(f"{gp}: extrapolated_zones holds unknown zone(s) "
                                  f"{', '.join(bad)} (expected {', '.join(ZONES)})")
            for name, unit in FOUR_QUADRANT_UNITS.items():
                if node.attrs.get(f"units_{name}") != unit:
                    errors.append(f"{gp}: attribute 'units_{name}' = "
                                  f"{node.attrs.get(f'units_{name}')!r}, expected {unit!r}")
        if len(axes) == 2 and not (np.array_equal(axes[0][1], axes[1][1])
                                   and np.array_equal(axes[0][2], axes[1][2])):
            errors.append(f"{axes[1][0]}: breakpoints differ from {axes[0][0]}")
    return errors
