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

import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import pandas as pd

from rptcal.errors import InputError
from rptcal.io.atomic import atomic_write
from rptcal.io.channels import apply_channel_map, load_channel_map
from rptcal.io.columns import (
    TIME,
    as_text,
    auto_convert,
    bool_column,
    canonical_name,
    check_required,
    datetime_seconds,
    frame_from_columns,
    numeric_column,
    parse_bool,
    to_float,
)
from rptcal.io.formats import ALL_SUFFIXES
from rptcal.io.formats.hdf5 import HDF5_SUFFIXES, read_hdf5, read_hdf5_metadata, write_hdf5
from rptcal.io.formats.mat import MAT_SUFFIXES, read_mat
from rptcal.io.formats.mdf import MDF_SUFFIXES, check_rate, column_word, read_mdf
from rptcal.io.formats.parquet import (
    PARQUET_SUFFIXES,
    read_parquet,
    read_parquet_metadata,
    write_parquet,
)
from rptcal.io.formats.text import TEXT_SUFFIXES, read_text_table
from rptcal.io.numeric import NumericColumns, all_finite, read_numeric_columns
from rptcal.io.units import to_si

__all__ = [
    "TEXT_SUFFIXES",
    "PARQUET_SUFFIXES",
    "HDF5_SUFFIXES",
    "MAT_SUFFIXES",
    "MDF_SUFFIXES",
    "TIME",
    "read_table",
    "NumericColumns",
    "all_finite",
    "read_numeric_columns",
    "numeric_column",
    "bool_column",
    "write_table",
    "read_table_metadata",
]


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
    check_rate(source, rate)
    cmap = channels
    if cmap is not None and not isinstance(cmap, Mapping):
        cmap = load_channel_map(cmap)
    skipped: list[str] = []
    if suffix in TEXT_SUFFIXES:
        raw = read_text_table(source)
    elif suffix in PARQUET_SUFFIXES:
        raw = read_parquet(source)
    elif suffix in HDF5_SUFFIXES:
        raw = frame_from_columns(source, read_hdf5(source, group, skipped), skipped)
    elif suffix in MAT_SUFFIXES:
        raw = frame_from_columns(source, read_mat(source, group, skipped), skipped)
    elif suffix in MDF_SUFFIXES:
        raw = frame_from_columns(source, read_mdf(source, rate, cmap, skipped), skipped)
    else:
        known = ", ".join(ALL_SUFFIXES)
        raise InputError(f"{source}: unknown table format '{source.suffix}' (known: {known})")

    if raw.shape[1] == 0:
        raise InputError(f"{source}: no columns")
    if raw.shape[0] == 0:
        raise InputError(f"{source}: no data rows")

    renames = apply_channel_map([str(c) for c in raw.columns], cmap, source)
    bool_names = set(booleans)
    text_names = set(text)
    what = column_word(suffix)

    data: dict[str, object] = {}
    units: dict[str, str | None] = {}
    stored: dict[str, str] = {}
    origin: dict[str, str] = {}
    time_origin: str | None = None
    for position, column in enumerate(raw.columns):
        raw_name = str(column)
        name, unit = canonical_name(source, position, raw_name, renames, origin, what)
        series = raw.iloc[:, position]
        stored[name] = str(series.dtype)
        where = f"{source}: {what} '{raw_name}'"
        if name in bool_names:
            data[name] = parse_bool(series, where)
        elif name == TIME and unit is None and \
                (dated := datetime_seconds(series, where)) is not None:
            data[name], time_origin = dated
        elif name in text_names and unit is None:
            data[name] = as_text(series)
        elif unit is not None:
            data[name] = to_si(to_float(series, where), unit, where=where)
        else:
            data[name] = auto_convert(series)
        units[name] = unit

    n_rows = raw.shape[0]
    del raw
    # The converted columns are not copied once more into one block.
    frame = pd.DataFrame(data, index=pd.RangeIndex(n_rows), copy=False)
    check_required(source, required, list(frame.columns))
    frame.attrs["path"] = str(source)
    frame.attrs["units"] = units
    frame.attrs["stored"] = stored
    frame.attrs["skipped"] = skipped
    frame.attrs["time_origin"] = time_origin
    return frame


def write_table(df: pd.DataFrame, path: str | os.PathLike, *, force: bool = False,
                metadata: str | None = None, dictionary: bool = True) -> Path:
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
    dictionary : bool
        Parquet only: dictionary-encode the columns (pyarrow's default); false writes them
        plain-encoded, faster for values that hardly repeat (a run of ``rptcal emulate``).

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
            write_parquet(plain, tmp, metadata, dictionary=dictionary)
        else:
            write_hdf5(plain, tmp, metadata)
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
        return read_parquet_metadata(target)
    if suffix in HDF5_SUFFIXES:
        return read_hdf5_metadata(target)
    return None
