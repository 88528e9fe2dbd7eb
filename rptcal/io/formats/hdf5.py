"""HDF5 tables (``.h5``, ``.hdf5``, ``.hdf``): one 1-D dataset per column.

The columns are at the root or under ``group`` (if the root holds no columns but exactly one
group does, that group is used). A dataset attribute ``unit`` (or ``units``) gives the unit of a
column whose name has none. A pandas ``to_hdf`` table in ``fixed`` format is read without
PyTables when its columns are numeric; pandas string blocks are stored as pickled Python
objects, which rptcal never loads, so such a file is refused with a clear message.
"""

from __future__ import annotations

import re
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from rptcal.errors import InputError
from rptcal.io.columns import decode, is_blank
from rptcal.io.suffixes import HDF5_SUFFIXES
from rptcal.io.units import split_unit

__all__ = ["HDF5_SUFFIXES", "HDF5_SIGNATURE", "open_hdf5", "read_hdf5", "attr_str",
           "select_group", "short_error", "write_hdf5", "read_hdf5_metadata"]

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def open_hdf5(source: Path) -> h5py.File:
    """The file opened for reading; a file that is not HDF5 is an InputError."""
    try:
        return h5py.File(source, "r")
    except OSError as exc:
        raise InputError(f"{source}: cannot read as HDF5 (truncated or corrupt file?): "
                         f"{short_error(exc)}") from exc


def short_error(exc: BaseException) -> str:
    """The first line of an exception's message, at most 200 characters."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return text[:200]


def read_hdf5(source: Path, group: str | None, skipped: list[str]) -> dict[str, object]:
    """The column datasets of an HDF5 file (under ``group``); skipped datasets to ``skipped``."""
    with open_hdf5(source) as f:
        try:
            return _hdf5_columns(source, f, group, skipped)
        except (OSError, RuntimeError, KeyError) as exc:
            raise InputError(f"{source}: cannot read as HDF5 (truncated or corrupt file?): "
                             f"{short_error(exc)}") from exc


def attr_str(node, name: str) -> str | None:
    """A text attribute of an HDF5 node (None if absent or not text)."""
    if name not in node.attrs:
        return None
    value = node.attrs[name]
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(-1)[0]
    if isinstance(value, bytes | np.bytes_ | str | np.str_):
        return decode(value)
    return None


def select_group(source: Path, f: h5py.File, group: str | None) -> h5py.Group:
    """The group ``group`` of the file (the root for None)."""
    if group is None:
        return f
    node = f.get(group)
    if node is None:
        groups = [k for k, v in f.items() if isinstance(v, h5py.Group)]
        raise InputError(f"{source}: no group '{group}' (groups: {', '.join(groups) or 'none'})")
    if not isinstance(node, h5py.Group):
        raise InputError(f"{source}: '{group}' is a dataset, expected a group of columns")
    return node


def _hdf5_columns(source: Path, f: h5py.File, group: str | None,
                  skipped: list[str]) -> dict[str, object]:
    node = select_group(source, f, group)
    pandas_node = _find_pandas_group(source, node)
    if pandas_node is not None:
        return _read_pandas_fixed(source, pandas_node)
    columns = _dataset_columns(source, node, skipped)
    if columns or group is not None:
        return columns
    candidates = []
    for name, child in node.items():
        if isinstance(child, h5py.Group):
            sub_skipped: list[str] = []
            sub = _dataset_columns(source, child, sub_skipped)
            if sub:
                candidates.append((name, sub, sub_skipped))
    if len(candidates) == 1:
        skipped.extend(candidates[0][2])
        return candidates[0][1]
    if len(candidates) > 1:
        names = ", ".join(c[0] for c in candidates)
        raise InputError(f"{source}: several groups hold columns ({names}); choose one with "
                         f"group=")
    return {}


def _column_name(name: str, dataset: h5py.Dataset) -> str:
    unit = attr_str(dataset, "unit") or attr_str(dataset, "units")
    if unit and split_unit(name)[1] is None:
        return f"{name} [{unit}]"
    return name


def _dataset_values(dataset: h5py.Dataset):
    if h5py.check_string_dtype(dataset.dtype) is not None:
        return np.asarray(dataset.asstr(errors="replace")[()], dtype=object).reshape(-1)
    if dataset.dtype.kind == "O":
        raise InputError(f"dataset '{dataset.name}' holds variable-length objects")
    return np.asarray(dataset[()]).reshape(-1)


def _is_column(dataset: h5py.Dataset) -> bool:
    shape = dataset.shape
    if shape is None or len(shape) == 0:
        return False
    return sum(1 for s in shape if s != 1) <= 1 and dataset.dtype.kind in "biufSOUcMm"


def _dataset_columns(source: Path, node: h5py.Group, skipped: list[str]) -> dict[str, object]:
    datasets = {k: v for k, v in node.items() if isinstance(v, h5py.Dataset)}
    order = list(datasets)
    declared = node.attrs.get("columns")
    if declared is not None:
        declared = [decode(c) for c in np.asarray(declared).reshape(-1)]
        if sorted(declared) == sorted(k for k in datasets if _is_column(datasets[k])):
            order = declared + [k for k in datasets if k not in declared]
    columns: dict[str, object] = {}
    for name in order:
        dataset = datasets[name]
        if not _is_column(dataset):
            skipped.append(f"{dataset.name} (shape {dataset.shape})")
            continue
        if dataset.dtype.kind == "c":
            raise InputError(f"{source}: dataset '{dataset.name}': complex values are not "
                             f"supported")
        try:
            columns[_column_name(name, dataset)] = _dataset_values(dataset)
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from exc
    return columns


def _find_pandas_group(source: Path, node: h5py.Group) -> h5py.Group | None:
    """The group of a pandas ``to_hdf`` table at ``node`` or directly below it."""
    if attr_str(node, "pandas_type") is not None:
        return node
    found = [child for child in node.values()
             if isinstance(child, h5py.Group) and attr_str(child, "pandas_type") is not None]
    if len(found) > 1:
        names = ", ".join(g.name.lstrip("/") for g in found)
        raise InputError(f"{source}: several pandas tables in the file ({names}); choose one "
                         f"with group=")
    return found[0] if found else None


def _read_pandas_fixed(source: Path, node: h5py.Group) -> dict[str, object]:
    """Numeric columns of a pandas ``fixed``-format DataFrame, without PyTables.

    Layout (pandas ``BlockManagerFixed``): ``axis0`` column names, ``axis1`` the index,
    ``block{i}_items`` the names in block ``i`` and ``block{i}_values`` its values, stored
    transposed as (rows × items).
    """
    kind = attr_str(node, "pandas_type")
    label = node.name
    if kind == "frame_table":
        raise InputError(f"{source}: '{label}' is a pandas table in 'table' format, which needs "
                         f"PyTables; save it with format='fixed', or as Parquet or CSV")
    if kind != "frame":
        raise InputError(f"{source}: '{label}' is a pandas '{kind}' object, not a DataFrame")
    names = [decode(c) for c in np.asarray(node["axis0"][()]).reshape(-1)]
    blocks = sorted((k for k in node if re.fullmatch(r"block\d+_items", k)),
                    key=lambda k: int(re.findall(r"\d+", k)[0]))
    columns: dict[str, object] = {}
    for items_key in blocks:
        number = items_key[len("block"):-len("_items")]
        values_node = node[f"block{number}_values"]
        items = [decode(c) for c in np.asarray(node[items_key][()]).reshape(-1)]
        if not isinstance(values_node, h5py.Dataset) or values_node.dtype.kind not in "biuf":
            raise InputError(f"{source}: pandas table '{label}': columns "
                             f"{', '.join(items)} are stored as pickled Python objects "
                             f"(text columns), which rptcal does not load; save the table as "
                             f"Parquet or CSV, or one dataset per column")
        values = np.asarray(values_node[()])
        if "shape" in values_node.attrs:  # pandas' sentinel for an empty block
            values = np.empty((0, len(items)))
        values = _pandas_datetimes(values, attr_str(values_node, "value_type"))
        if values.ndim != 2:
            raise InputError(f"{source}: pandas table '{label}': unexpected block layout")
        if values.shape[1] != len(items) and values.shape[0] == len(items):
            values = values.T
        for j, item in enumerate(items):
            columns[item] = values[:, j]
    return {name: columns[name] for name in names if name in columns}


def _pandas_datetimes(values: np.ndarray, value_type: str | None) -> np.ndarray:
    """A pandas block stored as int64 with ``value_type`` ``datetime64[…]`` → datetime64."""
    if not value_type or values.dtype.kind not in "iu":
        return values
    match = re.fullmatch(r"(datetime64|timedelta64)(?:\[(\w+)\])?", value_type)
    if match is None:
        return values
    return values.astype(np.int64).view(f"{'M' if match[1] == 'datetime64' else 'm'}8"
                                        f"[{match[2] or 'ns'}]")


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------

def write_hdf5(df: pd.DataFrame, path: Path, metadata: str | None = None) -> None:
    """One gzip-compressed dataset per column under the root (strings as UTF-8 variable
    length), the column order in the root attribute ``columns``, ``metadata`` in ``rptcal``."""
    with h5py.File(path, "w", track_order=True) as f:
        for name in df.columns:
            series = df[name]
            dtype = series.dtype
            if pd.api.types.is_bool_dtype(dtype) and not series.isna().any():
                values = series.to_numpy(dtype=bool)
                f.create_dataset(name, data=values, compression="gzip")
            elif pd.api.types.is_numeric_dtype(dtype) and not pd.api.types.is_complex_dtype(dtype):
                if pd.api.types.is_integer_dtype(dtype) and not series.isna().any():
                    values = series.to_numpy(dtype=np.int64)
                else:
                    values = series.to_numpy(dtype=np.float64, na_value=np.nan)
                f.create_dataset(name, data=values, compression="gzip")
            else:
                values = np.array(["" if is_blank(v) else str(v) for v in series.tolist()],
                                  dtype=object)
                f.create_dataset(name, data=values, dtype=h5py.string_dtype("utf-8"),
                                 compression="gzip")
        f.attrs["columns"] = np.array(list(df.columns), dtype=h5py.string_dtype("utf-8"))
    if metadata is not None:
        with h5py.File(path, "a") as fh:
            fh.attrs["rptcal"] = metadata


def read_hdf5_metadata(path: Path) -> str | None:
    """The text :func:`write_hdf5` stored with a table (None if there is none)."""
    with h5py.File(path, "r") as fh:
        value = fh.attrs.get("rptcal")
    if isinstance(value, bytes):
        value = value.decode("utf-8")
    return value if isinstance(value, str) else None
