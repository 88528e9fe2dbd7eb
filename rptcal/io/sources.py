"""Rig logs given as files or as pandas DataFrames: one name, one reader and one SHA-256 for both.

The stage functions (``fit_friction``, ``identify_inertia``, ``calibrate_dtc``) take each log as a
path or as a :class:`pandas.DataFrame` holding what :func:`rptcal.io.logs.read_log` makes of a
file: the canonical columns of SPEC §3.3 (``t``, ``omega1``, ``tau1``, ``tau_set1`` …) in SI
units. A :class:`LogSource` hides the difference:

* **name** — a file is named by its path as given; a DataFrame by ``<DataFrame k>``, ``k``
  counting the DataFrames of one call from 1 in the order they are given (the logs first, then
  the other log arguments, e.g. ``torque_steps``). Messages and the fragment's provenance use it.
* **reading** — a file through :func:`~rptcal.io.logs.read_log` (formats, units, channel maps);
  a DataFrame through :func:`~rptcal.io.logs.log_from_frame`, so both get the same checks and the
  same one-line errors (a missing column, time not increasing …). A ``t`` index counts as the
  column ``t``. A column named with a unit (``omega1 [rpm]``) is refused: a DataFrame is taken in
  SI, and the channel map applies to files only.
* **SHA-256** — a file's bytes (:func:`rptcal.provenance.file_sha256`); a DataFrame's *values*
  (:func:`frame_sha256`), not its Parquet bytes, which depend on the writer's version and options.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from rptcal.errors import InputError

__all__ = ["Log", "Logs", "LogSource", "log_sources", "frame_sha256", "finished", "file_paths",
           "provenance_hashes"]

#: One log: a file or a DataFrame.
Log = str | os.PathLike | pd.DataFrame
#: A log argument of a stage function: one log or a sequence of them.
Logs = Log | Sequence[Log]


def _is_frame(value: Any) -> bool:
    return isinstance(value, pd.DataFrame)


def frame_sha256(frame: pd.DataFrame) -> str:
    """SHA-256 of a DataFrame's values, as 64 lowercase hex digits.

    Hashed per column, in column order: the column name (UTF-8), its row count and its values —
    numeric and boolean columns as little-endian float64 (missing values as one NaN), other
    columns as their text (``str`` of each value, separated by U+001F). The index, the dtypes
    (float32 and float64 holding the same numbers hash alike) and ``attrs`` are not hashed: two
    frames with the same hash give the same log.

    Parameters
    ----------
    frame : pandas.DataFrame
        The frame.

    Returns
    -------
    str
        The digest.
    """
    h = hashlib.sha256(b"rptcal.frame-values.v1\n")
    for name in frame.columns:
        col = frame[name]
        h.update(f"{name}\x00{len(col)}\x00".encode())
        if pd.api.types.is_numeric_dtype(col.dtype) or pd.api.types.is_bool_dtype(col.dtype):
            values = np.ascontiguousarray(col.to_numpy(dtype="<f8", na_value=np.nan))
            if np.isnan(values).any():   # one bit pattern for every missing value
                values = np.where(np.isnan(values), np.nan, values)
            h.update(b"f8\x00")
            h.update(memoryview(values).cast("B"))
        else:
            h.update(b"text\x00")
            h.update("\x1f".join(map(str, col.tolist())).encode("utf-8", "surrogatepass"))
    return h.hexdigest()


def finished(value: str) -> Future[str]:
    """A future that already holds ``value`` (a digest computed in this thread)."""
    fut: Future[str] = Future()
    fut.set_result(value)
    return fut


@dataclass(frozen=True)
class LogSource:
    """One log of a stage: a file or a DataFrame (module notes).

    Parameters
    ----------
    name : str
        The path as given, or ``<DataFrame k>``.
    path : Path or None
        The file; None for a DataFrame.
    frame : pandas.DataFrame or None
        The DataFrame; None for a file.
    """

    name: str
    path: Path | None = None
    frame: pd.DataFrame | None = field(default=None, repr=False, compare=False)
    _digest: list[str] = field(default_factory=list, init=False, repr=False, compare=False)

    def __str__(self) -> str:
        return self.name

    @property
    def is_file(self) -> bool:
        """Whether the log is a file."""
        return self.path is not None

    @property
    def label(self) -> str:
        """A short name: the file's name without its folder, or ``<DataFrame k>``."""
        return self.path.name if self.path is not None else self.name

    def read(self, *, channels=None, keep_float32: bool = False, rate: float | None = None):
        """The validated log (:class:`~rptcal.io.logs.RigLog`).

        Parameters
        ----------
        channels : mapping, path or None
            Channel map of a file (not applied to a DataFrame).
        keep_float32 : bool
            Keep a file's float32 channels as float32 (:func:`~rptcal.io.logs.read_log`).
        rate : float or None
            MDF files: the resampling rate [Hz].

        Raises
        ------
        InputError
            As :func:`~rptcal.io.logs.read_log` for a file; for a DataFrame the same messages
            from :func:`~rptcal.io.logs.log_from_frame`, and a column named with a unit.
        """
        from rptcal.io.logs import log_from_frame, read_log

        if self.path is not None:
            return read_log(self.path, channels=channels, keep_float32=keep_float32, rate=rate)
        if channels is not None:
            from rptcal.console import warn

            warn(f"{self.name}: the channel map applies to log files only; a DataFrame is taken "
                 "with canonical column names")
        return log_from_frame(self._canonical_frame(), self.name)

    def _canonical_frame(self) -> pd.DataFrame:
        """The DataFrame as a log table: ``t`` from the index if need be, ``attrs`` of its own
        (a frame from :func:`~rptcal.io.tables.read_table` names its file there)."""
        from rptcal.io.units import split_unit

        frame = self.frame
        if "t" not in frame.columns and frame.index.name == "t":
            frame = frame.reset_index()
        for col in frame.columns:
            base, unit = split_unit(str(col))
            if unit is not None:
                raise InputError(f"{self.name}: column '{col}': a DataFrame log is taken with "
                                 f"canonical names in SI units; convert it to '{base}' in SI (or "
                                 "read the file with rptcal.read_log / rptcal.read_table)")
        frame = frame.copy(deep=False)
        frame.attrs = {"path": self.name}
        return frame

    def size(self) -> int | None:
        """The file's size [B] (None for a DataFrame or a file that cannot be stat'ed)."""
        if self.path is None:
            return None
        try:
            return self.path.stat().st_size
        except OSError:
            return None

    def sha256(self) -> str:
        """The SHA-256 of the file's bytes or of the DataFrame's values (module notes)."""
        from rptcal.provenance import file_sha256

        if self.path is not None:
            return file_sha256(self.path)
        if not self._digest:            # a DataFrame is hashed once
            self._digest.append(frame_sha256(self._canonical_frame()))
        return self._digest[0]

    def sha256_later(self) -> Future[str]:
        """:meth:`sha256` in a background thread (:func:`rptcal.provenance.file_sha256_later`)."""
        from rptcal.cores import worker_pool

        return worker_pool().submit(self.sha256)

    def same_file(self, other: LogSource) -> bool:
        """Whether both are the same file (by real path) or the same DataFrame object."""
        if self.path is None or other.path is None:
            return self.frame is not None and self.frame is other.frame
        try:
            return self.path.resolve() == other.path.resolve()
        except OSError:
            return str(self.path) == str(other.path)


def _as_list(logs: Any) -> list:
    if logs is None:
        return []
    if _is_frame(logs) or isinstance(logs, (str, os.PathLike, LogSource)):
        return [logs]
    return list(logs)


def log_sources(*groups: Any) -> list[list[LogSource]]:
    """The logs of each argument as sources, the DataFrames numbered across all of them.

    Parameters
    ----------
    *groups : path, DataFrame, or sequence of them, or None
        One log argument each (a single log or a sequence of logs).

    Returns
    -------
    list of list of LogSource
        One list per argument, in order.

    Raises
    ------
    InputError
        An entry that is neither a path nor a DataFrame.
    """
    k = 0
    out: list[list[LogSource]] = []
    for group in groups:
        these = []
        for item in _as_list(group):
            if isinstance(item, LogSource):
                these.append(item)
            elif _is_frame(item):
                k += 1
                these.append(LogSource(f"<DataFrame {k}>", frame=item))
            elif isinstance(item, (str, os.PathLike)):
                these.append(LogSource(str(Path(item)), path=Path(item)))
            else:
                raise InputError(f"a log must be a file path or a pandas DataFrame, got "
                                 f"{type(item).__name__}")
        out.append(these)
    return out


def file_paths(sources: Iterable[LogSource]) -> list[Path]:
    """The paths of the sources that are files (for the output checks)."""
    return [s.path for s in sources if s.path is not None]


def provenance_hashes(sources: Sequence[LogSource], started: dict[str, Future[str]] | None = None
                      ) -> dict[str, Future[str]]:
    """``{name: digest future}`` of every source for :func:`rptcal.io.fragment.make_fragment`.

    Files not yet in ``started`` are left to ``make_fragment`` (it hashes them); DataFrames are
    hashed here unless started.
    """
    out = dict(started or {})
    for s in sources:
        if s.path is None and s.name not in out:
            out[s.name] = finished(s.sha256())
    return out
