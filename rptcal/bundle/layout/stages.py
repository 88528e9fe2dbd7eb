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
from rptcal.errors import BundleError
from rptcal.io.hdf5tree import Node, Tree, norm_path

if TYPE_CHECKING:
    from rptcal.dtc import DTCCalibration, DTCErrorMap, DTCFit
    from rptcal.friction import FrictionTable, LinearFriction
    from rptcal.tables import TableSet

__all__ = [
    "FRICTION_TABLES",
    "StageGroup",
    "FrictionGroup",
    "InertiaGroup",
    "DTCGroup",
    "has_tables",
    "read_tables",
    "write_tables",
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
        modes[mode] = ModeTables(mode, runners[0], runners[1])
    if not modes:
        raise BundleError(f"{where}: no {tables_pattern()} groups")
    return TableSet(modes)


def write_tables(tables: TableSet) -> Tree:
    """The groups ``/tables/<mode>/<runner>`` (datasets of SPEC §4.1, the stored attrs)."""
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
    return tree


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
