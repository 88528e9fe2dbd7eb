"""ASAM MDF logs (SPEC §7.2): ``.mf4`` / ``.mdf`` → equal-length columns on one time base.

A measurement data file holds data groups, each with its own time master channel and its own
sample rate. :func:`read_mdf_columns` reads every numeric channel with :mod:`asammdf` (its
conversion applied, so the values are physical), takes the unit from the channel's metadata
(the conversion's unit, else the channel's) and resamples all channels onto one time base:

* by default the time stamps of the fastest data group (the smallest median step), which are
  kept exactly, so that the channels of that group are not touched at all;
* with ``rate`` [Hz] a uniform raster ``t0 + k/rate`` over the span of all groups.

A channel of another group is interpolated linearly (integers and booleans: the last sample
held) and is NaN outside its own time span, never extrapolated. Invalid samples (MDF
invalidation bits) are NaN. The result is named as any table's columns: ``"t"`` for the time
base, ``"name [unit]"`` for a channel with a unit, so channel maps and units apply as for the
other formats (:func:`rptcal.io.tables.read_table`).

Skipped, and listed as such: text channels, arrays and structures (bus frames), and the channels
of a data group without a time master (an angle or distance master, or none). A name that occurs
in several data groups is ambiguous; each occurrence is then named ``"name (group G)"``, which a
channel map can select.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rptcal.errors import InputError
from rptcal.io.suffixes import MDF_SUFFIXES

__all__ = ["MDF_SUFFIXES", "MdfColumns", "read_mdf_columns"]


#: asammdf logs through ``logging``; a library must not have Python's last-resort handler print
#: its warnings on stderr (the command line prints one ``error: …`` line, nothing else).
logging.getLogger("asammdf").addHandler(logging.NullHandler())

_SYNC_TIME = 1  # MDF4 channel sync type of a time master
_MASTER_TYPES = (2, 3)  # MDF4 channel types: master, virtual master


@dataclass
class MdfColumns:
    """The channels of an MDF file on one time base (from :func:`read_mdf_columns`).

    Parameters
    ----------
    columns : dict of str to numpy.ndarray
        ``time_name`` first (the time base [s]), then every numeric channel as
        ``"name [unit]"`` (or ``"name"`` without a unit), all of one length.
    time_name : str
        The name of the time column: the fastest group's master channel (``"time"`` in most
        files) with ``" [s]"``.
    skipped : list of str
        Channels that are not columns, with the reason.
    """

    columns: dict[str, np.ndarray]
    time_name: str
    skipped: list[str]


@dataclass
class _Group:
    """The numeric channels of one data group and its master time stamps."""

    index: int
    master: str
    t: np.ndarray
    signals: list[tuple[str, str, np.ndarray]]  # (name, unit, samples)

    @property
    def step(self) -> float:
        """Median sample interval [s] (inf for fewer than two samples)."""
        return float(np.median(np.diff(self.t))) if self.t.size > 1 else float("inf")


def _open(source: Path):
    try:
        from asammdf import MDF
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise InputError(f"{source}: reading MDF files needs asammdf (pip install asammdf)") \
            from exc
    try:
        return MDF(str(source))
    except Exception as exc:  # asammdf raises MdfException, struct.error, ValueError …
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"{source}: cannot read as ASAM MDF (truncated or corrupt?): "
                         f"{text[:200]}") from exc


def _time_master(mdf, index: int):
    """The time master channel of data group ``index``, or ``None``."""
    position = mdf.masters_db.get(index)
    if position is None:
        return None
    channel = mdf.groups[index].channels[position]
    sync = getattr(channel, "sync_type", _SYNC_TIME)  # MDF 3: the master is time
    return channel if sync == _SYNC_TIME else None


def _unit(mdf, index: int, position: int, signal) -> str:
    """The channel's unit: its conversion's unit, else its own (asammdf's rule), else the
    signal's."""
    try:
        unit = mdf.get_channel_unit(group=index, index=position)
    except Exception:  # an odd block: the signal's unit is the next best
        unit = ""
    return str(unit or getattr(signal, "unit", "") or "").strip()


def _samples(signal) -> np.ndarray | str:
    """Numeric samples with invalid ones NaN, or the reason they are skipped."""
    values = np.asarray(signal.samples)
    if values.dtype.names:
        return "structure"
    if values.ndim != 1:
        return "array"
    if values.dtype.kind not in "biuf":
        return "text" if values.dtype.kind in "SUO" else f"dtype {values.dtype}"
    invalid = getattr(signal, "invalidation_bits", None)
    if invalid is not None:
        mask = np.asarray(invalid, dtype=bool).reshape(-1)
        if mask.size == values.size and mask.any():
            values = values.astype(np.float64) if values.dtype.kind != "f" else values.copy()
            values[mask] = np.nan
    return values


def _read_groups(source: Path, mdf, skipped: list[str]) -> list[_Group]:
    groups: list[_Group] = []
    no_master: list[int] = []
    for index, group in enumerate(mdf.groups):
        master_position = mdf.masters_db.get(index)
        wanted = [(position, channel) for position, channel in enumerate(group.channels)
                  if position != master_position
                  and getattr(channel, "channel_type", 0) not in _MASTER_TYPES]
        if not wanted:
            continue
        master = _time_master(mdf, index)
        if master is None:
            no_master.append(index)
            skipped.extend(f"{c.name} (data group {index} has no time master)" for _, c in wanted)
            continue
        try:
            signals = mdf.select([(None, index, position) for position, _ in wanted],
                                 ignore_value2text_conversions=True)
        except Exception as exc:
            raise InputError(f"{source}: data group {index}: cannot read the channels "
                             f"({type(exc).__name__}: {exc})") from exc
        numeric = []
        for (position, _), signal in zip(wanted, signals, strict=True):
            values = _samples(signal)
            if isinstance(values, str):
                skipped.append(f"{signal.name} ({values})")
                continue
            numeric.append((str(signal.name), _unit(mdf, index, position, signal), values))
        t = np.asarray(signals[0].timestamps, dtype=np.float64) if signals else np.empty(0)
        if numeric and t.size == 0:
            skipped.extend(f"{name} (no samples)" for name, _, _ in numeric)
        elif numeric:
            groups.append(_Group(index, str(master.name), t, numeric))
    if not groups:
        if no_master:
            listed = ", ".join(str(i) for i in no_master)
            raise InputError(f"{source}: no time channel: no data group has a time master "
                             f"(groups without one: {listed})")
        left = f" (left out: {', '.join(skipped[:10])})" if skipped else ""
        raise InputError(f"{source}: no numeric channel with samples{left}")
    return groups


def _check_increasing(source: Path, group: _Group) -> None:
    bad = np.flatnonzero(np.diff(group.t) <= 0.0)
    if bad.size:
        i = int(bad[0])
        names = ", ".join(f"'{name}'" for name, _, _ in group.signals[:3])
        raise InputError(f"{source}: data group {group.index} (channels {names}): time not "
                         f"increasing at sample {i + 2} ({group.t[i + 1]!r} after "
                         f"{group.t[i]!r}); cannot resample")


def _time_base(source: Path, groups: list[_Group], rate: float | None) -> tuple[np.ndarray, int]:
    """The time base and the index of the group whose stamps it is (-1 for a raster)."""
    fastest = min(range(len(groups)), key=lambda i: (groups[i].step, -groups[i].t.size, i))
    if rate is None:
        return groups[fastest].t, fastest
    start = min(float(g.t[0]) for g in groups if g.t.size)
    end = max(float(g.t[-1]) for g in groups if g.t.size)
    n = int(np.floor((end - start) * rate * (1.0 + 1e-12))) + 1
    if n > 1_000_000_000:
        raise InputError(f"{source}: rate {rate:g} Hz over {end - start:g} s gives {n} samples")
    return start + np.arange(n) / rate, -1


def _resample(t: np.ndarray, stamps: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` at ``stamps`` onto ``t``: linear for floats, last sample held otherwise."""
    if stamps.size == 0:
        return np.full(t.size, np.nan)
    if values.dtype.kind == "f":
        return np.interp(t, stamps, values.astype(np.float64, copy=False),
                         left=np.nan, right=np.nan)
    index = np.searchsorted(stamps, t, side="right") - 1
    inside = (index >= 0) & (t <= stamps[-1])
    out = np.full(t.size, np.nan)
    out[inside] = values[index[inside]]
    return out


def _column_name(name: str, unit: str) -> str:
    if unit:
        return f"{name} [{unit}]"
    return f"{name} []" if name.endswith("]") else name  # "x[0]" is a name, not a unit


def read_mdf_columns(path: str | Path, *, rate: float | None = None,
                     skip: Callable[[str, str], str | None] | None = None) -> MdfColumns:
    """Read the numeric channels of an MDF file onto one time base.

    Parameters
    ----------
    path : str or path-like
        The ``.mf4`` / ``.mdf`` file (MDF 3 or 4).
    rate : float or None
        Sample rate of a uniform time base [Hz]; ``None``: the fastest data group's time stamps.
    skip : callable or None
        ``skip(name, unit)`` gives the reason to leave a channel out, or ``None`` to keep it;
        the time base is chosen among the channels kept.

    Returns
    -------
    MdfColumns
        The time base [s] and the channels, each in its own unit (named ``"name [unit]"``).

    Raises
    ------
    InputError
        The file is not MDF or is corrupt; no data group has a time master; no numeric channel;
        the time stamps of a data group to be resampled do not increase; ``rate`` is not a
        positive number.
    """
    source = Path(path)
    if rate is not None and not (np.isfinite(rate) and rate > 0.0):
        raise InputError(f"{source}: rate must be a positive number of Hz, got {rate!r}")
    skipped: list[str] = []
    mdf = _open(source)
    try:
        groups = _read_groups(source, mdf, skipped)
    finally:
        mdf.close()
    groups = _label(groups, skip, skipped)
    if not groups:
        raise InputError(f"{source}: no channel to read (left out: {', '.join(skipped[:10])})")
    t, base = _time_base(source, groups, rate)
    time_name = f"{groups[base if base >= 0 else 0].master} [s]"
    columns: dict[str, np.ndarray] = {time_name: t}
    for i, group in enumerate(groups):
        if i != base:
            _check_increasing(source, group)
        for column, _, values in group.signals:
            if column in columns:
                raise InputError(f"{source}: channel '{column}' occurs twice in data group "
                                 f"{group.index}")
            columns[column] = values if i == base else _resample(t, group.t, values)
    return MdfColumns(columns=columns, time_name=time_name, skipped=skipped)


def _label(groups: list[_Group], skip: Callable[[str, str], str | None] | None,
           skipped: list[str]) -> list[_Group]:
    """The groups with their signals named as columns, without those ``skip`` leaves out.

    A name in several data groups becomes ``"name (group G)"`` in each.
    """
    counts: dict[str, int] = {}
    for group in groups:
        for name, _, _ in group.signals:
            counts[name] = counts.get(name, 0) + 1
    kept = []
    for group in groups:
        signals = []
        for name, unit, values in group.signals:
            label = name if counts[name] == 1 else f"{name} (group {group.index})"
            reason = skip(label, unit) if skip is not None else None
            if reason is not None:
                skipped.append(f"{label} ({reason})")
                continue
            signals.append((_column_name(label, unit), unit, values))
        if signals:
            kept.append(_Group(group.index, group.master, group.t, signals))
    return kept
