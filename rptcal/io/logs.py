"""Rig logs (SPEC §3.3): a time series per test → :class:`RigLog`, validated.

A log has a time column ``t`` (strictly increasing, never missing) and any of the channels
``omega1``, ``omega2`` [rad/s], ``tau1``, ``tau2``, ``tau_set1``, ``tau_set2`` [N·m]; other numeric
columns are kept too. Missing values (NaN) in the channels are allowed, as real logs have
dropouts, and are reported in :attr:`RigLog.notes`, as are gaps in the sample times.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from rptcal.errors import InputError
from rptcal.io.tables import numeric_column, read_table

__all__ = ["KNOWN_CHANNELS", "GAP_FACTOR", "RigLog", "read_log", "log_from_frame"]

#: The channels of SPEC §3.3 besides ``t``.
KNOWN_CHANNELS = ("omega1", "omega2", "tau1", "tau2", "tau_set1", "tau_set2")

#: A time step longer than this many median steps is reported as a gap.
GAP_FACTOR = 5.0

_MAX_GAP_NOTES = 10
_RUNNER_CHANNEL = re.compile(r"^(?:omega|tau)(\d+)$")


@dataclass
class RigLog:
    """A validated rig log.

    Parameters
    ----------
    path : str
        The file it was read from.
    t : numpy.ndarray
        Sample times, strictly increasing [s].
    channels : dict of str to numpy.ndarray
        Every other numeric column, float64, same length as ``t``, NaN where missing [SI].
    notes : list of str
        Human-readable remarks on the data (gaps, missing values, ignored columns).
    """

    path: str
    t: np.ndarray
    channels: dict[str, np.ndarray]
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.t.size)

    def __contains__(self, name: object) -> bool:
        return name == "t" or name in self.channels

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        self.require(name)
        return self.channels[name]

    @property
    def names(self) -> list[str]:
        """``t`` and the channel names, in file order."""
        return ["t", *self.channels]

    @property
    def median_dt(self) -> float:
        """Median sample interval [s] (NaN for fewer than two samples)."""
        return float(np.median(np.diff(self.t))) if self.t.size > 1 else float("nan")

    def runners(self) -> list[int]:
        """Drivetrain indices whose speed (``omegaN``) or torque (``tauN``) channel is present."""
        found = {int(m.group(1)) for name in self.channels if (m := _RUNNER_CHANNEL.match(name))}
        return sorted(found)

    def has(self, *names: str) -> bool:
        """Whether all the named channels are present."""
        return all(name in self for name in names)

    def require(self, *names: str) -> None:
        """Raise :class:`~rptcal.errors.InputError` naming the first absent channel."""
        for name in names:
            if name not in self:
                present = ", ".join(self.names)
                raise InputError(f"{self.path}: no channel '{name}' (channels: {present})")


def _format_time(value: float) -> str:
    return repr(float(value))


def log_from_frame(frame: pd.DataFrame, path: str | None = None) -> RigLog:
    """Validate a table (from :func:`~rptcal.io.tables.read_table`) as a rig log.

    Parameters
    ----------
    frame : pandas.DataFrame
        Canonical columns in SI; must contain ``t``.
    path : str or None
        The source, for messages (default ``frame.attrs["path"]``).

    Returns
    -------
    RigLog
        The log.

    Raises
    ------
    InputError
        ``t`` is missing, has a missing or non-numeric value, or is not strictly increasing; a
        known channel (SPEC §3.3) holds text.
    """
    source = path if path is not None else str(frame.attrs.get("path", "<log>"))
    if frame.attrs.get("path") is None:
        frame = frame.copy()
        frame.attrs["path"] = source
    if "t" not in frame.columns:
        found = ", ".join(str(c) for c in frame.columns)
        raise InputError(f"{source}: missing column 't' (columns: {found})")
    t = numeric_column(frame, "t", allow_nan=True)
    bad = np.flatnonzero(np.isnan(t))
    if bad.size:
        raise InputError(f"{source}: column 't', row {bad[0] + 1}: time missing (NaN)")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise InputError(f"{source}: column 't', row {bad[0] + 1}: time not finite ({t[bad[0]]})")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0.0)
    if bad.size:
        i = int(bad[0])
        more = f"; {bad.size} such rows" if bad.size > 1 else ""
        raise InputError(f"{source}: column 't', row {i + 2}: time not increasing "
                         f"({_format_time(t[i + 1])} after {_format_time(t[i])}{more})")

    notes: list[str] = []
    channels: dict[str, np.ndarray] = {}
    for name in frame.columns:
        if name == "t":
            continue
        series = frame[name]
        numeric = (pd.api.types.is_numeric_dtype(series.dtype)
                   or pd.api.types.is_bool_dtype(series.dtype))
        if not numeric and name not in KNOWN_CHANNELS:
            notes.append(f"column '{name}' is not numeric; ignored")
            continue
        values = numeric_column(frame, str(name), allow_nan=True)
        missing = np.flatnonzero(~np.isfinite(values))
        if missing.size:
            notes.append(f"channel '{name}': {missing.size} missing or non-finite values "
                         f"(first at row {missing[0] + 1}, t={t[missing[0]]:.6g} s)")
        channels[str(name)] = values

    if dt.size >= 2:
        median = float(np.median(dt))
        gaps = np.flatnonzero(dt > GAP_FACTOR * median)
        for i in gaps[:_MAX_GAP_NOTES]:
            notes.append(f"gap of {dt[i]:.3f} s at t={t[i]:.6g} s (row {i + 1})")
        if gaps.size > _MAX_GAP_NOTES:
            notes.append(f"… and {gaps.size - _MAX_GAP_NOTES} more gaps longer than "
                         f"{GAP_FACTOR:g} × the median step ({median:.3g} s)")
    return RigLog(path=source, t=t, channels=channels, notes=notes)


def read_log(path: str | os.PathLike, *, channels: Mapping[str, str] | str | os.PathLike |
             None = None, group: str | None = None) -> RigLog:
    """Read and validate a rig log (SPEC §3.3).

    Parameters
    ----------
    path : str or path-like
        CSV, Parquet, HDF5 or .mat file (see :func:`~rptcal.io.tables.read_table`).
    channels : dict, str, path-like or None
        Channel map (canonical → raw logger name) or its TOML file.
    group : str or None
        HDF5 / MATLAB v7.3 group holding the columns.

    Returns
    -------
    RigLog
        Time [s] and channels [SI], with notes on gaps and missing values.

    Raises
    ------
    InputError
        See :func:`~rptcal.io.tables.read_table` and :func:`log_from_frame`.
    """
    frame = read_table(path, channels=channels, group=group, required=("t",), booleans=())
    return log_from_frame(frame, str(path))
