"""Labels of a bundle's tables: HDF5 dimension scales and ``units`` attributes (issue #17).

A bundle's tables carry labels so that netCDF readers (xarray with the h5netcdf engine), HDFView
and h5py show them with named axes and units:

* every breakpoint vector is an HDF5 *dimension scale* (attributes ``CLASS`` =
  ``"DIMENSION_SCALE"``, ``NAME`` = the dataset's name, ``REFERENCE_LIST``);
* every table has its axes attached to its breakpoint vectors (attribute ``DIMENSION_LIST``):
  ``Ch``, ``eta`` on (``zeta``, ``lambda``), ``lambda_min``, ``lambda_max`` on ``zeta``; the DTC
  map ``tau_setpoint`` on (``tau_target``, ``omega``) and ``error`` on (``tau_set_meas``,
  ``omega_meas``); the four-quadrant ``WH``, ``WB``, ``source`` on (``psi``, ``x``); each
  emulator friction table ``tau*`` on its ``omega*``;
* every labelled dataset has a text attribute ``units`` (SI, rptcal's spelling: ``"1"``,
  ``"rad"``, ``"rad/s"``, ``"N·m"``, ``"s"``, ``"m"``).

The labels are **derived**: a pure function of the group path, the dataset names and their
shapes (:func:`dataset_labels`; the units are the schema's, and in a four-quadrant group equal to
its ``units_<dataset>`` group attributes). They add nothing that the bundle's content does not
already say, which decides how they relate to the content hash:

* the canonical serialisation (:mod:`rptcal.bundle.canonical`) is defined on the tree of groups,
  group attributes and datasets; dataset attributes are not part of it. So it leaves every label
  out — ``CLASS``, ``NAME``, ``REFERENCE_LIST``, ``DIMENSION_LIST`` (whose values are HDF5 object
  references, file addresses without a stable byte form) and ``units`` alike — and a labelled
  bundle has the content hash of the same bundle without labels;
* instead, the check of objects the hash does not cover (:func:`foreign_objects`, used by
  ``bundle validate`` and the loader) accepts a dataset attribute only when it is exactly the
  label derived here: the right set of attributes, the derived ``units``, and references to the
  derived datasets. Any other dataset attribute, a label with another value or one pointing at
  another dataset is refused as before ("dataset attributes are not part of a bundle"). A
  bundle without labels — every bundle written before issue #17 — is valid unchanged.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import h5py
import numpy as np
from h5py import h5a, h5d, h5ds, h5g, h5l, h5o

from rptcal.bundle.layout.paths import split_group

__all__ = ["Label", "LABEL_ATTRS", "dataset_labels", "label_file", "label_open_file",
           "label_problems", "foreign_objects"]

#: The dataset attributes a label may consist of.
LABEL_ATTRS = frozenset({"units", "CLASS", "NAME", "REFERENCE_LIST", "DIMENSION_LIST"})
#: A breakpoint vector: its own axis (a dimension scale).
SCALE = "scale"

# dataset name -> (units, SCALE | the names of the scales of its axes | () for units only)
_TABLES = {"lambda": ("1", SCALE), "zeta": ("1", SCALE), "Ch": ("1", ("zeta", "lambda")),
           "eta": ("1", ("zeta", "lambda")), "lambda_min": ("1", ("zeta",)),
           "lambda_max": ("1", ("zeta",))}
_FOUR_QUADRANT = {"x": ("rad", SCALE), "psi": ("rad", SCALE), "WH": ("1", ("psi", "x")),
                  "WB": ("1", ("psi", "x")), "source": ("1", ("psi", "x"))}
_DTC = {"omega": ("rad/s", SCALE), "tau_target": ("N·m", SCALE),
        "tau_setpoint": ("N·m", ("tau_target", "omega")), "omega_meas": ("rad/s", SCALE),
        "tau_set_meas": ("N·m", SCALE), "error": ("N·m", ("tau_set_meas", "omega_meas"))}
_PLATEAUS = {"plateau_omega": "rad/s", "plateau_tau": "N·m", "plateau_std": "N·m",
             "plateau_duration": "s"}
_FRICTION_EMULATOR = {
    **{f"omega{s}": ("rad/s", SCALE) for s in ("", "_im", "_pmsm", "_fb")},
    **{f"tau{s}": ("N·m", (f"omega{s}",)) for s in ("", "_im", "_pmsm", "_fb")},
    **{f"{k}{s}": (u, ()) for k, u in _PLATEAUS.items() for s in ("_im", "_pmsm")},
}
_FRICTION_HYDRAULIC = {k: (u, ()) for k, u in _PLATEAUS.items()}
_CONDUIT = {"segment_length": ("m", ()), "segment_diameter": ("m", ())}


@dataclass(frozen=True)
class Label:
    """The label of one dataset.

    Attributes
    ----------
    units : str
        The ``units`` attribute (SI).
    scale : bool
        The dataset is a dimension scale (a breakpoint vector).
    dims : tuple of str
        The names of the scales attached to its axes, in axis order (empty: none).
    """

    units: str
    scale: bool = False
    dims: tuple[str, ...] = ()

    @property
    def attrs(self) -> frozenset[str]:
        """The attribute names this label consists of."""
        out = {"units"}
        if self.scale:
            out |= {"CLASS", "NAME", "REFERENCE_LIST"}
        if self.dims:
            out.add("DIMENSION_LIST")
        return frozenset(out)


def _rules(group: str) -> Mapping[str, tuple[str, Any]]:
    parts = split_group(group)
    if len(parts) == 3 and parts[0] == "tables":
        return _TABLES
    if len(parts) == 4 and parts[0] == "tables" and parts[3] == "four_quadrant":
        return _FOUR_QUADRANT
    if len(parts) == 2 and parts[0] == "dtc":
        return _DTC
    if len(parts) == 3 and parts[:2] == ["friction", "emulator"]:
        return _FRICTION_EMULATOR
    if len(parts) == 3 and parts[:2] == ["friction", "hydraulic"]:
        return _FRICTION_HYDRAULIC
    if parts == ["rig", "conduit"]:
        return _CONDUIT
    return {}


def dataset_labels(group: str, datasets: Mapping[str, tuple[tuple[int, ...], str]]) \
        -> dict[str, Label]:
    """The labels of a group's datasets, derived from the layout.

    A breakpoint vector is a scale when it is 1-D and numeric; a table's axis gets its scale
    when the scale is present and as long as the axis (a table of another shape stays without
    dimension scales); ``units`` go on every numeric dataset the layout names.

    Parameters
    ----------
    group : str
        The group path (``/tables/pump/runner1``).
    datasets : mapping
        ``{name: (shape, dtype kind)}`` of the group's datasets.

    Returns
    -------
    dict
        ``{name: Label}`` for the datasets that get a label.
    """
    rules = _rules(group)
    numeric = {n: shape for n, (shape, kind) in datasets.items() if kind in "biuf" and n in rules}
    scales = {n for n, shape in numeric.items() if rules[n][1] == SCALE and len(shape) == 1}
    out: dict[str, Label] = {}
    for name, shape in numeric.items():
        units, role = rules[name]
        if role == SCALE:
            out[name] = Label(units, scale=name in scales)
            continue
        dims = tuple(role)
        ok = bool(dims) and len(shape) == len(dims) and all(
            d in scales and numeric[d][0] == n for d, n in zip(dims, shape, strict=True))
        out[name] = Label(units, dims=dims if ok else ())
    return out


def label_file(path: str | os.PathLike) -> int:
    """Attach the derived labels (:func:`dataset_labels`) to every group of an HDF5 file.

    Parameters
    ----------
    path : path
        A bundle file, writable (before it is made read-only).

    Returns
    -------
    int
        The number of datasets labelled.
    """
    with h5py.File(path, "r+") as fh:
        return label_open_file(fh)


def label_open_file(fh: h5py.File) -> int:
    """:func:`label_file` on an open, writable file."""
    groups = [fh] + [obj for obj in _walk(fh) if isinstance(obj, h5py.Group)]
    n = 0
    for grp in groups:
        labels = dataset_labels(grp.name, _group_shapes(grp.id, _rules(grp.name)))
        for name, lab in labels.items():
            if lab.scale:
                grp[name].make_scale(name)
        for name, lab in labels.items():
            ds = grp[name]
            for axis, scale in enumerate(lab.dims):
                ds.dims[axis].attach_scale(grp[scale])
            ds.attrs["units"] = lab.units
            n += 1
    return n


def _walk(fh: h5py.File) -> list[Any]:
    found: list[Any] = []
    fh.visititems(lambda _name, obj: found.append(obj))
    return found


def _text(value: Any) -> str | None:
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, bytes | np.bytes_):
        return bytes(value).decode("utf-8", "replace")
    if isinstance(value, str):
        return value
    return None


def _read_attr(obj: Any, name: str) -> Any:
    """An attribute of a low-level object id (None if absent or unreadable)."""
    key = name.encode()
    try:
        if not h5a.exists(obj, key):
            return None
        attr = h5a.open(obj, key)
        buf = np.empty(attr.shape, dtype=attr.dtype)
        attr.read(buf)
    except (OSError, TypeError, ValueError, KeyError):
        return None
    return buf


def _group_shapes(gid: Any, names: Iterable[str]) -> dict[str, tuple[tuple[int, ...], str]]:
    """``{name: (shape, dtype kind)}`` of those of ``names`` that are datasets of the group."""
    out = {}
    for name in names:
        key = name.encode()
        if not gid.links.exists(key):
            continue
        try:
            d = h5d.open(gid, key)
        except (KeyError, ValueError, TypeError):   # a group of that name
            continue
        out[name] = (tuple(d.shape), d.dtype.kind)
    return out


class _Checker:
    """The label checks of one open file, with the derived labels cached per group."""

    def __init__(self, fh: h5py.File) -> None:
        self.fh = fh
        self.labels: dict[str, dict[str, Label]] = {}

    def group_labels(self, gp: str) -> dict[str, Label]:
        if gp not in self.labels:
            gid = h5g.open(self.fh.id, (gp or ".").encode())
            self.labels[gp] = dataset_labels("/" + gp, _group_shapes(gid, _rules("/" + gp)))
        return self.labels[gp]

    def problems(self, name: str) -> list[str]:
        gp, _, base = name.rpartition("/")
        where = f"/{name}"
        labels = self.group_labels(gp)
        lab = labels.get(base)
        did = h5d.open(self.fh.id, name.encode())
        present = {n for n in LABEL_ATTRS if h5a.exists(did, n.encode())}
        n_attrs = h5a.get_num_attrs(did)
        allowed = lab.attrs if lab is not None else frozenset()
        if lab is None or n_attrs > len(present) or not present <= allowed:
            extra = sorted(set(self.fh[name].attrs) - allowed)
            return [f"{where}: dataset attributes are not part of a bundle ({', '.join(extra)}; "
                    "only the labels derived from the layout are allowed)"]
        if present != lab.attrs:
            return [f"{where}: incomplete label (missing {', '.join(sorted(lab.attrs - present))})"]
        try:
            return self._label_problems(where, gp, base, did, lab, labels)
        except (OSError, TypeError, ValueError, KeyError) as exc:
            return [f"{where}: malformed label ({exc})"]

    def _label_problems(self, where: str, gp: str, base: str, did: Any, lab: Label,
                        labels: Mapping[str, Label]) -> list[str]:
        problems = []
        units = _text(_read_attr(did, "units"))
        if units != lab.units:
            problems.append(f"{where}: units = {units!r}, the layout says {lab.units!r}")
        if lab.scale:
            n_refs = h5a.open(did, b"REFERENCE_LIST").shape
            expected = sum(d == base for other in labels.values() for d in other.dims)
            if not h5ds.is_scale(did) or _text(h5ds.get_scale_name(did)) != base \
                    or n_refs != (expected,):
                problems.append(f"{where}: not the dimension scale '{base}' of the layout (or "
                                "attached to other axes than the layout's)")
        for axis, scale in enumerate(lab.dims):
            sid = h5d.open(self.fh.id, f"{gp}/{scale}".encode() if gp else scale.encode())
            if h5ds.get_num_scales(did, axis) != 1 or not h5ds.is_attached(did, sid, axis):
                problems.append(f"{where}: axis {axis} is not attached to exactly the scale "
                                f"'{scale}' of the layout")
        return problems


def label_problems(fh: h5py.File, name: str) -> list[str]:
    """What is wrong with the attributes of one dataset, measured against its derived label.

    Parameters
    ----------
    fh : h5py.File
        The open file.
    name : str
        The dataset's path in the file (``tables/pump/runner1/Ch``); one without attributes has
        no problem.

    Returns
    -------
    list of str
        One line per problem, naming the dataset.
    """
    name = name.strip("/")
    if not h5a.get_num_attrs(h5d.open(fh.id, name.encode())):
        return []
    return _Checker(fh).problems(name)


_LINK_NAMES = {h5l.TYPE_SOFT: "SoftLink", h5l.TYPE_EXTERNAL: "ExternalLink"}


def foreign_objects(path: str | os.PathLike | Any) -> list[str]:
    """Objects in a bundle file that its tree (and so the content hash) does not cover.

    Links and named datatypes are refused; a dataset attribute only where it is not the derived
    label of its dataset (see the module docstring). Walks the file with HDF5's own visitors:
    about 4 ms for the synthetic rig's bundle without labels, 35 ms with its 98 labelled datasets
    (``benchmarks/bench_bundle_labels.py``; the check before labels took 47 ms).

    Parameters
    ----------
    path : path or file-like
        The bundle file.

    Returns
    -------
    list of str
        One line per problem (empty: nothing foreign).
    """
    found: list[str] = []
    with h5py.File(path, "r") as fh:
        links: list[tuple[bytes, int]] = []
        fh.id.links.visit(lambda n, info: links.append((n, info.type)), info=True)
        checker = _Checker(fh)
        # every link in visit order (as h5py's visititems_links): a dataset reached by two hard
        # links is checked under both names, as the loader always did
        for raw, kind in links:
            name = raw.decode("utf-8", "surrogateescape")
            if kind != h5l.TYPE_HARD:
                found.append(f"/{name}: a link ({_LINK_NAMES.get(kind, 'of an unknown type')}) "
                             "is not allowed in a bundle")
                continue
            info = h5o.get_info(fh.id, raw)
            if info.type == h5o.TYPE_DATASET and info.num_attrs:
                found.extend(checker.problems(name))
            elif info.type == h5o.TYPE_NAMED_DATATYPE:
                found.append(f"/{name}: a named datatype is not part of a bundle")
    return found
