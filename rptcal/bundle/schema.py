"""The checks of a bundle (SPEC §5, schema 1): structure, shapes and physics.

The group paths live in :mod:`rptcal.bundle.layout`; a bundle holds (see docs/bundle-schema.md
for the full description)::

    /                                   attrs schema, schema_version, name, version, created,
                                        creator, creator_version, git_revision, parent_sha256,
                                        content_sha256
    /rig/{machine,conduit,limits}       attrs: every rig-file value; /rig/conduit datasets
                                        segment_length, segment_diameter [m];
                                        /rig/conduit/minor_losses attrs: name → k [-]
    /tables/{pump,turbine}/runner{1,2}  datasets lambda, zeta, Ch, eta, lambda_min, lambda_max
    /tables/{pump,turbine}/runner{1,2}/four_quadrant   (schema 1.1, optional) datasets x, psi,
                                        WH, WB, source; attrs frame, extrapolated_zones,
                                        method, units_<dataset>
    /friction/hydraulic/runner{1,2}     attrs alpha, beta, alpha_std, beta_std
    /friction/emulator/runner{1,2}      datasets omega, tau, omega_im, tau_im, omega_pmsm,
                                        tau_pmsm, omega_fb, tau_fb; attrs alpha, beta,
                                        eq9_friction ("drivetrain" | "pmsm"), eq9_dtc_reference
    /inertia/{hydraulic,emulator}/runner{1,2}  attrs J, J_std, n_tests
    /dtc/runner{1,2}                    attrs reference; datasets omega, tau_target, tau_setpoint,
                                        omega_meas, tau_set_meas, error
    /provenance                         one row per input (string datasets of equal length)

Only ``/rig`` and ``/provenance`` are required; a stage group that is absent makes the bundle
*incomplete* (a warning at build time, an error with ``--require-complete``), a stage group that
is present must hold its required items and pass the physics checks of SPEC §5.

Schema versions: 1.0 is the layout above without the four-quadrant groups; 1.1 adds them
(issue #16). A bundle is written with the lowest version that describes it
(:func:`schema_version_for`), so a bundle without four-quadrant tables is still 1.0, and every
1.x bundle loads (a 1.0 bundle's ``tables[mode].four_quadrant`` is None).
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rptcal.bundle.canonical import values_equal
from rptcal.bundle.four_quadrant_checks import four_quadrant_problems
from rptcal.bundle.layout import (
    BUNDLE_SCHEMA,
    EXPECTED_GROUPS,
    FRICTION_TABLES,
    PROVENANCE,
    ROOT,
    STAGE_GROUPS,
    TOP_GROUPS,
    dtc_group,
    has_four_quadrant,
    split_group,
)
from rptcal.bundle.layout import read_rig as rig_from_bundle
from rptcal.bundle.layout import write_rig as rig_tree
from rptcal.conventions import MODES, RUNNERS, SETUPS
from rptcal.errors import BundleError
from rptcal.io.hdf5tree import Node, norm_path
from rptcal.provenance import PROVENANCE_COLUMNS
from rptcal.tables.tableset import TABLE_DATASETS

__all__ = [
    "SCHEMA",
    "SCHEMA_VERSION",
    "SCHEMA_VERSION_BASE",
    "schema_version_for",
    "MODES",
    "RUNNERS",
    "SETUPS",
    "STAGE_GROUPS",
    "EXPECTED_GROUPS",
    "ROOT_ATTRS",
    "EQ9_CHOICES",
    "CheckReport",
    "rig_tree",
    "rig_from_bundle",
    "expected_eq9",
    "check_root",
    "check_content",
    "check_tree",
    "problems_message",
]

SCHEMA = BUNDLE_SCHEMA
#: The newest schema version this rptcal writes and reads (1.1: four-quadrant tables).
SCHEMA_VERSION = "1.1"
#: The version of a bundle without four-quadrant tables.
SCHEMA_VERSION_BASE = "1.0"
ROOT_ATTRS = ("schema", "schema_version", "name", "version", "created", "creator",
              "creator_version", "git_revision", "parent_sha256", "content_sha256")
DTC_REFERENCES = ("shaft", "airgap")
#: eq. (9) friction term τ_fb: the whole drivetrain (IM + AF-PMSM) or only the AF-PMSM.
EQ9_CHOICES = ("drivetrain", "pmsm")
#: (omega, tau) dataset names of the 1-D friction tables of an emulator drivetrain.
EMULATOR_TABLES = FRICTION_TABLES
_HEX64 = re.compile(r"[0-9a-f]{64}")
_COEFF = re.compile(r"(alpha|beta)(_im|_pmsm|_fb)?")


# --------------------------------------------------------------------------------------------------
# checks
# --------------------------------------------------------------------------------------------------


@dataclass
class CheckReport:
    """The result of checking a bundle tree.

    Attributes
    ----------
    errors : list of str
        Problems that make the bundle invalid (one line each, naming group and item).
    warnings : list of str
        Things worth knowing that do not invalidate the bundle (unknown groups…).
    present : list of str
        The stage groups of :data:`EXPECTED_GROUPS` that the bundle holds.
    missing : list of str
        The stage groups of :data:`EXPECTED_GROUPS` that it does not hold.
    unresolved : list of str
        Present groups that lack something the emulator needs (e.g. an unresolved eq. 9 τ_fb).
    """

    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    present: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    unresolved: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No errors."""
        return not self.errors

    @property
    def complete(self) -> bool:
        """Every stage group present and nothing unresolved."""
        return not self.missing and not self.unresolved


def problems_message(source: str, problems: list[str]) -> str:
    """One line: the first problem, prefixed by ``source``, and how many more there are."""
    more = f" (and {len(problems) - 1} more problem{'s' if len(problems) > 2 else ''})" \
        if len(problems) > 1 else ""
    return f"{source}: {problems[0]}{more}"


def _fmt(x: Any) -> str:
    try:
        return f"{float(x):.6g}"
    except (TypeError, ValueError):
        return repr(x)


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def _numeric(rep: CheckReport, where: str, name: str, arr: Any) -> np.ndarray | None:
    a = np.asarray(arr)
    if a.dtype.kind not in "iuf":
        rep.errors.append(f"{where}: '{name}' must be numeric, has type {a.dtype}")
        return None
    return a.astype(float, copy=False)


def _breakpoints(rep: CheckReport, where: str, name: str, arr: Any, min_len: int = 1) \
        -> np.ndarray | None:
    """A breakpoint vector: 1-D, finite, strictly increasing, at least ``min_len`` long."""
    a = _numeric(rep, where, name, arr)
    if a is None:
        return None
    if a.ndim != 1:
        rep.errors.append(f"{where}: '{name}' must be 1-D, has shape {a.shape}")
        return None
    if a.size < min_len:
        rep.errors.append(f"{where}: '{name}' has {a.size} value(s), needs at least {min_len}")
        return None
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        rep.errors.append(f"{where}: '{name}'[{bad[0]}] = {_fmt(a[bad[0]])} is not finite")
        return None
    steps = np.flatnonzero(~(np.diff(a) > 0))
    if steps.size:
        i = steps[0] + 1
        rep.errors.append(f"{where}: '{name}' is not strictly increasing at [{i}] "
                          f"({_fmt(a[i - 1])} then {_fmt(a[i])})")
        return None
    return a


def _finite_all(rep: CheckReport, where: str, name: str, a: np.ndarray) -> bool:
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        idx = ", ".join(str(int(i)) for i in bad[0])
        rep.errors.append(f"{where}: '{name}'[{idx}] = {_fmt(a[tuple(bad[0])])} is not finite")
        return False
    return True


def _no_inf(rep: CheckReport, where: str, name: str, a: np.ndarray) -> bool:
    bad = np.argwhere(np.isinf(a))
    if bad.size:
        idx = ", ".join(str(int(i)) for i in bad[0])
        rep.errors.append(f"{where}: '{name}'[{idx}] = {_fmt(a[tuple(bad[0])])} is infinite")
        return False
    return True


def _attr_number(rep: CheckReport, where: str, node: Node, name: str, *,
                 required: bool = True) -> float | None:
    if name not in node.attrs:
        if required:
            rep.errors.append(f"{where}: missing attribute '{name}'")
        return None
    value = node.attrs[name]
    if not _is_number(value):
        rep.errors.append(f"{where}: attribute '{name}' must be a number, got {value!r}")
        return None
    return float(value)


def _nonneg(rep: CheckReport, where: str, node: Node, name: str, *, required: bool = True,
            allow_nan: bool = False) -> None:
    v = _attr_number(rep, where, node, name, required=required)
    if v is None or (allow_nan and math.isnan(v)):
        return
    if not (math.isfinite(v) and v >= 0.0):
        rep.errors.append(f"{where}: {name} = {_fmt(v)} must be finite and ≥ 0")


def _check_tables(rep: CheckReport, where: str, node: Node) -> None:
    ds = node.datasets
    missing = [n for n in TABLE_DATASETS if n not in ds]
    if missing:
        rep.errors.append(f"{where}: missing dataset(s) {', '.join(missing)}")
        return
    lam = _breakpoints(rep, where, "lambda", ds["lambda"], min_len=2)
    zeta = _breakpoints(rep, where, "zeta", ds["zeta"], min_len=1)
    if lam is None or zeta is None:
        return
    shape = (zeta.size, lam.size)
    for name in ("Ch", "eta"):
        a = _numeric(rep, where, name, ds[name])
        if a is None:
            continue
        if a.shape != shape:
            rep.errors.append(f"{where}: '{name}' has shape {a.shape}, expected (n_zeta, n_lambda)"
                              f" = {shape}")
            continue
        if not _no_inf(rep, where, name, a):
            continue
        empty = np.flatnonzero(~np.isfinite(a).any(axis=1))
        if empty.size:
            i = empty[0]
            rep.errors.append(f"{where}: '{name}' has no finite value on line [{i}] "
                              f"(zeta = {_fmt(zeta[i])})")
            continue
        if name == "eta":
            fin = np.isfinite(a)
            bad = np.argwhere(fin & ((a <= 0.0) | (a > 1.0)))
            if bad.size:
                i, j = (int(k) for k in bad[0])
                rep.errors.append(f"{where}: 'eta'[{i}, {j}] = {_fmt(a[i, j])} is outside "
                                  f"0 < η ≤ 1 (zeta = {_fmt(zeta[i])}, lambda = {_fmt(lam[j])})")
    limits = {}
    for name in ("lambda_min", "lambda_max"):
        a = _numeric(rep, where, name, ds[name])
        if a is None:
            continue
        if a.shape != (zeta.size,):
            rep.errors.append(f"{where}: '{name}' has shape {a.shape}, expected (n_zeta,) = "
                              f"({zeta.size},)")
            continue
        if _finite_all(rep, where, name, a):
            limits[name] = a
    if len(limits) == 2:
        lo, hi = limits["lambda_min"], limits["lambda_max"]
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            i = bad[0]
            rep.errors.append(f"{where}: lambda_min[{i}] = {_fmt(lo[i])} > lambda_max[{i}] = "
                              f"{_fmt(hi[i])}")
        # The limits are measured λ ranges of lines on the common grid; the margin only absorbs
        # rounding of grid values computed in another order.
        tol = 1e-9 * max(1.0, float(np.max(np.abs(lam))))
        out = np.flatnonzero((lo < lam[0] - tol) | (hi > lam[-1] + tol))
        if out.size:
            i = out[0]
            rep.errors.append(f"{where}: stability limits [{_fmt(lo[i])}, {_fmt(hi[i])}] of line "
                              f"[{i}] lie outside the lambda grid [{_fmt(lam[0])}, "
                              f"{_fmt(lam[-1])}]")


def schema_version_for(tree: Mapping[str, Node]) -> str:
    """The lowest schema version that describes ``tree``: 1.1 with four-quadrant groups, else 1.0."""
    return SCHEMA_VERSION if has_four_quadrant(tree) else SCHEMA_VERSION_BASE


def _check_four_quadrant(rep: CheckReport, tree: Mapping[str, Node]) -> None:
    """The four-quadrant groups (schema 1.1): :func:`rptcal.bundle.four_quadrant_checks.
    four_quadrant_problems`."""
    rep.errors += four_quadrant_problems(tree, SCHEMA_VERSION)


def _check_friction_hydraulic(rep: CheckReport, where: str, node: Node) -> None:
    for name in ("alpha", "beta"):
        _nonneg(rep, where, node, name)
    for name in ("alpha_std", "beta_std"):
        _nonneg(rep, where, node, name, allow_nan=True)


def _table_1d(rep: CheckReport, where: str, node: Node, omega: str, tau: str) -> bool:
    ds = node.datasets
    if omega not in ds and tau not in ds:
        return False
    if omega not in ds or tau not in ds:
        rep.errors.append(f"{where}: '{omega}' and '{tau}' must come together "
                          f"(only '{omega if omega in ds else tau}' present)")
        return False
    w = _breakpoints(rep, where, omega, ds[omega], min_len=1)
    t = _numeric(rep, where, tau, ds[tau])
    if w is None or t is None:
        return False
    if t.shape != w.shape:
        rep.errors.append(f"{where}: '{tau}' has shape {t.shape}, expected the shape of "
                          f"'{omega}' {w.shape}")
        return False
    return _finite_all(rep, where, tau, t)


def expected_eq9(tree: Mapping[str, Node], runner: str) -> tuple[str, str]:
    """The eq. (9) friction term τ_fb that the DTC calibration of ``runner`` calls for.

    With a DTC map of reference ``shaft`` the calibration already makes the shaft torque right,
    so τ_fb counts only the AF-PMSM (``"pmsm"``); with ``airgap`` (the desired torque is the IM
    air-gap torque) or without a DTC map (the drive's own estimate is an air-gap torque) τ_fb is
    the whole drivetrain, IM + AF-PMSM (``"drivetrain"``). SPEC §4.3, §6.

    Parameters
    ----------
    tree : dict
        The bundle tree.
    runner : str
        ``runner1`` or ``runner2``.

    Returns
    -------
    (str, str)
        The choice (``"drivetrain"`` or ``"pmsm"``) and the DTC reference (``"shaft"``,
        ``"airgap"`` or ``"none"``).
    """
    node = tree.get(dtc_group(runner))
    ref = str(node.attrs.get("reference", "")) if node is not None else "none"
    return ("pmsm" if ref == "shaft" else "drivetrain"), ref


def _check_friction_emulator(rep: CheckReport, where: str, node: Node,
                             tree: Mapping[str, Node]) -> None:
    have = {k: _table_1d(rep, where, node, w, t) for k, (w, t) in EMULATOR_TABLES.items()}
    for name, value in node.attrs.items():
        if _COEFF.fullmatch(name):
            _nonneg(rep, where, node, name)
        elif re.fullmatch(r"(alpha|beta)(_im|_pmsm|_fb)?_std", name) and value is not None:
            _nonneg(rep, where, node, name, allow_nan=True)
    ds = node.datasets
    if {"omega_im", "omega_pmsm"} <= ds.keys() and "omega" not in ds:
        rep.errors.append(f"{where}: has the IM and AF-PMSM tables but no drivetrain table "
                          "('omega', 'tau')")
    runner = where.rpartition("/")[2]
    expected, ref = expected_eq9(tree, runner)
    eq9 = node.attrs.get("eq9_friction")
    if eq9 is None:
        rep.unresolved.append(f"{where}: eq. (9) friction term τ_fb is not resolved "
                              f"(needs the {'AF-PMSM' if expected == 'pmsm' else 'drivetrain'} "
                              "friction table)")
        return
    if eq9 not in EQ9_CHOICES:
        rep.errors.append(f"{where}: eq9_friction = {eq9!r}, expected one of "
                          f"{', '.join(EQ9_CHOICES)}")
        return
    if eq9 != expected:
        rep.errors.append(f"{where}: eq9_friction = '{eq9}' but the DTC reference of {runner} is "
                          f"'{ref}', which calls for '{expected}'")
        return
    if not have["fb"]:
        rep.errors.append(f"{where}: eq9_friction = '{eq9}' but no table 'omega_fb', 'tau_fb'")
        return
    src = EMULATOR_TABLES["" if eq9 == "drivetrain" else "pmsm"]
    if not all(n in ds for n in src):
        rep.errors.append(f"{where}: eq9_friction = '{eq9}' but '{src[0]}', '{src[1]}' are absent")
        return
    for fb, s in zip(EMULATOR_TABLES["fb"], src, strict=True):
        if not values_equal(ds[fb], ds[s]):
            rep.errors.append(f"{where}: '{fb}' differs from '{s}' (eq9_friction = '{eq9}')")
            return


def _check_inertia(rep: CheckReport, where: str, node: Node) -> None:
    j = _attr_number(rep, where, node, "J")
    if j is not None and not (math.isfinite(j) and j > 0.0):
        rep.errors.append(f"{where}: J = {_fmt(j)} kg·m² must be finite and > 0")
    n = node.attrs.get("n_tests")
    n_ok = _is_number(n) and math.isfinite(float(n)) and float(n) == int(n) and int(n) >= 1
    # J_std is the sample standard deviation of the tests' J: undefined (NaN) for a single
    # test, as identify-inertia writes it; with two or more tests it must be a number.
    if n_ok and int(n) > 1 and _is_number(node.attrs.get("J_std")) \
            and math.isnan(float(node.attrs["J_std"])):
        rep.errors.append(f"{where}: J_std = nan with n_tests = {int(n)}: the spread of "
                          f"{int(n)} tests must be finite and ≥ 0 (NaN only for a single test)")
    else:
        _nonneg(rep, where, node, "J_std", allow_nan=True)
    if "n_tests" not in node.attrs:
        rep.errors.append(f"{where}: missing attribute 'n_tests'")
    elif not n_ok:
        rep.errors.append(f"{where}: n_tests = {n!r} must be a whole number ≥ 1")


def _check_dtc(rep: CheckReport, where: str, node: Node) -> None:
    ref = node.attrs.get("reference")
    if ref not in DTC_REFERENCES:
        rep.errors.append(f"{where}: reference = {ref!r}, expected 'shaft' or 'airgap'")
    ds = node.datasets
    missing = [n for n in ("omega", "tau_target", "tau_setpoint", "omega_meas", "tau_set_meas",
                           "error") if n not in ds]
    if missing:
        rep.errors.append(f"{where}: missing dataset(s) {', '.join(missing)}")
        return
    for axes, table, nan_ok in ((("tau_target", "omega"), "tau_setpoint", False),
                                (("tau_set_meas", "omega_meas"), "error", True)):
        rows = _breakpoints(rep, where, axes[0], ds[axes[0]])
        cols = _breakpoints(rep, where, axes[1], ds[axes[1]])
        a = _numeric(rep, where, table, ds[table])
        if rows is None or cols is None or a is None:
            continue
        if a.shape != (rows.size, cols.size):
            rep.errors.append(f"{where}: '{table}' has shape {a.shape}, expected (n_{axes[0]}, "
                              f"n_{axes[1]}) = {(rows.size, cols.size)}")
            continue
        if nan_ok:
            _no_inf(rep, where, table, a)
        else:
            _finite_all(rep, where, table, a)


def _check_provenance(rep: CheckReport, tree: Mapping[str, Node]) -> None:
    node = tree.get(PROVENANCE)
    if node is None:
        rep.errors.append(f"no group {PROVENANCE}")
        return
    lengths = {}
    for col in PROVENANCE_COLUMNS:
        if col not in node.datasets:
            rep.errors.append(f"{PROVENANCE}: missing column '{col}'")
            continue
        a = np.asarray(node.datasets[col])
        if a.ndim != 1:
            rep.errors.append(f"{PROVENANCE}: column '{col}' must be 1-D, has shape {a.shape}")
            continue
        lengths[col] = a.size
    if len(set(lengths.values())) > 1:
        rep.errors.append(f"{PROVENANCE}: columns of different lengths ("
                          + ", ".join(f"{k} {v}" for k, v in lengths.items()) + ")")
        return
    if "sha256" in lengths:
        for i, s in enumerate(np.asarray(node.datasets["sha256"]).tolist()):
            if not _HEX64.fullmatch(str(s)):
                rep.errors.append(f"{PROVENANCE}: row {i + 1}: sha256 {str(s)!r} is not 64 hex "
                                  "digits")
                break


def check_root(attrs: Mapping[str, Any]) -> list[str]:
    """Problems of the root attributes of a bundle (schema, version, hashes); empty if none."""
    errors = []
    schema = attrs.get("schema")
    if schema != SCHEMA:
        errors.append(f"not an rptcal bundle (schema {schema!r}, expected '{SCHEMA}')")
        return errors
    sv = str(attrs.get("schema_version", ""))
    if sv.split(".")[0] != SCHEMA_VERSION.split(".")[0]:
        errors.append(f"bundle schema version {sv!r} is not supported (this rptcal reads "
                      f"{SCHEMA_VERSION.split('.')[0]}.x)")
    for name in ("name", "created", "creator", "creator_version"):
        if not isinstance(attrs.get(name), str) or not attrs.get(name):
            errors.append(f"root attribute '{name}' missing or not text")
    version = attrs.get("version")
    if not (isinstance(version, numbers.Integral) and not isinstance(version, bool)
            and version >= 1):
        errors.append(f"root attribute 'version' = {version!r} must be a whole number ≥ 1")
        version = None
    parent = attrs.get("parent_sha256")
    if not isinstance(parent, str) or (parent and not _HEX64.fullmatch(parent)):
        errors.append(f"root attribute 'parent_sha256' = {parent!r} must be '' or 64 hex digits")
    elif version is not None and (version == 1) != (parent == ""):
        errors.append(f"version {version} with parent_sha256 {parent or 'empty'!r}: version 1 "
                      "has no parent, every later version has one")
    digest = attrs.get("content_sha256")
    if not isinstance(digest, str) or not _HEX64.fullmatch(digest):
        errors.append(f"root attribute 'content_sha256' = {digest!r} is not 64 hex digits")
    return errors


def check_content(tree: Mapping[str, Node]) -> CheckReport:
    """Check everything of a bundle tree but the root: rig, stage groups, provenance.

    Parameters
    ----------
    tree : dict
        ``{group path: Node}``.

    Returns
    -------
    CheckReport
    """
    rep = CheckReport()
    tree = {norm_path(k): v for k, v in tree.items()}
    try:
        rig_from_bundle(tree, source="bundle")
    except BundleError as exc:
        rep.errors.append(str(exc).removeprefix("bundle: "))
    for gp in EXPECTED_GROUPS:
        node = tree.get(gp)
        if node is None:
            rep.missing.append(gp)
            continue
        rep.present.append(gp)
        stage, sub = split_group(gp)[:2]
        if stage == "tables":
            _check_tables(rep, gp, node)
        elif (stage, sub) == ("friction", "hydraulic"):
            _check_friction_hydraulic(rep, gp, node)
        elif (stage, sub) == ("friction", "emulator"):
            _check_friction_emulator(rep, gp, node, tree)
        elif stage == "inertia":
            _check_inertia(rep, gp, node)
        else:
            _check_dtc(rep, gp, node)
    _check_four_quadrant(rep, tree)
    _check_provenance(rep, tree)
    known_levels = {ROOT + "/".join(split_group(g)[:i]) for g in EXPECTED_GROUPS
                    for i in range(1, len(split_group(g)))}
    for gp in sorted(tree):
        parts = gp.split("/")[1:]
        if gp == ROOT or not parts:
            continue
        if parts[0] not in TOP_GROUPS:
            rep.warnings.append(f"{gp}: unknown group (not part of schema {SCHEMA_VERSION})")
        elif parts[0] in STAGE_GROUPS and gp not in EXPECTED_GROUPS:
            # a group at a level the schema defines (e.g. /tables/axial); deeper subgroups of a
            # stage group (per-test data and the like) are the stage's own business
            if gp not in known_levels and gp.rpartition("/")[0] in known_levels:
                rep.warnings.append(f"{gp}: unknown group (not part of schema {SCHEMA_VERSION})")
    return rep


def check_tree(tree: Mapping[str, Node]) -> CheckReport:
    """Check a whole bundle tree: root attributes and content (the hash is not recomputed)."""
    root = tree.get(ROOT, Node())
    rep = check_content(tree)
    rep.errors[:0] = check_root(root.attrs)
    return rep
