"""Parquet tables (``.parquet``, ``.pq``): any Parquet table, a named pandas index a column.

The lean reader of all-numeric Parquet logs is :mod:`rptcal.io.numeric`.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from rptcal.errors import InputError

__all__ = ["PARQUET_SUFFIXES", "read_parquet", "write_parquet", "read_parquet_metadata"]

PARQUET_SUFFIXES = (".parquet", ".pq")


def read_parquet(source: Path) -> pd.DataFrame:
    """A Parquet table as read; a named index becomes a column, an unnamed one is dropped."""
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


def write_parquet(plain: pd.DataFrame, path: Path, metadata: str | None = None) -> None:
    """Write a table as Parquet (zstd, no index), ``metadata`` under the schema key ``rptcal``."""
    if metadata is None:
        plain.to_parquet(path, index=False, compression="zstd")
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(plain, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[b"rptcal"] = metadata.encode("utf-8")
    pq.write_table(table.replace_schema_metadata(meta), path, compression="zstd")


def read_parquet_metadata(path: Path) -> str | None:
    """The text :func:`write_parquet` stored with a table (None if there is none)."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    raw = meta.get(b"rptcal")
    return raw.decode("utf-8") if raw is not None else None
