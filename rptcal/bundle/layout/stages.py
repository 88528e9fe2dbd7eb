"""The stage groups of a bundle or fragment as physics objects: typed readers and the writers.

The readers take a tree (``{group path: Node}``: a bundle's :attr:`~rptcal.bundle.Bundle.tree`
or a fragment's :attr:`~rptcal.io.fragment.Fragment.groups`, both laid out alike) and return
the objects the rest of rptcal works with; the writers place a stage's results in its groups.

============  ======================================  ========================================
stage         reader                                  writer
============  ======================================  ========================================
tables        :func:`read_tables` → ``TableSet``      :func:`write_tables`
friction      :func:`read_friction` → FrictionGroup   :func:`write_friction`
inertia       :func:`read_inertia` → InertiaGroup     :func:`write_inertia`
dtc           :func:`read_dtc` → DTCGroup             :func:`write_dtc`, :func:`dtc_node`
============  ======================================  ========================================
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rptcal.bundle.layout.paths import (
    dtc_group,
    four_quadrant_group,
    friction_group,
    friction_prefix,
    inertia_group,
    runner_number,
    split_group,
    stage_prefix,
    tables_group,
    tables_pattern,
)
from rptcal.conventions import MODES, RUNNERS
from rptcal.errors import BundleError, InputError
from rptcal.io.hdf5tree import Node, Tree, norm_path

if TYPE_CHECKING:
    from rptcal.dtc import DTCCalibration, DTCErrorMap, DTCFit
    from rptcal.friction import FrictionTable, LinearFriction
    from rptcal.tables import TableSet
    from rptcal.tables.four_quadrant import FourQuadrant

__all__ = [
    "FOUR_QUADRANT_UNITS",
    "FRICTION_TABLES",
    "StageGroup",
    "FrictionGroup",
    "InertiaGroup",
    "DTCGroup",
    "has_tables",
    "read_tables",
    "write_tables",
    "has_four_quadrant",
    "read_four_quadrant",
    "write_four_quadrant",
    "read_friction",
    "friction_setups",
    "write_friction",
    "read_inertia",
    "write_inertia",
    "read_dtc",
    "dtc_node",
    "write_dtc",
]

#: (omega, tau) dataset names of the 1-D friction tables of an emulator drivetrain: the
#: drivetrain (``""``), the induction machine, the AF-PMSM and eq. (9)'s resolved τ_fb.
FRICTION_TABLES = {"": ("omega", "tau"), "im": ("omega_im", "tau_im"),
                   "pmsm": ("omega_pmsm", "tau_pmsm"), "fb": ("omega_fb", "tau_fb")}


#: Group attributes giving the unit of each dataset of a four-quadrant group (a bundle holds no
#: dataset attributes): ``units_<dataset>``.
FOUR_QUADRANT_UNITS = {"x": "rad", "psi": "rad", "WH": "1", "WB": "1", "source": "1"}
#: The group attributes a four-quadrant group's writer sets besides the table's own.
_FQ_NOTES = {
    "definition": "h_i = N^2 WH_i/(2 g) [m], tau_hi = rho A R N^2 WB_i [N m] (SPEC 1 signs); "
                  "N^2 = (Q/A)^2 + R^2 (omega1^2 + omega2^2), x = atan2(Q/A, R |omega|), "
                  "psi = atan2(omega2, omega1), in the mode's frame; WH[j, i] at psi[j], x[i]",
    "source_codes": "0: data, 1: extension",
}


def _norm(tree: Mapping[str, Node]) -> dict[str, Node]:
    return {norm_path(k): v for k, v in tree.items()}


# --------------------------------------------------------------------------------------------------
# typed groups
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StageGroup:
    """One stage group of a runner as stored.

    Attributes
    ----------
    path : str
        The group path (from :mod:`rptcal.bundle.layout.paths`).
    runner : int
        1 or 2.
    node : Node
        The stored attributes and datasets.
    """

    path: str
    runner: int
    node: Node

    @property
    def attrs(self) -> dict[str, Any]:
        """The group's attributes."""
        return self.node.attrs

    @property
    def datasets(self) -> dict[str, Any]:
        """The group's datasets."""
        return self.node.datasets

    def optional_number(self, name: str) -> float | None:
        """A finite numeric attribute if the group has it, else None."""
        value = self.attrs.get(name)
        try:
            value = float(value)
        except (TypeError, ValueError):
            return None
        return value if math.isfinite(value) else None


@dataclass(frozen=True)
class FrictionGroup(StageGroup):
    """The friction of one drivetrain of a setup (SPEC §4.2).

    Hydraulic setup: the eq. (10) coefficients ``alpha`` [N·m·s], ``beta`` [N·m]
    (:attr:`linear`); emulator setup: the 1-D tables τ_f(ω) of :data:`FRICTION_TABLES`
    (:meth:`table`) and eq. (9)'s ``eq9_friction``.
    """

    setup: str = ""

    def has_table(self, component: str = "") -> bool:
        """True if the group holds both datasets of a table (``""``, ``im``, ``pmsm``, ``fb``)."""
        return all(k in self.datasets for k in FRICTION_TABLES[component])

    def table_arrays(self, component: str = "") -> tuple[Any, Any]:
        """The stored (omega [rad/s], tau [N·m]) of a table."""
        w, t = FRICTION_TABLES[component]
        return self.datasets[w], self.datasets[t]

    def table(self, component: str = "") -> FrictionTable:
        """A table as a :class:`~rptcal.friction.FrictionTable` (InputError if invalid)."""
        from rptcal.friction import FrictionTable

        return FrictionTable(*self.table_arrays(component))

    @property
    def has_linear(self) -> bool:
        """True if the group holds ``alpha`` and ``beta``."""
        return "alpha" in self.attrs and "beta" in self.attrs

    @property
    def linear(self) -> LinearFriction:
        """eq. (10) with the stored ``alpha``, ``beta``."""
        from rptcal.friction import LinearFriction

        return LinearFriction(float(self.attrs["alpha"]), float(self.attrs["beta"]))

    @property
    def eq9(self) -> str | None:
        """eq. (9)'s friction term τ_fb: ``"drivetrain"``, ``"pmsm"`` or None (unresolved)."""
        return self.attrs.get("eq9_friction")


@dataclass(frozen=True)
class InertiaGroup(StageGroup):
    """The inertia of one drivetrain of a setup: ``J``, ``J_std``, ``n_tests`` [kg·m²] (eq. 11)."""

    setup: str = ""


@dataclass(frozen=True)
class DTCGroup(StageGroup):
    """The DTC calibration of one drive (SPEC §4.3)."""

    def calibration(self) -> DTCCalibration:
        """The calibration map (desired torque, ω) → τ̂* (InputError if invalid)."""
        from rptcal.dtc import DTCCalibration

        return DTCCalibration.from_node(self.node)

    def error_map(self) -> DTCErrorMap:
        """The measured error map ε(τ̂, ω) (InputError if invalid)."""
        from rptcal.dtc import DTCErrorMap

        return DTCErrorMap.from_node(self.node)


def _runner_groups(tree: Mapping[str, Node], path_of) -> dict[int, tuple[str, Node]]:
    norm = _norm(tree)
    return {runner_number(r): (path_of(r), norm[path_of(r)]) for r in RUNNERS
            if path_of(r) in norm}


# --------------------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------------------


def has_tables(tree: Mapping[str, Node]) -> bool:
    """True if the tree holds any group under ``/tables``."""
    return any(norm_path(k).startswith(stage_prefix("tables")) for k in tree)


def read_tables(tree: Mapping[str, Node], *, source: str = "") -> TableSet:
    """The C_h, η tables of a fragment or bundle tree (SPEC §4.1).

    Parameters
    ----------
    tree : mapping
        ``{group path: Node}``; the groups ``/tables/{pump,turbine}/runner{1,2}`` are used, other
        groups are ignored.
    source : str
        The file the groups came from (for error messages).

    Returns
    -------
    TableSet

    Raises
    ------
    BundleError
        No table group at all, a mode with only one runner, or a group that lacks a dataset
        or holds an invalid table.
    """
    from rptcal.tables import TableSet
    from rptcal.tables.lookup import ModeTables
    from rptcal.tables.tableset import _runner_tables

    where = source or "tables"
    norm = _norm(tree)
    modes: dict[str, ModeTables] = {}
    for mode in MODES:
        present = [r for r in RUNNERS if tables_group(mode, r) in norm]
        if not present:
            continue
        if len(present) != 2:
            missing = next(r for r in RUNNERS if r not in present)
            raise BundleError(f"{where}: {tables_group(mode, missing)} is missing "
                              f"({tables_group(mode, present[0])} is present)")
        runners = [_runner_tables(norm[tables_group(mode, r)], tables_group(mode, r),
                                  f"{mode} {r}", where) for r in RUNNERS]
        modes[mode] = ModeTables(mode, runners[0], runners[1],
                                 four_quadrant=read_four_quadrant(norm, mode, source=where))
    if not modes:
        raise BundleError(f"{where}: no {tables_pattern()} groups")
    return TableSet(modes)


def write_tables(tables: TableSet) -> Tree:
    """The groups ``/tables/<mode>/<runner>`` (datasets of SPEC §4.1, the stored attrs) and,
    for a mode with four-quadrant tables, ``/tables/<mode>/<runner>/four_quadrant``."""
    tree: Tree = {}
    for mode in tables:
        mt = tables[mode]
        for r in RUNNERS:
            rt = mt.runner(r)
            tree[tables_group(mode, r)] = Node(
                attrs=dict(rt.attrs),
                datasets={"lambda": np.array(rt.Ch.lambda_), "zeta": np.array(rt.Ch.zeta),
                          "Ch": np.array(rt.Ch.values), "eta": np.array(rt.eta.values),
                          "lambda_min": np.array(rt.Ch.lambda_min),
                          "lambda_max": np.array(rt.Ch.lambda_max)})
        if mt.four_quadrant is not None:
            tree.update(write_four_quadrant(mt.four_quadrant, mode=mode))
    return tree


def has_four_quadrant(tree: Mapping[str, Node]) -> bool:
    """True if the tree holds any four-quadrant group (a bundle of schema 1.1)."""
    norm = _norm(tree)
    return any(four_quadrant_group(m, r) in norm for m in MODES for r in RUNNERS)


def write_four_quadrant(fq: FourQuadrant, mode: str | None = None) -> Tree:
    """The groups ``/tables/<mode>/<runner>/four_quadrant`` of one mode's four-quadrant tables.

    ``mode`` is the frame (default: the tables' own ``mode``).

    Datasets ``x``, ``psi`` [rad], ``WH``, ``WB`` [-] (n_psi × n_x), ``source`` (uint8); attrs
    ``frame`` (the mode), ``extrapolated_zones`` (zone keys of
    :data:`rptcal.four_quadrant.ZONES`), ``method``, ``units_<dataset>``, ``definition``,
    ``source_codes`` and the table's own attrs (``n_runs``, ``extended_share_<zone>``…).
    """
    mode = mode or fq.mode
    if mode not in MODES:
        raise BundleError(f"four-quadrant tables without a mode (frame): {mode!r}")
    tree: Tree = {}
    for r in RUNNERS:
        t = fq.runner(r)
        attrs: dict[str, Any] = {k: v for k, v in fq.attrs.items()}
        attrs.update({"frame": mode, "extrapolated_zones": list(fq.extrapolated_zones),
                      **{f"units_{k}": u for k, u in FOUR_QUADRANT_UNITS.items()}, **_FQ_NOTES})
        tree[four_quadrant_group(mode, r)] = Node(attrs=attrs, datasets={
            "x": np.array(t.x, dtype=float), "psi": np.array(t.psi, dtype=float),
            "WH": np.array(t.WH, dtype=float), "WB": np.array(t.WB, dtype=float),
            "source": np.array(t.source, dtype=np.uint8)})
    return tree


def _zones(value: Any) -> tuple[str, ...]:
    """The stored ``extrapolated_zones`` (an empty list reads back as an empty float array)."""
    if value is None:
        return ()
    if isinstance(value, str):
        return (value,) if value else ()
    return tuple(str(v) for v in np.asarray(value, dtype=object).ravel().tolist())


def read_four_quadrant(tree: Mapping[str, Node], mode: str, *, source: str = ""
                       ) -> FourQuadrant | None:
    """The four-quadrant tables of ``mode`` in a tree, or None if it holds none (schema 1.0).

    Raises
    ------
    BundleError
        Only one runner's group present, a missing dataset, or an invalid table.
    """
    from rptcal.tables.four_quadrant import FOUR_QUADRANT_DATASETS, FourQuadrant

    where = source or "tables"
    norm = _norm(tree)
    paths = {r: four_quadrant_group(mode, r) for r in RUNNERS}
    present = [r for r in RUNNERS if paths[r] in norm]
    if not present:
        return None
    if len(present) != 2:
        missing = next(r for r in RUNNERS if r not in present)
        raise BundleError(f"{where}: {paths[missing]} is missing ({paths[present[0]]} is "
                          "present)")
    arrays = {}
    for r in RUNNERS:
        ds = norm[paths[r]].datasets
        lacking = [k for k in FOUR_QUADRANT_DATASETS if k not in ds]
        if lacking:
            raise BundleError(f"{where}: {paths[r]} lacks the dataset(s) {', '.join(lacking)}")
        arrays[r] = ds
    node = norm[paths["runner1"]]
    skip = {"frame", "extrapolated_zones", "definition", "source_codes",
            *(f"units_{k}" for k in FOUR_QUADRANT_UNITS)}
    try:
        return FourQuadrant.from_arrays(
            mode, arrays, _zones(node.attrs.get("extrapolated_zones")),
            {k: v for k, v in node.attrs.items() if k not in skip})
    except (InputError, ValueError) as exc:
        raise BundleError(f"{where}: {exc}") from None


# --------------------------------------------------------------------------------------------------
# friction
# --------------------------------------------------------------------------------------------------


def read_friction(tree: Mapping[str, Node], setup: str, *, source: str = "",
                  strict: bool = False) -> dict[int, FrictionGroup]:
    """The friction groups of a setup in a fragment or bundle tree, by runner number.

    The one friction reader: ``identify-inertia --friction``, ``calibrate-dtc --friction``,
    ``bundle build``, the runtime and the report use it.

    Parameters
    ----------
    tree : mapping
        ``{group path: Node}``.
    setup : {"hydraulic", "emulator"}
        The setup.
    source : str
        The file, for messages.
    strict : bool
        Refuse any group under ``/friction/<setup>/runner…`` that is not a runner group.

    Returns
    -------
    dict
        ``{1: FrictionGroup, 2: FrictionGroup}`` for the runners present, in path order.

    Raises
    ------
    BundleError
        With ``strict``, an unexpected group.
    """
    if not strict:
        return {r: FrictionGroup(gp, r, node, setup=setup) for r, (gp, node)
                in _runner_groups(tree, lambda r: friction_group(setup, r)).items()}
    out: dict[int, FrictionGroup] = {}
    for key, node in sorted(_norm(tree).items()):
        if not key.startswith(friction_prefix(setup)):
            continue
        try:
            r = runner_number(key)
        except ValueError:
            raise BundleError(f"{source}: unexpected group {key}") from None
        out[r] = FrictionGroup(key, r, node, setup=setup)
    return out


def friction_setups(tree: Mapping[str, Node]) -> list[str]:
    """The setups whose friction a tree holds (sorted)."""
    return sorted({parts[1] for parts in map(split_group, tree)
                   if len(parts) >= 3 and parts[0] == "friction"})


def write_friction(setup: str, nodes: Mapping[int | str, Node]) -> Tree:
    """The friction groups of a setup: runner → group contents."""
    return {friction_group(setup, r): node for r, node in nodes.items()}


# --------------------------------------------------------------------------------------------------
# inertia
# --------------------------------------------------------------------------------------------------


def read_inertia(tree: Mapping[str, Node], setup: str) -> dict[int, InertiaGroup]:
    """The inertia groups of a setup, by runner number."""
    return {r: InertiaGroup(gp, r, node, setup=setup) for r, (gp, node)
            in _runner_groups(tree, lambda r: inertia_group(setup, r)).items()}


def write_inertia(setup: str, nodes: Mapping[int | str, Node]) -> Tree:
    """The inertia groups of a setup: runner → group contents."""
    return {inertia_group(setup, r): node for r, node in nodes.items()}


# --------------------------------------------------------------------------------------------------
# DTC
# --------------------------------------------------------------------------------------------------


def read_dtc(tree: Mapping[str, Node]) -> dict[int, DTCGroup]:
    """The DTC groups, by runner number."""
    return {r: DTCGroup(gp, r, node) for r, (gp, node) in _runner_groups(tree, dtc_group).items()}


def dtc_node(fit: DTCFit) -> Node:
    """The contents of a ``/dtc/runnerN`` group (SPEC §5) from a DTC fit."""
    em = fit.error_map
    attrs = {"reference": fit.reference, "n_points": int(len(fit.segments)),
             "raw_rmse": float(fit.raw_rmse)}
    if np.isfinite(fit.calibrated_rmse):
        attrs["calibrated_rmse"] = float(fit.calibrated_rmse)
    return Node(attrs=attrs, datasets={
        "omega": np.asarray(em.omega, dtype=float),
        "tau_target": np.asarray(fit.tau_target, dtype=float),
        "tau_setpoint": np.asarray(fit.tau_setpoint, dtype=float),
        "omega_meas": np.asarray(em.omega, dtype=float),
        "tau_set_meas": np.asarray(em.tau_set, dtype=float),
        "error": np.asarray(em.error, dtype=float),
    })


def write_dtc(fits: Mapping[int | str, DTCFit]) -> Tree:
    """The DTC groups of the fits: runner → fit."""
    return {dtc_group(r): dtc_node(f) for r, f in fits.items()}
