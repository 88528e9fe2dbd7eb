"""Tabular input files (SPEC §3.1): CSV, Parquet, HDF5, MATLAB .mat → a DataFrame in SI units.

:func:`read_table` chooses the format by the file's suffix:

``.csv``, ``.txt``, ``.tsv``
    Text with a header line. The delimiter is detected (``,`` ``;`` tab ``|`` or blanks); with ``;``
    and numbers such as ``1,5`` the decimal separator is the comma. UTF-8 (with or without BOM),
    falling back to Latin-1. A units row right under the header (HBK catman, dSPACE ControlDesk:
    ``s, rad/s, N·m`` or ``[s], [rpm]``, empty cells for no unit) is recognised when every
    non-empty cell is a known unit or in brackets, and applies as ``name [unit]`` headers do; it
    is not a data row (the rows of error messages are counted after it).
``.parquet``, ``.pq``
    Any Parquet table (a named pandas index becomes a column).
``.h5``, ``.hdf5``, ``.hdf``
    One 1-D dataset per column, at the root or under ``group`` (if the root holds no columns but
    exactly one group does, that group is used). A dataset attribute ``unit`` (or ``units``) gives
    the unit of a column whose name has none. A pandas ``to_hdf`` table in ``fixed`` format is read
    without PyTables when its columns are numeric; pandas string blocks are stored as pickled
    Python objects, which rptcal never loads, so such a file is refused with a clear message.
``.mat``
    MATLAB v5 (``scipy.io.loadmat``) or v7.3 (HDF5, read with h5py): one variable per column, or a
    single struct whose fields are the columns. Column and row vectors are flattened, char arrays
    and cell arrays of char become strings, ``logical`` becomes bool. Scalar variables beside
    vector columns are metadata and are skipped (listed in ``df.attrs["skipped"]``).
``.mf4``, ``.mdf``
    ASAM MDF 4 or 3, read with asammdf (:mod:`rptcal.io.mdf`): names and units from the file,
    every channel resampled onto one time base ``t`` (the fastest data group's time stamps, or a
    uniform raster of ``rate`` Hz). A channel with a unit rptcal does not know is skipped unless
    it is a canonical channel or mapped by the channel map (a logger records many channels that
    no command reads).

The columns are then renamed to canonical names (channel map first, then the ``[unit]`` stripped),
numeric columns are converted to SI float64, and other columns (``mode``, ``run_id``) are kept as
strings; ``converged`` is parsed to bool. A unit must measure the quantity of its canonical
channel (:func:`~rptcal.io.channels.check_channel_unit`: ``omega1 [N·m]`` is an error). A ``t``
column of dates and times (ISO 8601 text, or a datetime64 column) becomes float seconds from its
first sample, and must increase. Every error is an :class:`~rptcal.errors.InputError` with
one line naming the file, the column and the 1-based data row (the header is not counted).

:func:`read_numeric_columns` is the lean path for the common case of a long table that holds
numbers only (a rig log): Parquet is decoded row group by row group straight into one float64
array per column, HDF5 / MATLAB columns are converted one at a time, each converted to SI in
place; no DataFrame is built and each value is copied once. It gives exactly the values of
:func:`read_table` and hands everything else (text columns, a pandas index, bad files) back to it.
"""

from __future__ import annotations

import csv
import io
import os
import re
import threading
from collections.abc import Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from rptcal.cores import usable_cores
from rptcal.errors import InputError
from rptcal.io.atomic import atomic_write
from rptcal.io.channels import apply_channel_map, channel_si, check_channel_unit, load_channel_map
from rptcal.io.mdf import MDF_SUFFIXES, read_mdf_columns
from rptcal.io.units import Unit, is_known_unit, lookup_unit, split_unit, to_si

__all__ = [
    "TEXT_SUFFIXES",
    "PARQUET_SUFFIXES",
    "HDF5_SUFFIXES",
    "MAT_SUFFIXES",
    "MDF_SUFFIXES",
    "read_table",
    "NumericColumns",
    "all_finite",
    "read_numeric_columns",
    "numeric_column",
    "bool_column",
    "write_table",
]

TEXT_SUFFIXES = (".csv", ".txt", ".tsv")
PARQUET_SUFFIXES = (".parquet", ".pq")
HDF5_SUFFIXES = (".h5", ".hdf5", ".hdf")
MAT_SUFFIXES = (".mat",)
_ALL_SUFFIXES = TEXT_SUFFIXES + PARQUET_SUFFIXES + HDF5_SUFFIXES + MAT_SUFFIXES + MDF_SUFFIXES

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_TRUE = {"true", "t", "yes", "y", "1", "1.0", "on"}
_FALSE = {"false", "f", "no", "n", "0", "0.0", "off"}


# --------------------------------------------------------------------------------------------
# public API
# --------------------------------------------------------------------------------------------

def read_table(path: str | os.PathLike, *, channels: Mapping[str, str] | str | os.PathLike |
               None = None, group: str | None = None, required: Iterable[str] = (),
               booleans: Iterable[str] = ("converged",),
               text: Iterable[str] = ("mode", "run_id"), rate: float | None = None
               ) -> pd.DataFrame:
    """Read a table file into a DataFrame with canonical column names and SI values.

    Parameters
    ----------
    path : str or path-like
        The file; the format follows its suffix (see the module documentation).
    channels : dict, str, path-like or None
        A channel map (canonical → raw logger name) or the path of a channel map TOML file.
    group : str or None
        HDF5 / MATLAB v7.3 only: the group that holds the column datasets.
    required : iterable of str
        Canonical column names that must be present.
    booleans : iterable of str
        Canonical columns parsed to bool (``true/false``, ``1/0``, ``yes/no``).
    text : iterable of str
        Canonical columns always kept as strings, even if they look numeric (run ids ``1, 2``
        stay ``"1", "2"``).
    rate : float or None
        MDF only: resample every channel onto a uniform raster of this rate [Hz] instead of
        the fastest channel's time stamps.

    Returns
    -------
    pandas.DataFrame
        Columns renamed to canonical names; numeric columns float64 in SI; non-numeric columns
        as strings. ``attrs["path"]`` is the file, ``attrs["units"]`` maps each column to the unit
        it was given in (``None`` if it had none), ``attrs["skipped"]`` lists ignored entries,
        ``attrs["time_origin"]`` is the first date and time of a datetime ``t`` (ISO 8601), else
        ``None``.

    Raises
    ------
    InputError
        The file is missing, unreadable, empty or of unknown format; a unit is unknown or of the
        wrong quantity for its channel (also in a units row); a column with a unit holds a
        non-number; a datetime ``t`` does not increase; two columns give the same name; a
        required column is missing; HDF5/MATLAB columns differ in length; ``rate`` is given for
        a file that is not MDF.
    """
    source = Path(path)
    if not source.exists():
        raise InputError(f"{source}: no such file")
    if source.is_dir():
        raise InputError(f"{source}: is a folder, expected a table file")
    if source.stat().st_size == 0:
        raise InputError(f"{source}: empty file")
    suffix = source.suffix.lower()
    _check_rate(source, rate)
    cmap = channels
    if cmap is not None and not isinstance(cmap, Mapping):
        cmap = load_channel_map(cmap)
    skipped: list[str] = []
    if suffix in TEXT_SUFFIXES:
        raw = _read_text(source)
    elif suffix in PARQUET_SUFFIXES:
        raw = _read_parquet(source)
    elif suffix in HDF5_SUFFIXES:
        raw = _frame_from_columns(source, _read_hdf5(source, group, skipped), skipped)
    elif suffix in MAT_SUFFIXES:
        raw = _frame_from_columns(source, _read_mat(source, group, skipped), skipped)
    elif suffix in MDF_SUFFIXES:
        raw = _frame_from_columns(source, _read_mdf(source, rate, cmap, skipped), skipped)
    else:
        known = ", ".join(_ALL_SUFFIXES)
        raise InputError(f"{source}: unknown table format '{source.suffix}' (known: {known})")

    if raw.shape[1] == 0:
        raise InputError(f"{source}: no columns")
    if raw.shape[0] == 0:
        raise InputError(f"{source}: no data rows")

    renames = apply_channel_map([str(c) for c in raw.columns], cmap, source)
    bool_names = set(booleans)
    text_names = set(text)
    what = _column_word(suffix)

    data: dict[str, object] = {}
    units: dict[str, str | None] = {}
    stored: dict[str, str] = {}
    origin: dict[str, str] = {}
    time_origin: str | None = None
    for position, column in enumerate(raw.columns):
        raw_name = str(column)
        name, unit = _canonical_name(source, position, raw_name, renames, origin, what)
        series = raw.iloc[:, position]
        stored[name] = str(series.dtype)
        where = f"{source}: {what} '{raw_name}'"
        if name in bool_names:
            data[name] = _parse_bool(series, where)
        elif name == TIME and unit is None and \
                (dated := _datetime_seconds(series, where)) is not None:
            data[name], time_origin = dated
        elif name in text_names and unit is None:
            data[name] = _as_text(series)
        elif unit is not None:
            data[name] = to_si(_to_float(series, where), unit, where=where)
        else:
            data[name] = _auto_convert(series)
        units[name] = unit

    n_rows = raw.shape[0]
    del raw
    # The converted columns are not copied once more into one block.
    frame = pd.DataFrame(data, index=pd.RangeIndex(n_rows), copy=False)
    _check_required(source, required, list(frame.columns))
    frame.attrs["path"] = str(source)
    frame.attrs["units"] = units
    frame.attrs["stored"] = stored
    frame.attrs["skipped"] = skipped
    frame.attrs["time_origin"] = time_origin
    return frame


#: The canonical name of the time column.
TIME = "t"


def _column_word(suffix: str) -> str:
    """What a column is called in messages: an MDF file has channels."""
    return "channel" if suffix in MDF_SUFFIXES else "column"


def _check_rate(source: Path, rate: float | None) -> None:
    if rate is None:
        return
    if source.suffix.lower() not in MDF_SUFFIXES:
        raise InputError(f"{source}: a sample rate (--rate {rate:g}) applies to MDF logs "
                         f"({', '.join(MDF_SUFFIXES)}) only: this file has one time column")
    if not (isinstance(rate, int | float) and np.isfinite(rate) and rate > 0):
        raise InputError(f"{source}: the sample rate must be a positive number of Hz, got "
                         f"{rate!r}")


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
            reader = _ArrayNumeric(_read_hdf5(source, group, skipped))
        elif suffix in MAT_SUFFIXES:
            reader = _ArrayNumeric(_read_mat(source, group, skipped))
        else:
            _check_rate(source, rate)
            reader = _ArrayNumeric(_read_mdf(source, rate, cmap, skipped))
        renames = apply_channel_map(reader.names, cmap, source)
        bool_names, text_names = set(booleans), set(text)
        what = _column_word(suffix)
        plan: list[tuple[str, str, Unit | None]] = []  # (raw name, canonical name, unit)
        units: dict[str, str | None] = {}
        origin: dict[str, str] = {}
        for position, raw_name in enumerate(reader.names):
            name, unit = _canonical_name(source, position, raw_name, renames, origin, what)
            if name in bool_names or (name in text_names and unit is None):
                return None
            where = f"{source}: {what} '{raw_name}'"
            plan.append((raw_name, name, lookup_unit(unit, where=where) if unit else None))
            units[name] = unit
        _check_required(source, required, list(units))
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

    One BLAS pass: a NaN or ±inf makes ``x·x`` NaN or inf; only when it is not finite (which an
    overflow of large finite values also gives) are the values tested one by one.
    """
    if x.size == 0:
        return True
    with np.errstate(over="ignore", invalid="ignore"):
        if np.isfinite(np.dot(x, x)):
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


def _canonical_name(source: Path, position: int, raw_name: str, renames: Mapping[str, str],
                    origin: dict[str, str], what: str = "column") -> tuple[str, str | None]:
    """The canonical name and unit of column ``position`` (recorded in ``origin``).

    The unit must be known and measure the channel's quantity (``omega1 [N·m]`` is an error).
    """
    name, unit = split_unit(renames.get(raw_name, raw_name))
    if not name:
        raise InputError(f"{source}: {what} {position + 1} ('{raw_name}') has no name")
    if name in origin:
        raise InputError(f"{source}: {what}s '{origin[name]}' and '{raw_name}' both give "
                         f"the column '{name}'")
    origin[name] = raw_name
    mapped = f" (mapped to '{name}')" if split_unit(raw_name)[0] != name else ""
    check_channel_unit(name, unit, where=f"{source}: {what} '{raw_name}'{mapped}")
    return name, unit


def _check_required(source: Path, required: Iterable[str], found: list[str]) -> None:
    missing = [c for c in required if c not in found]
    if missing:
        listed = ", ".join(found)
        what = "column" if len(missing) == 1 else "columns"
        names = ", ".join(f"'{c}'" for c in missing)
        raise InputError(f"{source}: missing {what} {names} (columns: {listed})")


def numeric_column(df: pd.DataFrame, name: str, *, allow_nan: bool = False) -> np.ndarray:
    """One column as float64, with a precise error for the first bad cell.

    Parameters
    ----------
    df : pandas.DataFrame
        A table from :func:`read_table` (its ``attrs["path"]`` names the file in errors).
    name : str
        The canonical column name.
    allow_nan : bool
        Accept missing values (NaN). Infinite values are never accepted unless this is true.

    Returns
    -------
    numpy.ndarray
        float64 copy of the column [SI unit of the column].

    Raises
    ------
    InputError
        The column is missing (the message lists the columns), a cell is not a number
        (``file: column 'x', row 17: not a number ('abc')``), or a value is NaN/inf and
        ``allow_nan`` is false.
    """
    source = df.attrs.get("path", "<table>")
    if name not in df.columns:
        found = ", ".join(str(c) for c in df.columns)
        raise InputError(f"{source}: no column '{name}' (columns: {found})")
    values = _to_float(df[name], f"{source}: column '{name}'")
    if not allow_nan:
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            row = int(bad[0])
            what = "missing value" if np.isnan(values[row]) else f"not finite ({values[row]})"
            more = f" ({bad.size} such rows)" if bad.size > 1 else ""
            raise InputError(f"{source}: column '{name}', row {row + 1}: {what}{more}")
    return values


def bool_column(df: pd.DataFrame, name: str) -> np.ndarray:
    """One column as bool (``true/false``, ``yes/no``, ``1/0``).

    Parameters
    ----------
    df : pandas.DataFrame
        A table from :func:`read_table`.
    name : str
        The column name.

    Returns
    -------
    numpy.ndarray
        bool array.

    Raises
    ------
    InputError
        The column is missing or a cell is not a boolean.
    """
    source = df.attrs.get("path", "<table>")
    if name not in df.columns:
        found = ", ".join(str(c) for c in df.columns)
        raise InputError(f"{source}: no column '{name}' (columns: {found})")
    return _parse_bool(df[name], f"{source}: column '{name}'")


def write_table(df: pd.DataFrame, path: str | os.PathLike, *, force: bool = False,
                metadata: str | None = None) -> Path:
    """Write a table atomically, format by suffix.

    ``.csv`` (comma, full float precision), ``.parquet``/``.pq`` (zstd), ``.h5``/``.hdf5``/``.hdf``
    (one gzip-compressed dataset per column under the root, strings as UTF-8 variable length,
    column order in the root attribute ``columns``). The index is not written.

    Parameters
    ----------
    df : pandas.DataFrame
        The table; column names must be strings and unique.
    path : str or path-like
        The output file.
    force : bool
        Replace an existing file.
    metadata : str, optional
        Text (JSON) stored with the table: the Parquet schema's key ``rptcal``, the HDF5 root
        attribute ``rptcal``; a CSV has no place for it (see :func:`read_table_metadata`).

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    OutputExistsError
        The file exists and ``force`` is false.
    InputError
        Unknown suffix, or non-string / duplicate column names.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    columns = [c for c in df.columns]
    if any(not isinstance(c, str) for c in columns) or len(set(columns)) != len(columns):
        raise InputError(f"{target}: column names must be unique strings to be written")
    if suffix not in (".csv", *PARQUET_SUFFIXES, *HDF5_SUFFIXES):
        raise InputError(f"{target}: cannot write a table as '{target.suffix}' "
                         f"(use .csv, .parquet or .h5)")
    plain = df.copy()
    plain.attrs = {}
    with atomic_write(target, force=force) as tmp:
        if suffix == ".csv":
            plain.to_csv(tmp, index=False, lineterminator="\n")
        elif suffix in PARQUET_SUFFIXES:
            if metadata is None:
                plain.to_parquet(tmp, index=False, compression="zstd")
            else:
                import pyarrow as pa
                import pyarrow.parquet as pq

                table = pa.Table.from_pandas(plain, preserve_index=False)
                meta = dict(table.schema.metadata or {})
                meta[b"rptcal"] = metadata.encode("utf-8")
                pq.write_table(table.replace_schema_metadata(meta), tmp, compression="zstd")
        else:
            _write_hdf5(plain, tmp)
            if metadata is not None:
                import h5py

                with h5py.File(tmp, "a") as fh:
                    fh.attrs["rptcal"] = metadata
    return target


def read_table_metadata(path: str | os.PathLike) -> str | None:
    """The text :func:`write_table` stored with a Parquet or HDF5 table (None if there is none).

    Parameters
    ----------
    path : path
        The table file.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix in PARQUET_SUFFIXES:
        import pyarrow.parquet as pq

        meta = pq.read_schema(target).metadata or {}
        raw = meta.get(b"rptcal")
        return raw.decode("utf-8") if raw is not None else None
    if suffix in HDF5_SUFFIXES:
        import h5py

        with h5py.File(target, "r") as fh:
            value = fh.attrs.get("rptcal")
        if isinstance(value, bytes):
            value = value.decode("utf-8")
        return value if isinstance(value, str) else None
    return None


# --------------------------------------------------------------------------------------------
# column conversion
# --------------------------------------------------------------------------------------------

def _is_blank(value) -> bool:
    if value is None:
        return True
    if isinstance(value, float) and np.isnan(value):
        return True
    if isinstance(value, str) and value.strip().lower() in ("", "nan", "na", "n/a", "null"):
        return True
    return value is pd.NA or value is pd.NaT


_BLANK_WORDS = ["", "nan", "na", "n/a", "null"]


def _blank_mask(series: pd.Series) -> np.ndarray:
    """True where a cell is missing (NaN/None) or a blank / NA word."""
    missing = series.isna().to_numpy(dtype=bool)
    words = series.astype(object).where(~missing, "").map(
        lambda v: v.strip().lower() if isinstance(v, str) else v)
    return missing | words.isin(_BLANK_WORDS).to_numpy(dtype=bool)


def _to_float(series: pd.Series, where: str) -> np.ndarray:
    """float64 values of a column; the first cell that is not a number is an error."""
    if pd.api.types.is_bool_dtype(series.dtype) or pd.api.types.is_numeric_dtype(series.dtype):
        if pd.api.types.is_complex_dtype(series.dtype):
            raise InputError(f"{where}: complex values are not supported")
        return series.to_numpy(dtype=np.float64, na_value=np.nan)
    coerced = pd.to_numeric(series, errors="coerce")
    values = coerced.to_numpy(dtype=np.float64, na_value=np.nan)
    nan_rows = np.isnan(values)
    if nan_rows.any():
        bad = np.flatnonzero(nan_rows & ~_blank_mask(series))
        if bad.size:
            row = int(bad[0])
            raise InputError(f"{where}, row {row + 1}: not a number ('{series.iloc[row]}')")
    return values


def _auto_convert(series: pd.Series):
    """Numbers → float64; bool stays bool; text columns that are all numbers → float64."""
    dtype = series.dtype
    if pd.api.types.is_bool_dtype(dtype):
        return series.to_numpy()
    if pd.api.types.is_numeric_dtype(dtype) and not pd.api.types.is_complex_dtype(dtype):
        return series.to_numpy(dtype=np.float64, na_value=np.nan)
    if pd.api.types.is_datetime64_any_dtype(dtype) or pd.api.types.is_timedelta64_dtype(dtype):
        return series
    coerced = pd.to_numeric(series, errors="coerce")
    lost = coerced.isna().to_numpy(dtype=bool) & ~_blank_mask(series)
    if not lost.any() and coerced.notna().any():
        return coerced.to_numpy(dtype=np.float64, na_value=np.nan)
    return _as_text(series)


_ISO_DATETIME = re.compile(r"\d{4}-\d{2}-\d{2}(?:[T ]\d{2}:\d{2}(?::\d{2}(?:[.,]\d+)?)?)?"
                           r"\s*(?:Z|[+-]\d{2}(?::?\d{2})?)?")


def _parse_datetimes(series: pd.Series, where: str) -> pd.Series | None:
    """ISO 8601 text → datetimes; ``None`` if the first cell is no date (then it is not a date)."""
    blanks = _blank_mask(series)
    cells = series.astype(object)
    filled = np.flatnonzero(~blanks)
    if filled.size == 0 or not isinstance(cells.iloc[filled[0]], str) \
            or not _ISO_DATETIME.fullmatch(cells.iloc[filled[0]].strip()):
        return None
    text = cells.where(~blanks, None).map(lambda v: v.strip() if isinstance(v, str) else v)
    for utc in (False, True):  # offsets that differ need utc=True
        try:
            return pd.to_datetime(text, format="ISO8601", utc=utc)
        except (ValueError, TypeError, OverflowError):
            continue
    for row in filled:  # name the first cell that is not a date and time
        cell = text.iloc[row]
        try:
            if not isinstance(cell, str) or not _ISO_DATETIME.fullmatch(cell):
                raise ValueError(cell)
            pd.to_datetime(pd.Series([cell]), format="ISO8601")
        except (ValueError, TypeError, OverflowError):
            raise InputError(f"{where}, row {row + 1}: not an ISO 8601 date and time "
                             f"('{cell}')") from None
    raise InputError(f"{where}: dates and times that cannot be put on one time scale (time "
                     f"zones given for some rows only?)")


def _datetime_seconds(series: pd.Series, where: str) -> tuple[np.ndarray, str | None] | None:
    """A time column of datetimes → float seconds from its first sample [s], and that date.

    ISO 8601 text (``2024-05-01T10:00:00.001``, with or without a time zone) or a datetime64
    column; a timedelta64 column gives its seconds as they are. ``None`` when the column holds
    neither (numbers, say). Missing dates give NaN.

    Raises
    ------
    InputError
        A cell is not a date, or the dates do not increase (the row and both dates are named).
    """
    dtype = series.dtype
    if pd.api.types.is_timedelta64_dtype(dtype):
        ns = pd.TimedeltaIndex(series).as_unit("ns")
        seconds = ns.asi8.astype(np.float64) / 1e9
        seconds[np.asarray(ns.isna())] = np.nan
        return seconds, None
    if pd.api.types.is_datetime64_any_dtype(dtype):
        stamps = pd.DatetimeIndex(series)
    elif pd.api.types.is_object_dtype(dtype) or pd.api.types.is_string_dtype(dtype):
        parsed = _parse_datetimes(series, where)
        if parsed is None:
            return None
        stamps = pd.DatetimeIndex(parsed)
    else:
        return None
    stamps = stamps.as_unit("ns")
    ns = stamps.asi8
    missing = np.asarray(stamps.isna())
    valid = np.flatnonzero(~missing)
    if valid.size == 0:
        return np.full(ns.size, np.nan), None
    back = np.flatnonzero(np.diff(ns[valid]) <= 0)
    if back.size:
        row, before = int(valid[back[0] + 1]), int(valid[back[0]])
        more = f"; {back.size} such rows" if back.size > 1 else ""
        raise InputError(f"{where}, row {row + 1}: time not increasing "
                         f"({stamps[row].isoformat()} after {stamps[before].isoformat()}{more})")
    seconds = (ns - ns[valid[0]]).astype(np.float64) / 1e9
    seconds[missing] = np.nan
    return seconds, stamps[valid[0]].isoformat()


def _as_text(series: pd.Series) -> pd.Series:
    """A column as strings; whole numbers given as numbers keep no ``.0`` (run ids)."""
    def text(value):
        if isinstance(value, str) or _is_blank(value):
            return value if isinstance(value, str) else np.nan
        if isinstance(value, float | np.floating) and float(value).is_integer():
            return str(int(value))
        if isinstance(value, bytes | np.bytes_):
            return _decode(value)
        return str(value)

    return series.astype(object).map(text).astype("str")


def _parse_bool(series: pd.Series, where: str) -> np.ndarray:
    if pd.api.types.is_bool_dtype(series.dtype):
        return series.to_numpy(dtype=bool)
    out = np.empty(len(series), dtype=bool)
    for row, cell in enumerate(series.tolist()):
        if isinstance(cell, (bool, np.bool_)):
            out[row] = bool(cell)
            continue
        if isinstance(cell, (int, float, np.integer, np.floating)) and not _is_blank(cell):
            text = repr(float(cell))
        else:
            text = "" if _is_blank(cell) else str(cell).strip().lower()
        if text in _TRUE:
            out[row] = True
        elif text in _FALSE:
            out[row] = False
        else:
            raise InputError(f"{where}, row {row + 1}: not a boolean ('{cell}'; use true/false)")
    return out


def _frame_from_columns(source: Path, columns: dict[str, object],
                        skipped: list[str]) -> pd.DataFrame:
    """A DataFrame from equal-length 1-D columns (HDF5 / MATLAB)."""
    if not columns:
        listed = f" (skipped: {', '.join(skipped[:10])})" if skipped else ""
        raise InputError(f"{source}: no 1-D column datasets or variables found{listed}")
    lengths = {name: len(values) for name, values in columns.items()}
    if len(set(lengths.values())) > 1:
        first = next(iter(lengths))
        other = next(n for n in lengths if lengths[n] != lengths[first])
        raise InputError(f"{source}: columns differ in length ('{first}' has {lengths[first]} "
                         f"rows, '{other}' has {lengths[other]})")
    return pd.DataFrame({name: _as_series_values(v) for name, v in columns.items()}, copy=False)


def _as_series_values(values):
    array = np.asarray(values) if not isinstance(values, list) else np.array(values, dtype=object)
    if array.dtype.kind in "SU":
        array = np.array([_decode(v) for v in array], dtype=object)
    return array


def _decode(value) -> str:
    if isinstance(value, bytes | np.bytes_):
        try:
            return bytes(value).decode("utf-8")
        except UnicodeDecodeError:
            return bytes(value).decode("latin-1")
    return str(value)


# --------------------------------------------------------------------------------------------
# text
# --------------------------------------------------------------------------------------------

def _read_text(source: Path) -> pd.DataFrame:
    raw = source.read_bytes()
    if not raw.strip():
        raise InputError(f"{source}: empty file")
    text = None
    for encoding in ("utf-8-sig", "cp1252", "latin-1"):
        try:
            text = raw.decode(encoding)
            break
        except UnicodeDecodeError:
            continue
    assert text is not None  # latin-1 decodes any byte string
    lines = [ln for ln in text[:65536].splitlines() if ln.strip()]
    if len(text) > 65536 and len(lines) > 1:
        lines.pop()  # possibly cut in the middle
    header = lines[0]
    sample = lines[1:50]
    sep, decimal = _sniff(header, sample, source.suffix.lower())
    names = _split_line(header, sep)
    units = _units_row(source, names, lines[1:3], sep, decimal) if len(lines) > 1 else None
    if units is not None:
        text = _drop_second_line(text)
        sep, decimal = _sniff(header, lines[2:51], source.suffix.lower())
    try:
        frame = pd.read_csv(io.StringIO(text), sep=sep, decimal=decimal, skipinitialspace=True,
                            engine="c", skip_blank_lines=True)
        flags = [c for c in frame.columns if pd.api.types.is_bool_dtype(frame[c].dtype)]
        if flags:
            # pandas turns the words true/false into booleans: keep such columns as written
            # (a column parsed to bool on purpose, e.g. ``converged``, is parsed from the text)
            frame = pd.read_csv(io.StringIO(text), sep=sep, decimal=decimal,
                                skipinitialspace=True, engine="c", skip_blank_lines=True,
                                dtype={c: str for c in flags})
    except pd.errors.EmptyDataError as exc:
        raise InputError(f"{source}: empty file") from exc
    except pd.errors.ParserError as exc:
        message = str(exc).strip().splitlines()[-1]
        found = re.search(r"line (\d+)", message)
        if found:
            row = int(found.group(1)) - 1
            message = f"data row {row}: wrong number of fields ({message})"
        raise InputError(f"{source}: {message}") from exc
    for position, name in enumerate(names):
        if name and names.index(name) != position:
            raise InputError(f"{source}: columns {names.index(name) + 1} and {position + 1} are "
                             f"both named '{name}'")
    frame.columns = [str(c).strip() for c in frame.columns]
    unnamed = [c for c in frame.columns if c.startswith("Unnamed: ")]
    if unnamed:
        position = list(frame.columns).index(unnamed[0]) + 1
        raise InputError(f"{source}: column {position} has no name in the header")
    if units is not None and len(names) == frame.shape[1]:
        frame.columns = [_with_unit(source, name, unit) for name, unit in zip(names, units,
                                                                              strict=True)]
    return frame


def _split_line(line: str, sep: str) -> list[str]:
    """The cells of one line of a text table, stripped."""
    if sep == r"\s+":
        cells = line.split()
    else:
        cells = next(csv.reader([line], delimiter=sep, skipinitialspace=True), [])
    return [c.strip() for c in cells]


_BRACKETED = re.compile(r"\[(?P<unit>[^\[\]]*)\]")
#: Cells of a units row that mean "no unit".
_NO_UNIT = ("", "-")


def _cell_kind(cell: str, decimal: str) -> str:
    """``blank``, ``unit`` (a known unit or ``[…]``), ``number`` or ``word``."""
    if not cell:
        return "blank"
    if _BRACKETED.fullmatch(cell):
        return "unit"
    try:
        float(cell.replace(decimal, ".") if decimal != "." else cell)
        return "number"
    except ValueError:
        pass
    return "unit" if is_known_unit(cell) else "word"


def _units_row(source: Path, names: list[str], rows: list[str], sep: str,
               decimal: str) -> list[str | None] | None:
    """The units of the row right under the header, or ``None`` if it is a data row.

    A units row has at least one cell that is a known unit (not a number) or in brackets, and
    every other cell empty, a known unit or in brackets (``1`` counts as the unit 1). A row of
    units but for a few words, over columns that hold numbers below it, is a units row with an
    unknown unit: an error naming the column and the unit.
    """
    cells = _split_line(rows[0], sep)
    if len(cells) > len(names):
        return None
    cells += [""] * (len(names) - len(cells))
    kinds = [_cell_kind(c, decimal) for c in cells]
    plain_numbers = [c for c, k in zip(cells, kinds, strict=True)
                     if k == "number" and not is_known_unit(c)]
    if "unit" not in kinds or plain_numbers:
        return None
    if "word" in kinds:
        below = _split_line(rows[1], sep) if len(rows) > 1 else []
        below += [""] * (len(names) - len(below))
        words = [i for i, k in enumerate(kinds) if k == "word"]
        if not all(_cell_kind(below[i], decimal) == "number" for i in words):
            return None  # a data row of text (a units row would leave text columns empty)
    units: list[str | None] = []
    for name, cell in zip(names, cells, strict=True):
        match = _BRACKETED.fullmatch(cell)
        unit = (match["unit"] if match else cell).strip()
        if unit in _NO_UNIT:
            units.append(None)
            continue
        lookup_unit(unit, where=f"{source}: units row, column '{name}'")  # unknown: an error
        units.append(unit)
    return units


def _with_unit(source: Path, name: str, unit: str | None) -> str:
    """The header name with the unit of the units row, as ``name [unit]``."""
    if unit is None:
        return name
    base, own = split_unit(name)
    if own is None:
        return f"{name} [{unit}]"
    if lookup_unit(own, where=f"{source}: column '{name}'") != lookup_unit(unit):
        raise InputError(f"{source}: column '{name}': unit [{own}] in the header disagrees "
                         f"with '{unit}' in the units row")
    return name


def _drop_second_line(text: str) -> str:
    """``text`` without its second non-blank line (the units row)."""
    seen = 0
    for match in re.finditer(r"[^\r\n]*(?:\r\n|\r|\n|$)", text):
        if match.group().strip():
            seen += 1
            if seen == 2:
                return text[:match.start()] + text[match.end():]
    return text


def _sniff(header: str, sample: list[str], suffix: str) -> tuple[str, str]:
    """The delimiter and decimal separator of a text table."""
    candidates = ["\t", ";", ",", "|"] if suffix == ".tsv" else [",", ";", "\t", "|"]
    counts = {d: header.count(d) for d in candidates}
    best = max(candidates, key=lambda d: counts[d])
    if counts[best] == 0:
        fields = header.split()
        if len(fields) > 1 and sample and all(len(s.split()) == len(fields) for s in sample[:5]):
            return r"\s+", "."
        return ",", "."
    if best == ";" and sample:
        try:
            rows = list(csv.reader(sample[:20], delimiter=";"))
        except csv.Error:
            rows = []
        cells = [c.strip() for r in rows for c in r]
        comma = sum(bool(re.fullmatch(r"[-+]?\d+,\d+([eE][-+]?\d+)?", c)) for c in cells)
        dot = sum(bool(re.fullmatch(r"[-+]?\d*\.\d+([eE][-+]?\d+)?", c)) for c in cells)
        if comma > dot:
            return ";", ","
    return best, "."


# --------------------------------------------------------------------------------------------
# parquet
# --------------------------------------------------------------------------------------------

def _read_parquet(source: Path) -> pd.DataFrame:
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


# --------------------------------------------------------------------------------------------
# HDF5
# --------------------------------------------------------------------------------------------

def _open_hdf5(source: Path) -> h5py.File:
    try:
        return h5py.File(source, "r")
    except OSError as exc:
        raise InputError(f"{source}: cannot read as HDF5 (truncated or corrupt file?): "
                         f"{_short(exc)}") from exc


def _short(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return text[:200]


def _read_hdf5(source: Path, group: str | None, skipped: list[str]) -> dict[str, object]:
    with _open_hdf5(source) as f:
        try:
            return _hdf5_columns(source, f, group, skipped)
        except (OSError, RuntimeError, KeyError) as exc:
            raise InputError(f"{source}: cannot read as HDF5 (truncated or corrupt file?): "
                             f"{_short(exc)}") from exc


def _attr_str(node, name: str) -> str | None:
    if name not in node.attrs:
        return None
    value = node.attrs[name]
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(-1)[0]
    if isinstance(value, bytes | np.bytes_ | str | np.str_):
        return _decode(value)
    return None


def _select_group(source: Path, f: h5py.File, group: str | None) -> h5py.Group:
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
    node = _select_group(source, f, group)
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
    unit = _attr_str(dataset, "unit") or _attr_str(dataset, "units")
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
        declared = [_decode(c) for c in np.asarray(declared).reshape(-1)]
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
    if _attr_str(node, "pandas_type") is not None:
        return node
    found = [child for child in node.values()
             if isinstance(child, h5py.Group) and _attr_str(child, "pandas_type") is not None]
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
    kind = _attr_str(node, "pandas_type")
    label = node.name
    if kind == "frame_table":
        raise InputError(f"{source}: '{label}' is a pandas table in 'table' format, which needs "
                         f"PyTables; save it with format='fixed', or as Parquet or CSV")
    if kind != "frame":
        raise InputError(f"{source}: '{label}' is a pandas '{kind}' object, not a DataFrame")
    names = [_decode(c) for c in np.asarray(node["axis0"][()]).reshape(-1)]
    blocks = sorted((k for k in node if re.fullmatch(r"block\d+_items", k)),
                    key=lambda k: int(re.findall(r"\d+", k)[0]))
    columns: dict[str, object] = {}
    for items_key in blocks:
        number = items_key[len("block"):-len("_items")]
        values_node = node[f"block{number}_values"]
        items = [_decode(c) for c in np.asarray(node[items_key][()]).reshape(-1)]
        if not isinstance(values_node, h5py.Dataset) or values_node.dtype.kind not in "biuf":
            raise InputError(f"{source}: pandas table '{label}': columns "
                             f"{', '.join(items)} are stored as pickled Python objects "
                             f"(text columns), which rptcal does not load; save the table as "
                             f"Parquet or CSV, or one dataset per column")
        values = np.asarray(values_node[()])
        if "shape" in values_node.attrs:  # pandas' sentinel for an empty block
            values = np.empty((0, len(items)))
        values = _pandas_datetimes(values, _attr_str(values_node, "value_type"))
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
# MDF
# --------------------------------------------------------------------------------------------

def _read_mdf(source: Path, rate: float | None, cmap: Mapping[str, str] | None,
              skipped: list[str]) -> dict[str, object]:
    """The channels of an MDF file on one time base, named as columns (see :mod:`rptcal.io.mdf`).

    The time base is ``t`` unless the channel map maps ``t`` itself (to the master channel's
    name, or to another channel). A channel whose unit is unknown is skipped, unless it is a
    canonical channel or mapped by ``cmap`` (then :func:`read_table` reports the unit).
    """
    mapped = {split_unit(raw)[0] for raw in (cmap or {}).values()} | set((cmap or {}).values())

    def skip(name: str, unit: str) -> str | None:
        if unit and not is_known_unit(unit) and channel_si(name) is None and name not in mapped:
            return f"unknown unit '{unit}'"
        return None

    result = read_mdf_columns(source, rate=rate, skip=skip)
    skipped.extend(result.skipped)
    columns = result.columns
    if not (cmap and TIME in cmap):
        named_t = [c for c in columns if c != result.time_name and split_unit(c)[0] == TIME]
        if named_t:
            raise InputError(f"{source}: channel '{named_t[0]}' is named like the time base "
                             f"'{TIME}' (the time master '{split_unit(result.time_name)[0]}'); "
                             f"map '{TIME}' to one of them in a channel map")
        columns = {(TIME if c == result.time_name else c): v for c, v in columns.items()}
    return columns


# --------------------------------------------------------------------------------------------
# MATLAB
# --------------------------------------------------------------------------------------------

def _read_mat(source: Path, group: str | None, skipped: list[str]) -> dict[str, object]:
    with open(source, "rb") as handle:
        head = handle.read(520)
    if len(head) == 0:
        raise InputError(f"{source}: empty file")
    if head[512:520] == _HDF5_SIGNATURE or head[:8] == _HDF5_SIGNATURE:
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
        raise InputError(f"{source}: unsupported MATLAB file ({_short(exc)})") from exc
    except (ValueError, TypeError, OSError, EOFError) as exc:
        raise InputError(f"{source}: cannot read as MATLAB .mat (truncated or corrupt?): "
                         f"{_short(exc)}") from exc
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
    return _attr_str(node, "MATLAB_class")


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
    with _open_hdf5(source) as f:
        try:
            node = _select_group(source, f, group)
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
                             f"{_short(exc)}") from exc
    return _scalar_vs_vector(columns, skipped)


# --------------------------------------------------------------------------------------------
# writing HDF5
# --------------------------------------------------------------------------------------------

def _write_hdf5(df: pd.DataFrame, path: Path) -> None:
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
                values = np.array(["" if _is_blank(v) else str(v) for v in series.tolist()],
                                  dtype=object)
                f.create_dataset(name, data=values, dtype=h5py.string_dtype("utf-8"),
                                 compression="gzip")
        f.attrs["columns"] = np.array(list(df.columns), dtype=h5py.string_dtype("utf-8"))
