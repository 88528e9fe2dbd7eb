"""MATLAB tables (``.mat``): v5 (``scipy.io.loadmat``) or v7.3 (HDF5, read with h5py).

One variable per column, or a single struct whose fields are the columns. Column and row
vectors are flattened, char arrays and cell arrays of char become strings, ``logical`` becomes
bool. Scalar variables beside vector columns are metadata and are skipped.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from rptcal.errors import InputError
from rptcal.io.formats.hdf5 import HDF5_SIGNATURE, attr_str, open_hdf5, select_group, short_error
from rptcal.io.suffixes import MAT_SUFFIXES

__all__ = ["MAT_SUFFIXES", "read_mat"]



def read_mat(source: Path, group: str | None, skipped: list[str]) -> dict[str, object]:
    """The columns of a MATLAB v5 or v7.3 file (v7.3: under ``group``); skipped entries to
    ``skipped``."""
    with open(source, "rb") as handle:
        head = handle.read(520)
    if len(head) == 0:
        raise InputError(f"{source}: empty file")
    if head[512:520] == HDF5_SIGNATURE or head[:8] == HDF5_SIGNATURE:
        return _read_mat73(source, group, skipped)
    return _read_mat5(source, skipped)


def _scalar_vs_vector(variables: dict[str, object],
                      skipped: list[str]) -> dict[str, object]:
    """Drop scalar variables (metadata) when other variables are vectors."""
    lengths = {k: len(v) for k, v in variables.items()}
    if any(n != 1 for n in lengths.values()):
        for name in [k for k, n in lengths.items() if n == 1]:
            skipped.append(f"{name} (scalar)")
            del variables[name]
    return variables


def _mat5_column(value):
    """A MATLAB v5 value (as scipy loads it with simplify_cells) → 1-D column or None."""
    if isinstance(value, str):
        return np.array([value], dtype=object)
    if isinstance(value, list | tuple):
        if all(isinstance(v, str) for v in value):
            return np.array(list(value), dtype=object)
        flat = [v.item() if isinstance(v, np.ndarray) and v.size == 1 else v for v in value]
        if all(isinstance(v, int | float | bool | np.number | np.bool_ | str) for v in flat):
            return np.array(flat, dtype=object)
        return None
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "U":
            # chars_as_strings: one string per row of a MATLAB char matrix (space padded)
            return np.array([str(x).rstrip() for x in value.reshape(-1)], dtype=object)
        if value.dtype.kind == "O":
            items = [v for v in value.reshape(-1)]
            if all(isinstance(v, str) for v in items):
                return np.array(items, dtype=object)
            return None
        if value.dtype.kind in "biuf":
            if sum(1 for s in value.shape if s != 1) > 1:
                return None
            return value.reshape(-1)
        return None
    if isinstance(value, int | float | bool | np.number | np.bool_):
        return np.array([value])
    return None


def _read_mat5(source: Path, skipped: list[str]) -> dict[str, object]:
    import scipy.io
    import scipy.io.matlab

    try:
        contents = scipy.io.loadmat(source, squeeze_me=True, simplify_cells=True,
                                    mat_dtype=False, chars_as_strings=True)
    except NotImplementedError as exc:
        raise InputError(f"{source}: unsupported MATLAB file ({short_error(exc)})") from exc
    except (ValueError, TypeError, OSError, EOFError) as exc:
        raise InputError(f"{source}: cannot read as MATLAB .mat (truncated or corrupt?): "
                         f"{short_error(exc)}") from exc
    variables = {k: v for k, v in contents.items() if not k.startswith("__")}
    if not variables:
        raise InputError(f"{source}: no variables in the MATLAB file")
    if len(variables) == 1:
        (only_name, only), = variables.items()
        if isinstance(only, dict):
            variables = dict(only)
        elif isinstance(only, list) and only and all(isinstance(r, dict) for r in only):
            variables = pd.DataFrame(only).to_dict(orient="list")
        elif isinstance(only, np.ndarray) and only.dtype.kind == "O" and only.size == 0:
            raise InputError(f"{source}: variable '{only_name}' is empty")
    columns: dict[str, object] = {}
    for name, value in variables.items():
        if isinstance(value, dict):
            skipped.append(f"{name} (struct)")
            continue
        column = _mat5_column(value)
        if column is None:
            if isinstance(value, scipy.io.matlab.MatlabOpaque):
                raise InputError(f"{source}: variable '{name}' looks like a MATLAB table or "
                                 f"object, which cannot be read; save it as a struct "
                                 f"(table2struct(T, 'ToScalar', true))")
            skipped.append(f"{name} (shape {getattr(value, 'shape', type(value).__name__)})")
            continue
        columns[name] = column
    for name in [k for k, v in variables.items() if isinstance(v, np.ndarray) and v.size == 0
                 and k not in columns]:
        skipped.append(f"{name} (empty)")
    return _scalar_vs_vector(columns, skipped)


def _matlab_class(node) -> str | None:
    return attr_str(node, "MATLAB_class")


def _mat73_value(f: h5py.File, dataset: h5py.Dataset):
    cls = _matlab_class(dataset)
    if "MATLAB_empty" in dataset.attrs and int(np.asarray(dataset.attrs["MATLAB_empty"])):
        return np.array([], dtype=object if cls in ("char", "cell") else float)
    data = dataset[()]
    if cls == "char":
        codes = np.asarray(data)
        if codes.ndim == 2 and codes.shape[1] > 1 and codes.shape[0] > 1:
            # MATLAB (rows × chars) is stored transposed as (chars × rows)
            return np.array(["".join(chr(c) for c in codes[:, j] if c).rstrip()
                             for j in range(codes.shape[1])], dtype=object)
        return np.array(["".join(chr(c) for c in codes.reshape(-1) if c)], dtype=object)
    if cls == "cell":
        items = []
        for ref in np.asarray(data).reshape(-1):
            target = f[ref]
            if not isinstance(target, h5py.Dataset):
                return None
            value = _mat73_value(f, target)
            if value is None or len(value) != 1:
                return None
            items.append(value[0])
        return np.array(items, dtype=object)
    if cls == "logical":
        array = np.asarray(data).astype(bool)
    elif dataset.dtype.kind in "biuf":
        array = np.asarray(data)
    elif dataset.dtype.names and set(dataset.dtype.names) == {"real", "imag"}:
        raise InputError(f"dataset '{dataset.name}': complex values are not supported")
    else:
        return None
    if sum(1 for s in array.shape if s != 1) > 1:
        return None
    return array.reshape(-1)


def _read_mat73(source: Path, group: str | None, skipped: list[str]) -> dict[str, object]:
    with open_hdf5(source) as f:
        try:
            node = select_group(source, f, group)
            entries = {k: v for k, v in node.items() if not k.startswith("#")}
            if group is None and len(entries) == 1:
                (only,) = entries.values()
                if isinstance(only, h5py.Group) and _matlab_class(only) in ("struct", None):
                    entries = dict(only.items())
            columns: dict[str, object] = {}
            for name, child in entries.items():
                if isinstance(child, h5py.Group):
                    skipped.append(f"{name} (group)")
                    continue
                try:
                    value = _mat73_value(f, child)
                except InputError as exc:
                    raise InputError(f"{source}: {exc}") from exc
                if value is None:
                    if _matlab_class(child) in (None,) and "MATLAB_object_decode" in child.attrs:
                        raise InputError(f"{source}: variable '{name}' is a MATLAB object "
                                         f"(table?), which cannot be read; save it as a struct")
                    skipped.append(f"{name} (shape {child.shape})")
                    continue
                columns[name] = value
        except (OSError, RuntimeError, KeyError) as exc:
            raise InputError(f"{source}: cannot read as MATLAB v7.3 (truncated or corrupt?): "
                             f"{short_error(exc)}") from exc
    return _scalar_vs_vector(columns, skipped)
