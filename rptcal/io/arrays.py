"""A table given as named 1-D arrays, written without building a DataFrame where it can be.

:func:`write_columns` is :func:`rptcal.io.tables.write_table` for columns in a dict: the same
formats, checks and values, but a Parquet file of numeric columns is written with pyarrow alone
(:func:`rptcal.io.formats.parquet.write_parquet_columns`), so that a run of ``rptcal emulate``
does not import pandas (some 0.3 s), and plain-encoded by default (``dictionary=False``: the
columns of a run hardly repeat a value, and dictionary-encoding them took three quarters of
the writing time).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from rptcal.errors import InputError
from rptcal.io.suffixes import HDF5_SUFFIXES, PARQUET_SUFFIXES

__all__ = ["write_columns", "writer_modules"]


def writer_modules(path: str | os.PathLike) -> tuple[str, ...]:
    """The modules :func:`write_columns` imports to write ``path`` (by its suffix).

    For :func:`rptcal.lazy.import_ahead`: pyarrow for Parquet (numeric columns are written with
    it alone), pandas and the table writer for CSV and HDF5, none for an unknown suffix (which
    :func:`write_columns` refuses).

    Parameters
    ----------
    path : str or path-like
        The file to be written.

    Returns
    -------
    tuple of str
    """
    suffix = Path(path).suffix.lower()
    if suffix in PARQUET_SUFFIXES:
        return ("pyarrow", "pyarrow.parquet", "rptcal.io.formats.parquet", "rptcal.io.atomic")
    if suffix in (".csv", *HDF5_SUFFIXES):
        return ("pandas", "rptcal.io.tables")
    return ()


def write_columns(columns: Mapping[str, np.ndarray], path: str | os.PathLike, *,
                  force: bool = False, metadata: str | None = None,
                  dictionary: bool = False) -> Path:
    """Write a table of columns atomically, format by suffix (as :func:`write_table`).

    Parameters
    ----------
    columns : mapping of str to array_like
        Column name → equal-length 1-D array, in the order of the file.
    path : str or path-like
        ``.csv``, ``.parquet``/``.pq`` or ``.h5``/``.hdf5``/``.hdf``.
    force : bool
        Replace an existing file.
    metadata : str, optional
        Text (JSON) stored with the table (see :func:`rptcal.io.tables.write_table`).
    dictionary : bool
        Parquet: dictionary-encode the columns (as :func:`~rptcal.io.tables.write_table`
        does); by default they are plain-encoded (the same values, written faster).

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    OutputExistsError
        The file exists and ``force`` is false.
    InputError
        Unknown suffix, non-string names or columns of unequal length.
    """
    target = Path(path)
    suffix = target.suffix.lower()
    arrays = {name: np.asarray(col) for name, col in columns.items()}
    if any(not isinstance(c, str) for c in arrays):
        raise InputError(f"{target}: column names must be unique strings to be written")
    if suffix not in (".csv", *PARQUET_SUFFIXES, *HDF5_SUFFIXES):
        raise InputError(f"{target}: cannot write a table as '{target.suffix}' "
                         f"(use .csv, .parquet or .h5)")
    from rptcal.io.formats.parquet import plain_numeric, write_parquet_columns

    lengths = {a.shape[0] if a.ndim else -1 for a in arrays.values()}
    if suffix in PARQUET_SUFFIXES and len(lengths) <= 1 and \
            all(plain_numeric(a) for a in arrays.values()):
        from rptcal.io.atomic import atomic_write

        with atomic_write(target, force=force) as tmp:
            write_parquet_columns(arrays, tmp, metadata, dictionary=dictionary)
        return target
    import pandas as pd

    from rptcal.io.tables import write_table

    try:
        frame = pd.DataFrame(arrays)
    except ValueError as exc:
        raise InputError(f"{target}: the columns cannot form a table ({exc})") from None
    return write_table(frame, target, force=force, metadata=metadata, dictionary=dictionary)
