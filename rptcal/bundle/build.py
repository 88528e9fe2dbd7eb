"""``bundle build``: merge stage fragments and the rig into a new immutable bundle version.

Steps (SPEC §4, §5):

1. read the fragments (each must be a ``rptcal.fragment`` whose groups lie under its kind, e.g. a
   ``friction`` fragment only under ``/friction``);
2. merge their groups; two fragments that set the same attribute or dataset of the same group to
   different values conflict (an error naming both and the group) unless ``prefer`` names the one
   to keep; equal values are not a conflict;
3. resolve the emulator friction (SPEC §4.2): with the IM and the AF-PMSM tables of a drivetrain
   the drivetrain table ``omega``, ``tau`` is their sum and ``alpha``, ``beta`` its eq. (10) fit
   with α, β ≥ 0 (:func:`rptcal.friction.drivetrain_friction`, as ``fit-friction``); then
   eq. (9)'s friction term τ_fb (SPEC §4.3, §6): with a DTC map of reference ``shaft`` only the
   AF-PMSM (``eq9_friction = "pmsm"``), else the whole drivetrain (``"drivetrain"``); the table
   the runtime uses is stored as ``omega_fb``, ``tau_fb``;
4. add the rig (``/rig``) and the provenance, check layout and physics (nothing is written if a
   check fails);
5. write ``DIR/NAME-vNNNN.h5`` with N the next free version: the file is written under a temporary
   name and hard-linked onto the final name, which fails if another build took N meanwhile; the
   build then retries with N + 1 (and the new parent). ``parent_sha256`` is the content hash of
   version N − 1. The file is then replaced (an atomic rename) by a copy whose tables are
   labelled (HDF5 dimension scales and ``units``, :mod:`rptcal.bundle.layout.labels`; not part
   of the content hash) and made read-only.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import stat
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from rptcal.bundle.canonical import content_hash, values_equal
from rptcal.bundle.layout import PROVENANCE, ROOT, read_friction, runner_name, split_group, stage_root
from rptcal.bundle.layout.labels import label_file
from rptcal.bundle.schema import (
    EXPECTED_GROUPS,
    SCHEMA,
    CheckReport,
    check_content,
    check_root,
    expected_eq9,
    problems_message,
    rig_tree,
    schema_version_for,
)
from rptcal.console import warn
from rptcal.errors import BundleError, InputError, OutputExistsError
from rptcal.io.atomic import atomic_write
from rptcal.io.fragment import Fragment, provenance_node, read_fragment
from rptcal.io.hdf5tree import Node, Tree, norm_path, read_tree, write_tree
from rptcal.provenance import (
    PROVENANCE_COLUMNS,
    ProvenanceRow,
    command_line,
    creator_version,
    file_sha256,
    git_revision,
)
from rptcal.rig import Rig, load_rig

__all__ = [
    "BuildResult",
    "EXTRA_PROVENANCE_COLUMNS",
    "bundle_file",
    "existing_versions",
    "merge_fragments",
    "resolve_emulator_friction",
    "build",
]

#: Columns of the bundle's ``/provenance`` beyond SPEC §5's five: ``role`` (``input`` — a file a
#: stage read; ``fragment`` — a fragment merged; ``rig`` — the rig file), and for fragment rows
#: the fragment's ``kind``, ``created`` and ``options`` (JSON).
EXTRA_PROVENANCE_COLUMNS = ("role", "kind", "created", "options")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
_MAX_ATTEMPTS = 1000
# Keys of /friction/emulator/runner{i} derived from the two machine tables.
_DERIVED_DATASETS = ("omega", "tau")
_DERIVED_ATTRS = ("alpha", "beta", "alpha_std", "beta_std", "rmse", "fit_offset", "n_plateaus")


@dataclass
class BuildResult:
    """What :func:`build` wrote.

    Attributes
    ----------
    path : Path
        The new bundle ``DIR/NAME-vNNNN.h5``.
    name : str
        The bundle name.
    version : int
        N.
    content_sha256 : str
        Its content hash.
    parent_sha256 : str
        The content hash of version N − 1 (``""`` for version 1).
    report : CheckReport
        The checks of the content (groups present and missing, warnings).
    notes : list of str
        How conflicts and the emulator friction were resolved.
    """

    path: Path
    name: str
    version: int
    content_sha256: str
    parent_sha256: str
    report: CheckReport
    notes: list[str] = field(default_factory=list)

    def summary(self) -> dict:
        """The ``--json`` summary of SPEC §4: ``path``, ``version``, ``content_sha256``."""
        return {"path": str(self.path), "version": self.version,
                "content_sha256": self.content_sha256}


# --------------------------------------------------------------------------------------------------
# versions
# --------------------------------------------------------------------------------------------------


def check_name(name: str) -> str:
    """The bundle name, checked to be a plain file-name stem (letters, digits, ``._-``)."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise InputError(f"--name {name!r}: a bundle name must start with a letter or digit and "
                         "hold only letters, digits, '.', '_' and '-'")
    return name


def bundle_file(out_dir: str | Path, name: str, version: int) -> Path:
    """``DIR/NAME-vNNNN.h5`` (at least four digits)."""
    return Path(out_dir) / f"{name}-v{version:04d}.h5"


def existing_versions(out_dir: str | Path, name: str) -> dict[int, Path]:
    """The versions of bundle ``name`` in ``out_dir``: ``{N: path}`` (empty if none)."""
    pattern = re.compile(rf"{re.escape(name)}-v(\d{{4,}})\.h5")
    found: dict[int, Path] = {}
    try:
        entries = list(os.scandir(out_dir))
    except FileNotFoundError:
        return found
    except NotADirectoryError:
        raise InputError(f"{out_dir}: output is not a folder") from None
    for entry in entries:
        m = pattern.fullmatch(entry.name)
        if m:
            found[int(m.group(1))] = Path(out_dir) / entry.name
    return found


def _parent_hash(path: Path, name: str, version: int) -> str:
    """The content hash of the previous version, checked to be an intact bundle."""
    tree = read_tree(path)
    attrs = tree.get(ROOT, Node()).attrs
    problems = check_root(attrs)
    if problems and problems[0].startswith("not an rptcal bundle"):
        raise BundleError(f"{path}: previous version is {problems[0]}; cannot chain to it")
    computed = content_hash(tree)
    if attrs.get("content_sha256") != computed:
        raise BundleError(f"{path}: previous version fails its content hash (stored "
                          f"{str(attrs.get('content_sha256'))[:12]}…, computed {computed[:12]}…): "
                          "it was modified after it was written; cannot chain to it")
    if attrs.get("name") != name or attrs.get("version") != version:
        warn(f"{path}: holds bundle {attrs.get('name')!r} version {attrs.get('version')!r}, "
             f"not {name!r} version {version}")
    return computed


# --------------------------------------------------------------------------------------------------
# merging
# --------------------------------------------------------------------------------------------------


def _check_fragment_groups(frag: Fragment) -> None:
    for gp in frag.groups:
        parts = split_group(gp)
        if not parts or parts[0] != frag.kind:
            raise BundleError(f"{frag.path}: a '{frag.kind}' fragment may only hold groups under "
                              f"{stage_root(frag.kind)}, but holds {norm_path(gp)}")


def _same_file(a: str | Path, b: str | Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return Path(a).resolve() == Path(b).resolve()


@dataclass
class _Merged:
    tree: Tree
    # (group, "attribute"|"dataset", key) -> indices of the fragments that hold the kept value
    origin: dict[tuple[str, str, str], list[int]]
    notes: list[str]


def merge_fragments(fragments: Sequence[Fragment], prefer: Sequence[int] = ()) -> _Merged:
    """Merge the groups of several fragments.

    Parameters
    ----------
    fragments : sequence of Fragment
        The fragments, in command-line order.
    prefer : sequence of int
        Indices of the fragments whose value wins a conflict.

    Returns
    -------
    _Merged
        The merged tree, where each value came from, and notes on the conflicts resolved.

    Raises
    ------
    BundleError
        Two fragments set the same attribute or dataset of a group to different values and
        ``prefer`` does not decide between them (the message names both fragments, the item and
        the group).
    """
    tree: Tree = {}
    origin: dict[tuple[str, str, str], list[int]] = {}
    conflicts: list[str] = []
    notes: list[str] = []
    preferred = set(prefer)
    for fi, frag in enumerate(fragments):
        for gp_raw, node in frag.groups.items():
            gp = norm_path(gp_raw)
            target = tree.setdefault(gp, Node())
            for kind, src, dst in (("attribute", node.attrs, target.attrs),
                                   ("dataset", node.datasets, target.datasets)):
                for key, value in src.items():
                    slot = (gp, kind, key)
                    if key not in dst:
                        dst[key] = value
                        origin[slot] = [fi]
                        continue
                    if values_equal(dst[key], value, attribute=kind == "attribute"):
                        origin[slot].append(fi)
                        continue
                    holders = origin[slot]
                    held_pref = any(h in preferred for h in holders)
                    new_pref = fi in preferred
                    first = fragments[holders[0]].path
                    if new_pref and not held_pref:
                        dst[key] = value
                        origin[slot] = [fi]
                        notes.append(f"{gp}: {kind} '{key}' taken from {frag.path} (--prefer) "
                                     f"over {first}")
                    elif held_pref and not new_pref:
                        notes.append(f"{gp}: {kind} '{key}' kept from {first} (--prefer) "
                                     f"over {frag.path}")
                    else:
                        why = ("both are given with --prefer" if new_pref
                               else "give --prefer with the one to keep")
                        conflicts.append(f"conflicting fragments: {first} and {frag.path} both "
                                         f"set {kind} '{key}' in {gp} to different values ({why})")
    if conflicts:
        more = f" (and {len(conflicts) - 1} more conflicts)" if len(conflicts) > 1 else ""
        raise BundleError(conflicts[0] + more)
    return _Merged(tree=tree, origin=origin, notes=notes)


# --------------------------------------------------------------------------------------------------
# emulator friction
# --------------------------------------------------------------------------------------------------


def resolve_emulator_friction(tree: Tree, origin: dict[tuple[str, str, str], list[int]],
                              fragments: Sequence[Fragment] = ()) -> list[str]:
    """Form the drivetrain friction table and eq. (9)'s τ_fb table of each emulator drivetrain.

    Modifies ``tree`` in place. In ``/friction/emulator/runner{i}`` with both machine tables it
    sets the drivetrain table ``omega``, ``tau`` = IM + AF-PMSM
    and its eq. (10) fit (``alpha``, ``beta``, ``alpha_std``, ``beta_std``, ``rmse``,
    ``fit_offset``, ``n_plateaus``; :func:`rptcal.friction.drivetrain_friction`, with α, β ≥ 0 as
    ``fit-friction``), unless one fragment supplied the two machine tables and the
    drivetrain table together (then its own drivetrain values are kept). Then it records eq. (9)'s
    friction term: ``eq9_friction`` (``"drivetrain"`` or ``"pmsm"``,
    :func:`rptcal.bundle.schema.expected_eq9`), ``eq9_dtc_reference`` and the table ``omega_fb``,
    ``tau_fb`` the runtime uses for τ_fb.

    Parameters
    ----------
    tree : dict
        The merged tree.
    origin : dict
        ``{(group, "attribute"|"dataset", key): fragment indices}`` from :func:`merge_fragments`.
    fragments : sequence of Fragment
        The merged fragments by index (for messages and their ``omega_min`` option).

    Returns
    -------
    list of str
        Notes on what was resolved (warnings are issued through :func:`rptcal.console.warn`).
    """
    from rptcal.friction import DrivetrainFitError, drivetrain_friction

    notes: list[str] = []
    for group in read_friction(tree, "emulator").values():
        gp, node, runner = group.path, group.node, runner_name(group.runner)
        ds = node.datasets
        has_im = {"omega_im", "tau_im"} <= ds.keys()
        has_pm = {"omega_pmsm", "tau_pmsm"} <= ds.keys()
        if has_im and has_pm:
            def sources(key: str, gp: str = gp) -> set[int]:
                return set(origin.get((gp, "dataset", key), []))
            machines = set.intersection(*(sources(k) for k in ("omega_im", "tau_im",
                                                               "omega_pmsm", "tau_pmsm")))
            own = machines & sources("omega") & sources("tau")
            if own:
                who = fragments[min(own)].path if fragments else "a fragment"
                notes.append(f"{gp}: drivetrain friction table as given by {who}")
            else:
                used = sorted(machines | {i for k in ("omega_im", "omega_pmsm")
                                          for i in sources(k)})
                omega_min = max((float(fragments[i].options.get("omega_min", 1.0) or 1.0)
                                 for i in used if i < len(fragments)), default=1.0)
                try:   # the table and its eq. (10) fit with alpha, beta >= 0, as fit-friction
                    dtf = drivetrain_friction(ds["omega_im"], ds["tau_im"], ds["omega_pmsm"],
                                              ds["tau_pmsm"], omega_min=omega_min)
                except InputError as exc:
                    raise BundleError(f"{gp}: cannot form the drivetrain friction table ({exc})"
                                      ) from None
                except DrivetrainFitError as exc:
                    raise BundleError(f"{gp}: cannot fit eq. (10) to the drivetrain table over "
                                      f"the speeds both machines were measured at "
                                      f"({exc.lo:.4g}..{exc.hi:.4g} rad/s): {exc.reason}"
                                      ) from None
                if dtf.fit.constrained:
                    warn(dtf.fit.constraint_note(gp))
                omega, tau, coeffs = dtf.omega, dtf.tau, dtf.fit.attrs()
                for key in _DERIVED_DATASETS:
                    if key in ds:
                        warn(f"{gp}: dataset '{key}' of a fragment replaced by the sum of the "
                             "merged IM and AF-PMSM tables")
                for key in _DERIVED_ATTRS:
                    if key in node.attrs:
                        warn(f"{gp}: attribute '{key}' of a fragment replaced (drivetrain "
                             "friction recomputed from the merged machine tables)")
                        del node.attrs[key]
                ds["omega"], ds["tau"] = omega, tau
                node.attrs.update(coeffs)
                n_im, n_pm = node.attrs.get("n_plateaus_im"), node.attrs.get("n_plateaus_pmsm")
                if isinstance(n_im, int) and isinstance(n_pm, int):
                    node.attrs["n_plateaus"] = n_im + n_pm
                notes.append(f"{gp}: drivetrain friction = IM + AF-PMSM ({omega.size} "
                             f"breakpoints), for information alpha = {coeffs['alpha']:.4g} "
                             f"N·m·s, beta = {coeffs['beta']:.4g} N·m")
        elif has_im or has_pm:
            warn(f"{gp}: only the {'IM' if has_im else 'AF-PMSM'} friction table is present; "
                 "the drivetrain table needs both machines")
        expected, ref = expected_eq9(tree, runner)
        source = ("omega", "tau") if expected == "drivetrain" else ("omega_pmsm", "tau_pmsm")
        for key in ("omega_fb", "tau_fb"):
            if key in ds:
                warn(f"{gp}: dataset '{key}' of a fragment replaced by the resolved eq. (9) table")
                del ds[key]
        if not all(k in ds for k in source):
            warn(f"{gp}: eq. (9) friction term τ_fb is not resolved: the DTC reference "
                 f"'{ref}' calls for the {'AF-PMSM' if expected == 'pmsm' else 'drivetrain'} "
                 "friction table, which is absent")
            continue
        ds["omega_fb"] = np.array(ds[source[0]], copy=True)
        ds["tau_fb"] = np.array(ds[source[1]], copy=True)
        node.attrs["eq9_friction"] = expected
        node.attrs["eq9_dtc_reference"] = ref
        notes.append(f"{gp}: eq. (9) τ_fb = {expected} friction (DTC reference {ref})")
    return notes


# --------------------------------------------------------------------------------------------------
# provenance
# --------------------------------------------------------------------------------------------------


def _provenance(fragments: Sequence[Fragment], rig_path: str, command: str,
                version: str) -> Node:
    rows: list[ProvenanceRow] = []
    extra: list[tuple[str, str, str, str]] = []
    for frag in fragments:
        fname = Path(frag.path).name
        for r in frag.provenance:
            rows.append(ProvenanceRow(r.path, r.sha256, r.fragment or fname, r.command,
                                      r.creator_version))
            extra.append(("input", "", "", ""))
        rows.append(ProvenanceRow(frag.path, file_sha256(frag.path), fname, frag.command,
                                  str(frag.attrs.get("creator_version", ""))))
        extra.append(("fragment", frag.kind, str(frag.attrs.get("created", "")),
                      str(frag.attrs.get("options", "{}"))))
    rows.append(ProvenanceRow(rig_path, file_sha256(rig_path), "", command, version))
    extra.append(("rig", "", "", ""))
    node = provenance_node(rows)
    for i, col in enumerate(EXTRA_PROVENANCE_COLUMNS):
        node.datasets[col] = np.array([e[i] for e in extra], dtype=object)
    node.attrs["columns"] = [*PROVENANCE_COLUMNS, *EXTRA_PROVENANCE_COLUMNS]
    return node


# --------------------------------------------------------------------------------------------------
# build
# --------------------------------------------------------------------------------------------------


def _read_fragments(paths: Sequence[str | Path]) -> tuple[list[Fragment], list[int]]:
    """The fragments (a file given twice, or two files of equal content, merged once) and the
    index of each given path's fragment."""
    frags: list[Fragment] = []
    index_of: list[int] = []
    seen: dict[str, int] = {}
    for p in paths:
        frag = read_fragment(p)
        _check_fragment_groups(frag)
        digest = file_sha256(p)
        if digest in seen:
            warn(f"{p}: same content as {frags[seen[digest]].path}; merged once")
            index_of.append(seen[digest])
            continue
        seen[digest] = len(frags)
        index_of.append(len(frags))
        frags.append(frag)
    return frags, index_of


def _prefer_indices(prefer: Sequence[str | Path], paths: Sequence[str | Path],
                    index_of: Sequence[int]) -> list[int]:
    indices = []
    for p in prefer:
        hits = [index_of[k] for k, q in enumerate(paths) if _same_file(p, q)]
        if not hits:
            raise InputError(f"--prefer {p}: not one of the fragments being merged")
        indices.extend(hits)
    return indices


def _read_only(path: Path) -> None:
    with contextlib.suppress(OSError):
        mode = stat.S_IMODE(path.stat().st_mode)
        path.chmod(mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))


def _write_bundle(path: Path, tree: Tree, labels: bool) -> None:
    """Write the bundle file exclusively (a hard link onto ``path``), then, if asked, replace it
    by a labelled copy (an atomic rename: a reader sees one file or the other, both of the same
    content hash; the file is never modified in place)."""
    write_tree(path, tree, force=False)
    if labels:
        with atomic_write(path, force=True) as tmp:
            shutil.copyfile(path, tmp)
            label_file(tmp)


def build(fragments: Sequence[str | Path], rig: str | Path, name: str, out_dir: str | Path, *,
          prefer: Sequence[str | Path] = (), require_complete: bool = False,
          labels: bool = True) -> BuildResult:
    """Merge fragments and the rig into the next version ``DIR/NAME-vNNNN.h5`` of a bundle.

    Parameters
    ----------
    fragments : sequence of path
        Stage fragments (``build-tables``, ``fit-friction``, ``identify-inertia``,
        ``calibrate-dtc`` outputs), at least one.
    rig : path
        The rig file (SPEC §2); stored in ``/rig``.
    name : str
        Bundle name, the stem of the file name.
    out_dir : path
        Folder of the bundle versions (created if needed).
    prefer : sequence of path
        Fragments whose values win conflicts with the others.
    require_complete : bool
        Fail unless every stage group of :data:`rptcal.bundle.schema.EXPECTED_GROUPS` is present
        and the eq. (9) friction term of each emulator drivetrain is resolved.
    labels : bool
        Label the tables (dimension scales and ``units``, :mod:`rptcal.bundle.layout.labels`;
        outside the content hash).

    Returns
    -------
    BuildResult

    Raises
    ------
    InputError
        A missing fragment or rig file, a bad name, ``--prefer`` naming no fragment.
    ConfigError
        An invalid rig file.
    BundleError
        A file that is no fragment, conflicting fragments, a failed layout or physics check, an
        incomplete bundle with ``require_complete``, or a previous version that fails its hash.
    """
    check_name(name)
    paths = list(fragments)
    if not paths:
        raise InputError("bundle build: no fragment given")
    rig_path = str(rig)
    rig_obj: Rig = load_rig(rig_path)
    frags, index_of = _read_fragments(paths)
    preferred = _prefer_indices(prefer, paths, index_of)
    merged = merge_fragments(frags, preferred)
    notes = list(merged.notes)
    notes += resolve_emulator_friction(merged.tree, merged.origin, frags)

    default_cmd = " ".join(["rptcal", "bundle", "build", *map(str, paths), "--rig", rig_path,
                            "--name", name, "-o", str(out_dir),
                            *[a for p in prefer for a in ("--prefer", str(p))]])
    command = command_line(default=default_cmd)
    cversion = creator_version()
    content: Tree = {**rig_tree(rig_obj), **merged.tree,
                     PROVENANCE: _provenance(frags, rig_path, command, cversion)}

    report = check_content(content)
    if report.errors:
        raise BundleError(problems_message(f"bundle {name}", report.errors))
    if require_complete and not report.complete:
        gaps = [f"{g}: missing" for g in report.missing] + report.unresolved
        raise BundleError(problems_message(f"bundle {name} is incomplete (--require-complete)",
                                           gaps))
    for w in report.warnings:
        warn(w)
    if report.missing:
        warn(f"bundle {name}: {len(report.missing)} of {len(EXPECTED_GROUPS)} stage groups absent "
             f"({', '.join(report.missing)})")

    rev = git_revision()
    for _ in range(_MAX_ATTEMPTS):
        versions = existing_versions(out_dir, name)
        version = max(versions, default=0) + 1
        parent = _parent_hash(versions[version - 1], name, version - 1) if version > 1 else ""
        root = Node(attrs={
            "schema": SCHEMA,
            "schema_version": schema_version_for(content),   # 1.1 with four-quadrant tables
            "name": name,
            "version": version,
            "created": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "creator": "rptcal",
            "creator_version": cversion,
            "git_revision": rev,
            "parent_sha256": parent,
        })
        tree: Tree = {ROOT: root, **content}
        digest = content_hash(tree)
        root.attrs["content_sha256"] = digest
        path = bundle_file(out_dir, name, version)
        try:
            _write_bundle(path, tree, labels)  # exclusive: a hard link onto the final name
        except OutputExistsError:
            continue  # another build took this version meanwhile: take the next one
        _read_only(path)
        return BuildResult(path=path, name=name, version=version, content_sha256=digest,
                           parent_sha256=parent, report=report, notes=notes)
    raise BundleError(f"{out_dir}: no free version of bundle {name} after {_MAX_ATTEMPTS} "
                      "attempts")
