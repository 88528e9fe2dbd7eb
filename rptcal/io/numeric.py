"""The lean path for long all-numeric tables (rig logs): float64 SI arrays without a DataFrame.

:func:`read_numeric_columns` decodes Parquet row group by row group straight into one float64
array per column; HDF5 / MATLAB / MDF columns are converted one at a time; each is converted to SI
in place, so no DataFrame is built and each value is copied once. It gives exactly the values of
:func:`rptcal.io.tables.read_table` and hands everything else (text columns, a pandas index, bad
files) back to it.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rptcal.cores import usable_cores
from rptcal.io.channels import apply_channel_map, load_channel_map
from rptcal.io.columns import canonical_name, check_required
from rptcal.io.formats.hdf5 import HDF5_SUFFIXES, read_hdf5
from rptcal.io.formats.mat import MAT_SUFFIXES, read_mat
from rptcal.io.formats.mdf import MDF_SUFFIXES, check_rate, column_word, read_mdf
from rptcal.io.formats.parquet import PARQUET_SUFFIXES
from rptcal.io.units import Unit, lookup_unit

__all__ = ["NumericColumns", "read_numeric_columns", "all_finite"]


@dataclass
class NumericColumns:
    """The columns of an all-numeric table, in SI (from :func:`read_numeric_columns`).

    Parameters
    ----------
    path : str
        The file.
    columns : dict of str to numpy.ndarray
        Canonical name → float64 values in SI (read-only, NaN where missing), in file order;
        float32 where the file stores float32, no unit conversion applies and
        ``keep_float32`` was asked for [SI unit of the column].
    units : dict of str to str or None
        The unit each column was given in (``None`` if it had none).
    skipped : list of str
        Entries of the file that are not columns (HDF5 / MATLAB).
    finite : dict of str to bool
        Whether every value of a column is finite, for the columns where the reader found out
        while it read them (then no one need look again).
    stored : dict of str to str
        Canonical name → the dtype the file stores the column in (``"bool"``, ``"float16"``,
        ``"float32"``, ``"int64"`` …), for the checks of :func:`rptcal.io.logs.read_log`.
    """

    path: str
    columns: dict[str, np.ndarray]
    units: dict[str, str | None]
    skipped: list[str] = field(default_factory=list)
    finite: dict[str, bool] = field(default_factory=dict)
    stored: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(next(iter(self.columns.values())).size)


class _NotLean(Exception):
    """The file needs the general path of :func:`read_table`."""


def read_numeric_columns(path: str | os.PathLike, *,
                         channels: Mapping[str, str] | str | os.PathLike | None = None,
                         group: str | None = None, required: Iterable[str] = (),
                         booleans: Iterable[str] = ("converged",),
                         text: Iterable[str] = ("mode", "run_id"),
                         keep_float32: bool = False, rate: float | None = None
                         ) -> NumericColumns | None:
    """Read a table whose columns are all numbers into float64 SI arrays, without a DataFrame.

    The lean path of :func:`read_table` for long logs: Parquet is read row group by row group
    with pyarrow and each column chunk is copied (and cast) once into its float64 output, then
    converted to SI in place; HDF5 and MATLAB columns are converted one at a time and their raw
    arrays dropped. Names, channel map and units follow :func:`read_table`, and so do the values,
    bit for bit.

    Parameters
    ----------
    path : str or path-like
        A Parquet, HDF5, MATLAB or MDF file (text files always take the general path).
    channels : dict, str, path-like or None
        A channel map (canonical → raw logger name) or the path of its TOML file.
    group : str or None
        HDF5 / MATLAB v7.3 only: the group that holds the column datasets.
    required : iterable of str
        Canonical column names that must be present.
    booleans, text : iterable of str
        As for :func:`read_table`: columns that would be parsed to bool or kept as text; a file
        that has one takes the general path.
    keep_float32 : bool
        Keep a column stored as float32 (and in SI already) as float32: half the memory and
        no cast, for long logs whose consumers accept float32. Others are float64 always.
    rate : float or None
        MDF only: the rate of a uniform time base [Hz] (see :func:`read_table`).

    Returns
    -------
    NumericColumns or None
        The columns; ``None`` when the file needs :func:`read_table`: a text file; a column of
        text, dates, decimals or booleans with missing values; a pandas index stored as a
        column; a ``booleans`` or ``text`` column; or anything :func:`read_table` would refuse
        (missing or corrupt file, unknown unit, duplicate or missing column …), which it then
        reports with its usual message.
    """
    source = Path(path)
    suffix = source.suffix.lower()
    if suffix not in PARQUET_SUFFIXES + HDF5_SUFFIXES + MAT_SUFFIXES + MDF_SUFFIXES:
        return None
    if rate is not None and suffix not in MDF_SUFFIXES:
        return None  # read_table says why
    reader: _ParquetNumeric | _ArrayNumeric | None = None
    try:
        if not source.is_file() or source.stat().st_size == 0:
            return None
        skipped: list[str] = []
        cmap = channels
        if cmap is not None and not isinstance(cmap, Mapping):
            cmap = load_channel_map(cmap)
        if suffix in PARQUET_SUFFIXES:
            reader = _ParquetNumeric(source)
        elif suffix in HDF5_SUFFIXES:
            reader = _ArrayNumeric(read_hdf5(source, group, skipped))
        elif suffix in MAT_SUFFIXES:
            reader = _ArrayNumeric(read_mat(source, group, skipped))
        else:
            check_rate(source, rate)
            reader = _ArrayNumeric(read_mdf(source, rate, cmap, skipped))
        renames = apply_channel_map(reader.names, cmap, source)
        bool_names, text_names = set(booleans), set(text)
        what = column_word(suffix)
        plan: list[tuple[str, str, Unit | None]] = []  # (raw name, canonical name, unit)
        units: dict[str, str | None] = {}
        origin: dict[str, str] = {}
        for position, raw_name in enumerate(reader.names):
            name, unit = canonical_name(source, position, raw_name, renames, origin, what)
            if name in bool_names or (name in text_names and unit is None):
                return None
            where = f"{source}: {what} '{raw_name}'"
            plan.append((raw_name, name, lookup_unit(unit, where=where) if unit else None))
            units[name] = unit
        check_required(source, required, list(units))
        stored = {name: reader.stored_dtype(raw_name) for raw_name, name, _ in plan}
        columns, finite = reader.read(plan, keep_float32=keep_float32)
    except Exception:  # whatever it is, read_table handles it or reports it
        return None
    finally:
        if reader is not None:
            reader.close()
    for values in columns.values():
        values.flags.writeable = False
    return NumericColumns(path=str(source), columns=columns, units=units, skipped=skipped,
                          finite=finite, stored=stored)


def _is_si(unit: Unit | None) -> bool:
    return unit is None or (unit.factor == 1.0 and unit.offset == 0.0)


def _to_si_in_place(values: np.ndarray, unit: Unit | None) -> None:
    """``values`` (float64) to SI in place, with the arithmetic of :func:`~rptcal.io.units.to_si`."""
    if _is_si(unit):
        return
    values *= unit.factor
    values += unit.offset


def all_finite(x: np.ndarray) -> bool:
    """Whether every value of a float array is finite.

    One pass: a NaN or ±inf makes the sum NaN or inf; only when it is not finite (which an
    overflow of large finite values also gives) are the values tested one by one. numpy's own
    sum, not BLAS: the readers call this from worker threads, and OpenBLAS's threads, started
    by each of them, would spin against one another (twice the CPU time of the whole read).
    """
    if x.size == 0:
        return True
    with np.errstate(over="ignore", invalid="ignore"):
        if np.isfinite(np.add.reduce(x)):
            return True
    return bool(np.isfinite(x).all())


#: Threads that decode Parquet column chunks, one per core but at most 2: each holds a decoded
#: chunk and its own allocator arena (some 15–30 MB for a 1 M-row row group), so the peak memory
#: of a long log grows with their number (issue 4: at most 3 × the data's size).
_READ_THREADS = min(2, usable_cores())


class _ParquetNumeric:
    """A Parquet file whose columns are all integers, floats or booleans (else ``_NotLean``)."""

    def __init__(self, source: Path):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self._pa, self._pq = pa, pq
        self.source = source
        self.file = pq.ParquetFile(source, pre_buffer=False)  # read each chunk when decoded
        schema = self.file.schema_arrow
        names = list(schema.names)
        meta = schema.pandas_metadata or {}
        pandas_types = {}
        for entry in meta.get("columns", []) or []:
            if isinstance(entry, dict) and entry.get("field_name") is not None:
                pandas_types[entry["field_name"]] = str(entry.get("numpy_type", ""))
        indexes = meta.get("index_columns", []) or []
        if any(not isinstance(ix, dict) for ix in indexes) or len(meta.get("column_indexes",
                                                                            []) or []) > 1:
            raise _NotLean  # an index stored as a column, or several column levels
        if not names or len(set(names)) != len(names) or self.file.metadata.num_rows == 0:
            raise _NotLean
        for f in schema:
            typ = f.type
            simple = (pa.types.is_integer(typ) or pa.types.is_float32(typ)
                      or pa.types.is_float64(typ) or pa.types.is_boolean(typ))
            wanted = pandas_types.get(f.name, "")
            if not simple or (wanted and wanted not in _PLAIN_NUMPY_TYPES):
                raise _NotLean
        self.names = names

    def stored_dtype(self, raw_name: str) -> str:
        """The numpy name of the type column ``raw_name`` is stored in (``bool``, ``int64`` …)."""
        return np.dtype(self.file.schema_arrow.field(raw_name).type.to_pandas_dtype()).name

    def read(self, plan: list[tuple[str, str, Unit | None]], keep_float32: bool = False
             ) -> tuple[dict[str, np.ndarray], dict[str, bool]]:
        """Decode the column chunks (one row group of one column each) into the outputs.

        Up to :data:`_READ_THREADS` threads, each with its own file handle, decode one chunk at
        a time, copy it into its slice of the float64 (or kept float32) output and check that
        slice for non-finite values while it is in the cache, so at most that many decoded
        chunks are held besides the outputs (pyarrow's own threads would decode a whole row
        group at once).
        """
        n = self.file.metadata.num_rows
        schema = self.file.schema_arrow
        out = {name: np.empty(n, dtype=np.float32 if keep_float32 and _is_si(unit) and
                              self._pa.types.is_float32(schema.field(raw_name).type)
                              else np.float64)
               for raw_name, name, unit in plan}
        finite = dict.fromkeys(out, True)
        tasks = []  # (row group, rows, first row, plan entry)
        offset = 0
        for i in range(self.file.num_row_groups):
            rows = self.file.metadata.row_group(i).num_rows
            if rows:
                tasks.extend((i, rows, offset, entry) for entry in plan)
            offset += rows
        if offset != n:
            raise _NotLean
        def decode(task, reader) -> None:
            i, rows, first, (raw_name, name, unit) = task
            table = reader.read_row_group(i, columns=[raw_name], use_threads=False,
                                          use_pandas_metadata=False)
            if table.num_rows != rows or table.num_columns != 1:
                raise _NotLean
            part = out[name][first:first + rows]
            self._fill(part, table.column(0))
            del table
            _to_si_in_place(part, unit)
            if not all_finite(part):
                finite[name] = False  # only ever set to False: no lock needed

        workers = min(_READ_THREADS, len(tasks))
        if workers <= 1:
            for task in tasks:
                decode(task, self.file)
            return out, finite
        local = threading.local()
        opened = []  # one file handle per thread: a reader is not shared between threads

        def decode_in_thread(task) -> None:
            reader = getattr(local, "reader", None)
            if reader is None:
                reader = local.reader = self._pq.ParquetFile(self.source, pre_buffer=False)
                opened.append(reader)
            decode(task, reader)

        pool = ThreadPoolExecutor(workers, thread_name_prefix="rptcal-parquet")
        try:
            for _ in pool.map(decode_in_thread, tasks):
                pass
        finally:
            pool.shutdown(wait=True, cancel_futures=True)  # after an error: drop the rest
            for reader in opened:
                reader.close()
        return out, finite

    def close(self) -> None:
        # (arrow's pool keeps the decoded chunks' memory for the next read: handing it back
        # to the OS would have the next log's chunks fault in and zero fresh pages again)
        self.file.close()

    def _fill(self, part: np.ndarray, column) -> None:
        pos = 0
        boolean = self._pa.types.is_boolean(column.type)
        for chunk in column.chunks:
            k = len(chunk)
            if k == 0:
                continue
            if boolean and chunk.null_count:
                raise _NotLean  # pandas makes an object column of it
            np.copyto(part[pos:pos + k], chunk.to_numpy(zero_copy_only=False))
            pos += k
        if pos != part.size:
            raise _NotLean


#: pandas dtypes (Parquet pandas metadata ``numpy_type``) that pandas reads as plain numpy.
_PLAIN_NUMPY_TYPES = frozenset({"bool", "float32", "float64", "int8", "int16", "int32", "int64",
                                "uint8", "uint16", "uint32", "uint64"})


class _ArrayNumeric:
    """HDF5 / MATLAB columns (from the format readers) that are all numeric (else ``_NotLean``)."""

    def __init__(self, columns: dict[str, object]):
        if not columns:
            raise _NotLean
        lengths = set()
        for values in columns.values():
            if not isinstance(values, np.ndarray) or values.ndim != 1 \
                    or values.dtype.kind not in "biuf":
                raise _NotLean
            lengths.add(values.size)
        if len(lengths) != 1 or 0 in lengths:
            raise _NotLean
        self.columns = columns
        self.names = [str(c) for c in columns]

    def stored_dtype(self, raw_name: str) -> str:
        """The numpy dtype name of column ``raw_name`` as the file stores it."""
        return str(self.columns[raw_name].dtype)

    def read(self, plan: list[tuple[str, str, Unit | None]], keep_float32: bool = False
             ) -> tuple[dict[str, np.ndarray], dict[str, bool]]:
        out = {}
        for raw_name, name, unit in plan:
            raw = self.columns.pop(raw_name)  # the raw array is dropped here
            if keep_float32 and raw.dtype == np.float32 and _is_si(unit):
                out[name] = raw
                continue
            values = np.empty(raw.size)
            np.copyto(values, raw)
            del raw
            _to_si_in_place(values, unit)
            out[name] = values
        return out, {}

    def close(self) -> None:
        self.columns.clear()
