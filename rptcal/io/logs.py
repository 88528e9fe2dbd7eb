"""Rig logs (SPEC §3.3): a time series per test → :class:`RigLog`, validated.

A log has a time column ``t`` (strictly increasing, never missing) and any of the channels
``omega1``, ``omega2`` [rad/s], ``tau1``, ``tau2``, ``tau_set1``, ``tau_set2`` [N·m]; other numeric
columns are kept too. Missing values (NaN) in the channels are allowed, as real logs have
dropouts, and are reported in :attr:`RigLog.notes`, as are gaps in the sample times.

An hour at 1 kHz is millions of rows, so :func:`read_log` takes the lean path of
:func:`~rptcal.io.tables.read_numeric_columns` (Parquet / HDF5 / MATLAB with numeric columns
only: float64 arrays straight from the file, no DataFrame) and falls back to
:func:`~rptcal.io.tables.read_table` and :func:`log_from_frame` for everything else; both give
the same log, the same notes and the same errors. An MDF log (``.mf4``, ``.mdf``) has its
channels resampled onto one time base first (:mod:`rptcal.io.mdf`; ``rate`` sets a uniform one),
and a ``t`` of dates and times becomes seconds from its first sample (noted). The checks are
vectorised, and the median step that defines a gap is bracketed by counting rather than computed
by sorting whenever the bracket decides every gap and its note.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from rptcal.errors import InputError
from rptcal.io.mdf import MDF_SUFFIXES
from rptcal.io.tables import all_finite, numeric_column, read_numeric_columns, read_table

__all__ = ["KNOWN_CHANNELS", "GAP_FACTOR", "RigLog", "read_log", "log_from_frame"]

#: The channels of SPEC §3.3 besides ``t``.
KNOWN_CHANNELS = ("omega1", "omega2", "tau1", "tau2", "tau_set1", "tau_set2")

#: A time step longer than this many median steps is reported as a gap.
GAP_FACTOR = 5.0

_MAX_GAP_NOTES = 10
_MAX_SKIPPED_NOTED = 10
_RUNNER_CHANNEL = re.compile(r"^(?:omega|tau)(\d+)$")
#: Speed and torque channels: ``omegaN``, ``tauN``, ``tau_setN`` and the like.
_PHYSICAL_CHANNEL = re.compile(r"^(?:omega|tau)")
#: Stored types that cannot hold a speed or a torque: a flag, or 3 significant digits.
_UNFIT_DTYPES = {"bool": "boolean (true/false)", "boolean": "boolean (true/false)",
                 "float16": "float16 (3 significant digits)"}


def _check_stored_types(source: str, stored: Mapping[str, str]) -> None:
    """Refuse a speed or torque channel stored as boolean or float16 (issue #14).

    Raises
    ------
    InputError
        Naming the file, the channel and its stored type.
    """
    for name, dtype in stored.items():
        what = _UNFIT_DTYPES.get(str(dtype))
        if what is not None and _PHYSICAL_CHANNEL.match(name):
            kind = "speed" if name.startswith("omega") else "torque"
            raise InputError(f"{source}: channel '{name}' is stored as {what}; a {kind} "
                             "channel needs float32, float64 or integer values")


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
        Every other numeric column, float64 (float32 where stored so and read with
        ``keep_float32``), same length as ``t``, NaN where missing [SI].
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


def _time_not_increasing(source: str, t: np.ndarray) -> InputError:
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    i = int(bad[0])
    more = f"; {bad.size} such rows" if bad.size > 1 else ""
    return InputError(f"{source}: column 't', row {i + 2}: time not increasing "
                      f"({_format_time(t[i + 1])} after {_format_time(t[i])}{more})")


def _median(sorted_values: np.ndarray) -> float:
    """The median of sorted values, as :func:`numpy.median` computes it."""
    n = sorted_values.size
    if n % 2:
        return float(sorted_values[n // 2])
    return float((sorted_values[n // 2 - 1] + sorted_values[n // 2]) / 2.0)


#: Steps examined at a time by :func:`_check_time` (their temporaries stay in the cache).
_STEP_CHUNK = 1 << 16
#: Half-widths of the brackets tried around the estimated median step, relative [-].
_BRACKETS = (1e-6, 1e-2)


def _bracket_holds(t: np.ndarray, bracket: tuple[float, float], half: int) -> bool:
    """Whether at most ``half`` steps of ``t`` lie below the bracket and at most ``half`` above."""
    lo, hi = bracket
    below = above = 0
    n = t.size - 1
    buf = np.empty(min(_STEP_CHUNK, n))
    for a in range(0, n, _STEP_CHUNK):
        b = min(a + _STEP_CHUNK, n)
        d = np.subtract(t[a + 1:b + 1], t[a:b], out=buf[: b - a])
        below += int(np.count_nonzero(d < lo))
        above += int(np.count_nonzero(d > hi))
    return below <= half and above <= half


def _check_time(source: str, t: np.ndarray, finite: bool | None = None) -> list[str]:
    """Check the time column and find its gaps; return the gap notes.

    Raises on a missing (NaN) or non-finite time, or one that does not increase. A gap is a step
    longer than ``GAP_FACTOR`` median steps (the median of :func:`numpy.median`). The steps are
    taken in chunks, never as one array, in one pass that also counts them against brackets
    around the median of a subsample: when no more than ``(n - 1) // 2`` steps lie below a
    bracket and above it, the two middle order statistics, and so the median, lie in it. The
    bracket then decides every gap and the median printed in the note (3 digits); only when it
    does not (or no bracket holds) are the steps sorted for the exact median.
    """
    if not (finite if finite is not None else all_finite(t)):
        bad = np.flatnonzero(np.isnan(t))
        if bad.size:
            raise InputError(f"{source}: column 't', row {bad[0] + 1}: time missing (NaN)")
        bad = np.flatnonzero(~np.isfinite(t))
        raise InputError(f"{source}: column 't', row {bad[0] + 1}: time not finite ({t[bad[0]]})")
    n = t.size - 1  # steps
    if n < 1:
        return []
    every = max(1, n // 4096)
    guess = float(np.median(t[1::every] - t[:-1:every]))  # about 4096 evenly spread steps
    brackets = [(guess - rel * abs(guess), guess + rel * abs(guess)) for rel in _BRACKETS]
    cut = GAP_FACTOR * brackets[-1][0]  # candidates: a superset of the gaps if a bracket holds
    low = np.inf
    found, found_steps = [], []
    below = above = 0  # against the first bracket; the others are counted only if it fails
    buf = np.empty(min(_STEP_CHUNK, n))
    for a in range(0, n, _STEP_CHUNK):
        b = min(a + _STEP_CHUNK, n)
        d = np.subtract(t[a + 1:b + 1], t[a:b], out=buf[: b - a])
        low = min(low, float(d.min()))
        below += int(np.count_nonzero(d < brackets[0][0]))
        above += int(np.count_nonzero(d > brackets[0][1]))
        big = np.flatnonzero(d > cut)
        if big.size:
            found.append(big + a)
            found_steps.append(d[big])
    if not low > 0.0:
        raise _time_not_increasing(source, t)
    if n < 2:
        return []
    half = (n - 1) // 2
    held = [0] if below <= half and above <= half else \
        [j for j in range(1, len(brackets)) if _bracket_holds(t, brackets[j], half)]
    if held and not found:  # the median lies in a bracket, and no step is 5 × beyond it
        return []
    if held:
        lo, hi = brackets[held[0]]
        candidates = np.concatenate(found) if found else np.empty(0, dtype=np.int64)
        steps = np.concatenate(found_steps) if found_steps else np.empty(0)
    else:  # no bracket: the extremes bound the median, candidates beyond GAP_FACTOR × min
        dt = np.diff(t)
        lo, hi = low, float(dt.max())
        candidates = np.flatnonzero(dt > GAP_FACTOR * lo)
        steps = dt[candidates]
        del dt
    keep = steps > GAP_FACTOR * lo  # all gaps, as GAP_FACTOR·lo <= GAP_FACTOR·median
    candidates, steps = candidates[keep], steps[keep]
    if candidates.size == 0:
        return []
    median_text = f"{lo:.3g}" if f"{lo:.3g}" == f"{hi:.3g}" else None
    if not (steps > GAP_FACTOR * hi).all() or (candidates.size > _MAX_GAP_NOTES
                                              and median_text is None):
        dt = np.diff(t)
        dt.sort()
        median = _median(dt)
        del dt
        keep = steps > GAP_FACTOR * median
        candidates, steps = candidates[keep], steps[keep]
        median_text = f"{median:.3g}"
    notes = [f"gap of {step:.3f} s at t={t[i]:.6g} s (row {i + 1})"
             for i, step in zip(candidates[:_MAX_GAP_NOTES].tolist(),
                                steps[:_MAX_GAP_NOTES].tolist(), strict=True)]
    if candidates.size > _MAX_GAP_NOTES:
        notes.append(f"… and {candidates.size - _MAX_GAP_NOTES} more gaps longer than "
                     f"{GAP_FACTOR:g} × the median step ({median_text} s)")
    return notes


def _missing_note(name: str, values: np.ndarray, t: np.ndarray, finite: bool | None = None
                  ) -> str | None:
    if finite if finite is not None else all_finite(values):
        return None
    missing = np.flatnonzero(~np.isfinite(values))
    return (f"channel '{name}': {missing.size} missing or non-finite values "
            f"(first at row {missing[0] + 1}, t={t[missing[0]]:.6g} s)")


def _read_notes(source: str, time_origin: str | None, skipped: list[str]) -> list[str]:
    """Notes on how the file was read: a datetime ``t``, the channels of an MDF file left out."""
    notes = []
    if time_origin is not None:
        notes.append(f"column 't': dates and times converted to seconds from the first sample "
                     f"({time_origin})")
    if skipped and source.lower().endswith(MDF_SUFFIXES):
        more = f", … {len(skipped) - _MAX_SKIPPED_NOTED} more" \
            if len(skipped) > _MAX_SKIPPED_NOTED else ""
        notes.append(f"channels not read: {', '.join(skipped[:_MAX_SKIPPED_NOTED])}{more}")
    return notes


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
        known channel (SPEC §3.3) holds text; a speed or torque channel (``omega…``, ``tau…``)
        is stored as boolean or float16.
    """
    source = path if path is not None else str(frame.attrs.get("path", "<log>"))
    if frame.attrs.get("path") is None:
        frame = frame.copy()
        frame.attrs["path"] = source
    if "t" not in frame.columns:
        found = ", ".join(str(c) for c in frame.columns)
        raise InputError(f"{source}: missing column 't' (columns: {found})")
    _check_stored_types(source, frame.attrs.get("stored")
                        or {str(c): str(frame[c].dtype) for c in frame.columns})
    t = numeric_column(frame, "t", allow_nan=True)
    gap_notes = _check_time(source, t)

    notes = _read_notes(source, frame.attrs.get("time_origin"), frame.attrs.get("skipped") or [])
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
        if (note := _missing_note(str(name), values, t)) is not None:
            notes.append(note)
        channels[str(name)] = values
    return RigLog(path=source, t=t, channels=channels, notes=notes + gap_notes)


def read_log(path: str | os.PathLike, *, channels: Mapping[str, str] | str | os.PathLike |
             None = None, group: str | None = None, keep_float32: bool = False,
             rate: float | None = None) -> RigLog:
    """Read and validate a rig log (SPEC §3.3, §7.2).

    Parameters
    ----------
    path : str or path-like
        CSV, Parquet, HDF5, .mat or MDF (.mf4, .mdf) file (see
        :func:`~rptcal.io.tables.read_table`).
    channels : dict, str, path-like or None
        Channel map (canonical → raw logger name) or its TOML file.
    group : str or None
        HDF5 / MATLAB v7.3 group holding the columns.
    keep_float32 : bool
        Keep channels stored as float32 in SI (Parquet, HDF5, MATLAB) as float32 instead of
        float64: half the memory and read time of a long log, for consumers that accept
        float32 (:func:`rptcal.friction.friction_plateaus` does). ``t`` is float64 always.
    rate : float or None
        MDF only: resample the channels onto a uniform time base of this rate [Hz] instead of
        the fastest channel's time stamps.

    Returns
    -------
    RigLog
        Time [s] and channels [SI], with notes on gaps and missing values.

    Raises
    ------
    InputError
        See :func:`~rptcal.io.tables.read_table` and :func:`log_from_frame`.
    """
    lean = read_numeric_columns(path, channels=channels, group=group, required=("t",),
                                booleans=(), keep_float32=keep_float32, rate=rate)
    if lean is None:  # text columns, a pandas index, CSV, or something to report
        frame = read_table(path, channels=channels, group=group, required=("t",), booleans=(),
                           rate=rate)
        return log_from_frame(frame, str(path))
    source = str(path)
    _check_stored_types(source, lean.stored)
    channels_ = dict(lean.columns)
    t = channels_.pop("t")
    if t.dtype != np.float64:  # a float32 time column: float64 always (steps, gaps)
        t = t.astype(np.float64)
        t.flags.writeable = False
    gap_notes = _check_time(source, t, lean.finite.get("t"))
    notes = _read_notes(source, None, lean.skipped)
    notes += [note for name, values in channels_.items()
              if (note := _missing_note(name, values, t, lean.finite.get(name))) is not None]
    del lean
    return RigLog(path=source, t=t, channels=channels_, notes=notes + gap_notes)
