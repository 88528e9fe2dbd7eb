"""Parquet tables (``.parquet``, ``.pq``): any Parquet table, a named pandas index a column.

The lean reader of all-numeric Parquet logs is :mod:`rptcal.io.numeric`; the lean writer of a
table of numeric columns is :func:`write_parquet_columns` (no pandas import, the same file as a
DataFrame of those columns gives).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rptcal.errors import InputError
from rptcal.io.suffixes import PARQUET_SUFFIXES

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["PARQUET_SUFFIXES", "read_parquet", "write_parquet", "write_parquet_columns",
           "read_parquet_metadata", "plain_numeric"]


def read_parquet(source: Path) -> pd.DataFrame:
    """A Parquet table as read; a named index becomes a column, an unnamed one is dropped."""
    import pandas as pd
    import pyarrow

    try:
        frame = pd.read_parquet(source)
    except (pyarrow.ArrowException, OSError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{source}: cannot read as Parquet ({first})") from exc
    if frame.index.name is not None or not isinstance(frame.index, pd.RangeIndex):
        if any(n is not None for n in frame.index.names):
            frame = frame.reset_index()
        else:  # an unnamed index (row labels) is dropped; the rows are numbered from 0
            frame = frame.reset_index(drop=True)
    return frame


def write_parquet(plain: pd.DataFrame, path: Path, metadata: str | None = None, *,
                  dictionary: bool = True) -> None:
    """Write a table as Parquet (zstd, no index), ``metadata`` under the schema key ``rptcal``.

    ``dictionary=False`` writes every column plain-encoded instead of dictionary-encoded
    (pyarrow's default): the same values, read back alike, for a fraction of the time when
    the values hardly repeat (see :func:`write_parquet_columns`).
    """
    if metadata is None and dictionary:
        plain.to_parquet(path, index=False, compression="zstd")
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(plain, preserve_index=False)
    if metadata is not None:
        meta = dict(table.schema.metadata or {})
        meta[b"rptcal"] = metadata.encode("utf-8")
        table = table.replace_schema_metadata(meta)
    pq.write_table(table, path, compression="zstd", use_dictionary=dictionary)


def plain_numeric(array: np.ndarray) -> bool:
    """Whether :func:`write_parquet_columns` writes this column (1-D bool, int, uint, float)."""
    return array.ndim == 1 and array.dtype.kind in "biuf" and array.dtype.byteorder in "=|"


def _pandas_version() -> str:
    """pandas' version as its installation records it (without importing pandas)."""
    from importlib.util import find_spec

    spec = find_spec("pandas")
    if spec is not None and spec.origin:
        site = Path(spec.origin).resolve().parent.parent
        for info in sorted(site.glob("pandas-*.dist-info")):
            try:
                with open(info / "METADATA", encoding="utf-8") as fh:
                    for line in fh:
                        if line.startswith("Version:"):
                            return line.split(":", 1)[1].strip()
                        if not line.strip():
                            break
            except OSError:
                continue
    import pandas as pd  # pragma: no cover - an installation without its dist-info

    return pd.__version__


def write_parquet_columns(columns: Mapping[str, np.ndarray], path: Path,
                          metadata: str | None = None, *, dictionary: bool = True) -> None:
    """Write numeric columns as Parquet with pyarrow alone: the file a DataFrame of them gives.

    The bytes equal those of :func:`write_parquet` for ``pandas.DataFrame(columns)`` with the
    same ``dictionary`` (zstd, no index, the ``pandas`` schema metadata pyarrow writes for such
    a frame, ``metadata`` under the key ``rptcal``), without importing pandas.

    ``dictionary=False`` plain-encodes the columns: a run of ``rptcal emulate`` (60 000 rows of
    37 float columns whose values hardly repeat) is written in some 35 ms instead of 130 ms,
    and its file is smaller (11 MB instead of 14 MB; values that hardly repeat gain nothing
    from a dictionary, and building it is most of the writing time).

    Parameters
    ----------
    columns : mapping of str to numpy.ndarray
        Equal-length 1-D columns, each :func:`plain_numeric`.
    path : Path
        The file to write.
    metadata : str, optional
        Text stored under the schema key ``rptcal``.
    dictionary : bool
        Dictionary-encode the columns (pyarrow's default), else plain encoding.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = list(columns)
    values = [np.asarray(columns[n]) for n in names]
    arrays = [_arrow_array(pa, v) for v in values]
    described = [{"name": n, "field_name": n, "pandas_type": v.dtype.name,
                  "numpy_type": v.dtype.name, "metadata": None} for n, v in zip(names, values,
                                                                                strict=True)]
    pandas_meta = json.dumps({
        "index_columns": [], "column_indexes": [], "columns": described, "attributes": {},
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": _pandas_version()})
    meta = {b"pandas": pandas_meta.encode("utf8")}
    if metadata is not None:
        meta[b"rptcal"] = metadata.encode("utf-8")
    table = pa.Table.from_arrays(arrays, names=names).replace_schema_metadata(meta)
    pq.write_table(table, path, compression="zstd", use_dictionary=dictionary)


def _arrow_array(pa, values: np.ndarray):
    """The Arrow array of a numeric column as ``pyarrow.Table.from_pandas`` makes it: NaN is
    null (``pyarrow.array`` would import pandas to ask whether the column is a pandas object).
    """
    if values.dtype.kind == "b":
        data = np.packbits(values, bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), values.size, [None, pa.py_buffer(data)])
    data = np.ascontiguousarray(values)
    valid, nulls = None, 0
    if data.dtype.kind == "f":
        missing = np.isnan(data)
        nulls = int(np.count_nonzero(missing))
        if nulls:
            valid = pa.py_buffer(np.packbits(~missing, bitorder="little"))
    return pa.Array.from_buffers(pa.from_numpy_dtype(data.dtype), data.size,
                                 [valid, pa.py_buffer(data)], null_count=nulls)


def read_parquet_metadata(path: Path) -> str | None:
    """The text :func:`write_parquet` stored with a table (None if there is none)."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    raw = meta.get(b"rptcal")
    return raw.decode("utf-8") if raw is not None else None
