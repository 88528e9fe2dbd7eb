"""Columns of a table (SPEC §3.1): names, units and cell conversion, whatever the format.

A reader of :mod:`rptcal.io.formats` gives raw columns; :func:`canonical_name` turns each header
into its canonical name and unit (channel map first, then the ``[unit]`` stripped, the unit of
the quantity of its channel) and the converters turn the cells into SI numbers, booleans, text
or seconds from the first date and time, naming the file, the column and the 1-based data row
of the first bad cell. :func:`numeric_column` and :func:`bool_column` take one column of a
table of :func:`rptcal.io.tables.read_table`.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from rptcal.errors import InputError
from rptcal.io.channels import check_channel_unit
from rptcal.io.units import split_unit

__all__ = ["TIME", "canonical_name", "check_required", "numeric_column", "bool_column",
           "to_float", "auto_convert", "datetime_seconds", "as_text", "parse_bool", "is_blank",
           "decode", "frame_from_columns"]

#: The canonical name of the time column.
TIME = "t"
_TRUE = {"true", "t", "yes", "y", "1", "1.0", "on"}
_FALSE = {"false", "f", "no", "n", "0", "0.0", "off"}


# --------------------------------------------------------------------------------------------
# names
# --------------------------------------------------------------------------------------------

def canonical_name(source: Path, position: int, raw_name: str, renames: Mapping[str, str],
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


def check_required(source: Path, required: Iterable[str], found: list[str]) -> None:
    missing = [c for c in required if c not in found]
    if missing:
        listed = ", ".join(found)
        what = "column" if len(missing) == 1 else "columns"
        names = ", ".join(f"'{c}'" for c in missing)
        raise InputError(f"{source}: missing {what} {names} (columns: {listed})")


# --------------------------------------------------------------------------------------------
# one column of a table
# --------------------------------------------------------------------------------------------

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
    values = to_float(df[name], f"{source}: column '{name}'")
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
    return parse_bool(df[name], f"{source}: column '{name}'")


# --------------------------------------------------------------------------------------------
# cell conversion
# --------------------------------------------------------------------------------------------

def is_blank(value) -> bool:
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


def to_float(series: pd.Series, where: str) -> np.ndarray:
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


def auto_convert(series: pd.Series):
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
    return as_text(series)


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


def datetime_seconds(series: pd.Series, where: str) -> tuple[np.ndarray, str | None] | None:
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


def as_text(series: pd.Series) -> pd.Series:
    """A column as strings; whole numbers given as numbers keep no ``.0`` (run ids)."""
    def text(value):
        if isinstance(value, str) or is_blank(value):
            return value if isinstance(value, str) else np.nan
        if isinstance(value, float | np.floating) and float(value).is_integer():
            return str(int(value))
        if isinstance(value, bytes | np.bytes_):
            return decode(value)
        return str(value)

    return series.astype(object).map(text).astype("str")


def parse_bool(series: pd.Series, where: str) -> np.ndarray:
    if pd.api.types.is_bool_dtype(series.dtype):
        return series.to_numpy(dtype=bool)
    out = np.empty(len(series), dtype=bool)
    for row, cell in enumerate(series.tolist()):
        if isinstance(cell, (bool, np.bool_)):
            out[row] = bool(cell)
            continue
        if isinstance(cell, (int, float, np.integer, np.floating)) and not is_blank(cell):
            text = repr(float(cell))
        else:
            text = "" if is_blank(cell) else str(cell).strip().lower()
        if text in _TRUE:
            out[row] = True
        elif text in _FALSE:
            out[row] = False
        else:
            raise InputError(f"{where}, row {row + 1}: not a boolean ('{cell}'; use true/false)")
    return out


def frame_from_columns(source: Path, columns: dict[str, object],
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
        array = np.array([decode(v) for v in array], dtype=object)
    return array


def decode(value) -> str:
    if isinstance(value, bytes | np.bytes_):
        try:
            return bytes(value).decode("utf-8")
        except UnicodeDecodeError:
            return bytes(value).decode("latin-1")
    return str(value)
