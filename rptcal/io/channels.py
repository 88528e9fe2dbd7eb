"""Channel maps (``--channels map.toml``, SPEC §3.1): logger channel names → canonical names.

A channel map is a TOML file with one entry per canonical channel, at the top level or in a
``[channels]`` table::

    [channels]
    omega1 = "Enc1_Speed [rpm]"
    tau1 = "T40B_1"
    t = "Time [ms]"

The raw name may carry a unit in brackets. If the file's column has no unit, the map's unit is
applied (``"T40B_1 [kN·m]"`` maps a unit-less column and says it is in kN·m); if both give a unit
they must agree (two spellings of one unit, ``1/min`` and ``rpm``, agree). Columns the map does
not mention keep their own names.

Each canonical channel measures one quantity (:data:`CHANNEL_SI`: ``t`` a time, ``omega1`` an
angular speed, ``tau_set2`` a torque …); :func:`check_channel_unit` rejects a unit of another
quantity (``omega1 [N·m]``), using the SI unit the unit table gives for each unit.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from pathlib import Path

from rptcal.errors import ConfigError, InputError
from rptcal.io.config import Wording, read_toml
from rptcal.io.units import UNITS, is_known_unit, lookup_unit, normalize_unit, split_unit

__all__ = ["ChannelMap", "load_channel_map", "apply_channel_map", "CHANNEL_SI", "channel_si",
           "check_channel_unit"]

#: The SI unit of each canonical channel (SPEC §1, §3, docs/variables.md): a full-match name
#: pattern → the SI unit of the unit table (:data:`rptcal.io.units.UNITS`). The trailing digits
#: are the drivetrain index.
CHANNEL_SI: tuple[tuple[str, str], ...] = (
    (r"t", "s"),
    (r"omega\d*", "rad/s"),
    (r"domega\d*", "rad/s²"),
    (r"theta\d*", "rad"),
    (r"tau(?:_[A-Za-z]+)?\d*", "N·m"),  # tau1, tau_set1, tau_h1, tau_m2, tau_f …
    (r"Q", "m³/s"),
    (r"h(?:_[A-Za-z]+)?\d*|fallhead", "m"),
    (r"lambda\d*|zeta|Ch\d*|eta\d*", "1"),
    (r"alpha\d*", "N·m·s"),
    (r"beta\d*", "N·m"),
    (r"J\d*", "kg·m²"),
)
_CHANNEL_SI = tuple((re.compile(pattern), si) for pattern, si in CHANNEL_SI)


#: A channel map's own words for a missing file and a syntax error.
_WORDING = Wording(not_found="{name}: channel map not found",
                   syntax="{name}: invalid TOML: {position}{message}")


class ChannelMap(dict):
    """A channel map: canonical name → raw logger channel (``str`` → ``str``).

    A plain ``dict`` that also remembers the file it came from (``path``, or ``None`` when built in
    code), so error messages can name it.
    """

    def __init__(self, entries=(), path: str | None = None) -> None:
        super().__init__(entries)
        self.path = path


def load_channel_map(path: str | os.PathLike) -> ChannelMap:
    """Read a channel map file.

    Parameters
    ----------
    path : str or path-like
        The TOML file.

    Returns
    -------
    ChannelMap
        canonical name → raw channel name (possibly with ``[unit]``).

    Raises
    ------
    ConfigError
        The file is missing or unreadable, is not UTF-8 or not valid TOML (the message gives the
        line, :mod:`rptcal.io.config`), holds a value that is not a non-empty string, or maps two
        canonical names to the same raw channel.
    """
    source = Path(path)
    data = read_toml(source, "a channel map", _WORDING)[1]

    if "channels" in data and isinstance(data["channels"], dict):
        others = [k for k in data if k != "channels"]
        if others:
            raise ConfigError(f"{source}: unknown key '{others[0]}' beside the [channels] table")
        entries = data["channels"]
        where = "channels."
    else:
        entries = data
        where = ""

    cmap = ChannelMap(path=str(source))
    seen: dict[str, str] = {}  # raw base name → canonical
    for canonical, raw_name in entries.items():
        if not isinstance(raw_name, str):
            kind = "table" if isinstance(raw_name, dict) else type(raw_name).__name__
            raise ConfigError(f"{source}: key '{where}{canonical}': expected a string (the raw "
                              f"channel name), got a {kind}")
        if not raw_name.strip():
            raise ConfigError(f"{source}: key '{where}{canonical}': empty raw channel name")
        if "[" in canonical or not canonical.strip():
            raise ConfigError(f"{source}: key '{where}{canonical}': not a channel name")
        base, _ = split_unit(raw_name)
        if base in seen:
            raise ConfigError(f"{source}: '{seen[base]}' and '{canonical}' are both mapped to the "
                              f"raw channel '{base}'")
        seen[base] = canonical
        cmap[canonical] = raw_name.strip()
    return cmap


def _same_unit(a: str, b: str) -> bool:
    """Whether two spellings give the same unit (``1/min`` and ``rpm``; unknown: same text)."""
    if is_known_unit(a) and is_known_unit(b):
        return lookup_unit(a) == lookup_unit(b)
    return normalize_unit(a) == normalize_unit(b)


def apply_channel_map(columns: Iterable[str], cmap: dict[str, str] | None,
                      path: str | os.PathLike) -> dict[str, str]:
    """Match a channel map against a file's columns.

    Parameters
    ----------
    columns : iterable of str
        The column names as they are in the file.
    cmap : dict or None
        canonical name → raw channel name (possibly with ``[unit]``); ``None`` maps nothing.
    path : str or path-like
        The data file (for error messages).

    Returns
    -------
    dict
        raw column name → new column name, for the mapped columns only. The new name is the
        canonical name, with ``" [unit]"`` appended when the unit comes from the map or the file
        (so :func:`~rptcal.io.units.split_unit` recovers it).

    Raises
    ------
    InputError
        A mapped raw channel is not in the file, matches several columns, or its unit in the map
        disagrees with the unit in the file.
    """
    columns = [str(c) for c in columns]
    if not cmap:
        return {}
    map_path = getattr(cmap, "path", None)
    by_map = f" by {map_path}" if map_path else ""
    split = {c: split_unit(c) for c in columns}
    result: dict[str, str] = {}
    for canonical, raw_spec in cmap.items():
        raw_base, raw_unit = split_unit(raw_spec)
        if raw_spec in split:
            candidates = [raw_spec]
        else:
            candidates = [c for c, (base, _) in split.items() if base == raw_base]
            if len(candidates) > 1 and raw_unit is not None:
                candidates = [c for c in candidates
                              if split[c][1] is not None and _same_unit(split[c][1], raw_unit)]
        if not candidates:
            shown = ", ".join(f"'{c}'" for c in columns[:20]) + (", …" if len(columns) > 20 else "")
            raise InputError(f"{path}: no channel '{raw_spec}' (mapped to '{canonical}'{by_map}); "
                             f"columns: {shown}")
        if len(candidates) > 1:
            names = ", ".join(f"'{c}'" for c in candidates)
            raise InputError(f"{path}: channel '{raw_spec}' (mapped to '{canonical}'{by_map}) "
                             f"matches several columns: {names}")
        column = candidates[0]
        file_unit = split[column][1]
        if raw_unit is not None and file_unit is not None and not _same_unit(raw_unit, file_unit):
            raise InputError(f"{path}: column '{column}': unit [{file_unit}] disagrees with "
                             f"[{raw_unit}] in the channel map{by_map} for '{canonical}'")
        unit = file_unit if file_unit is not None else raw_unit
        if column in result:
            raise InputError(f"{path}: column '{column}' is mapped twice{by_map}")
        result[column] = f"{canonical} [{unit}]" if unit is not None else canonical
    return result


def channel_si(name: str) -> str | None:
    """The SI unit of a canonical channel (:data:`CHANNEL_SI`), ``None`` for other names.

    Parameters
    ----------
    name : str
        A canonical column name without unit, e.g. ``"omega1"``.

    Returns
    -------
    str or None
        The SI unit, e.g. ``"rad/s"``.
    """
    for pattern, si in _CHANNEL_SI:
        if pattern.fullmatch(name):
            return si
    return None


def _a(quantity: str) -> str:
    """``quantity`` with its indefinite article (none for "dimensionless")."""
    if quantity == "dimensionless":
        return quantity
    return ("an " if quantity[:1] in "aeiou" else "a ") + quantity


def _expected(si: str) -> str:
    """``an angular speed (rad/s, rpm, …)``: the quantity of ``si`` and a few of its units."""
    examples = [u.symbol for u in UNITS.values() if u.si == si]
    shown = ", ".join(examples[:2]) + (", …" if len(examples) > 2 else "")
    quantity = UNITS[si].quantity if si in UNITS else si
    return f"{_a(quantity)} ({shown})" if quantity != "dimensionless" else \
        f"a dimensionless value ({shown})"


def check_channel_unit(name: str, unit: str | None, *, where: str = "") -> None:
    """Check that a unit measures the quantity of a canonical channel.

    Parameters
    ----------
    name : str
        The canonical column name, e.g. ``"omega1"``; names without a quantity in
        :data:`CHANNEL_SI` accept any known unit.
    unit : str or None
        The unit the column is given in (``None``: SI, nothing to check).
    where : str
        Context for the error message (file and column).

    Raises
    ------
    InputError
        The unit is unknown, or of another quantity:
        ``f.csv: column 'omega1 [N·m]': unit 'N·m' is a torque, expected an angular speed
        (rad/s, rpm, …)``.
    """
    if unit is None:
        return
    found = lookup_unit(unit, where=where)
    si = channel_si(name)
    if si is None or found.si == si:
        return
    prefix = f"{where}: " if where else ""
    raise InputError(f"{prefix}unit '{unit}' is {_a(found.quantity)}, expected {_expected(si)}")
