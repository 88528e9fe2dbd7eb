"""Reading and writing the rig file (SPEC §2; the format is described in :mod:`rptcal.rig`).

:func:`rig_from_dict` turns the parsed file (or a nested mapping read back from HDF5
attributes) into a :class:`~rptcal.rig.Rig`: the three tables, their unknown keys (the closest
known key suggested, also from another table: ``[conduit] rho`` → ``machine.rho``), the defaults
of the keys not given, and the two spellings of the conduit's segments. The values themselves are
checked by the dataclasses (:mod:`rptcal.rig`), keys and types by :mod:`rptcal.io.config`.
:func:`rig_toml` writes a rig as rig-file text.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import Any

import numpy as np

from rptcal.errors import ConfigError
from rptcal.io.config import bounded, reject_unknown, show, table, toml_key, toml_value
from rptcal.rig import (
    _DIAMETER,
    _LENGTH,
    _TABLE1_SEGMENT,
    Conduit,
    ConduitSegment,
    Limits,
    Machine,
    Rig,
    _is_array,
    _validate_conduit,
    _validate_limits,
    _validate_machine,
    _validate_segment,
)

__all__ = ["rig_from_dict", "rig_toml"]

# --------------------------------------------------------------------------------------------------
# reading: unknown keys, sections, segments
# --------------------------------------------------------------------------------------------------

_MACHINE_KEYS = tuple(f.name for f in fields(Machine))
_CONDUIT_KEYS = (
    "length",
    "diameter",
    "segment",
    "roughness",
    "friction_factor",
    "water_inertia",
    "minor_losses",
)
_LIMITS_KEYS = tuple(f.name for f in fields(Limits))
_SEGMENT_KEYS = ("length", "diameter")
_SECTIONS: dict[str, tuple[str, ...]] = {
    "machine": _MACHINE_KEYS,
    "conduit": _CONDUIT_KEYS,
    "limits": _LIMITS_KEYS,
}


def _reject_unknown(where: str, table_name: str, keys: Any, allowed: tuple[str, ...]) -> None:
    """Raise on the first key not in ``allowed``; at the top and in the three tables a key of
    another table is suggested there."""
    siblings = _SECTIONS if table_name in ("", *_SECTIONS) else None
    reject_unknown(where, table_name, keys, allowed, siblings=siblings)


def _segments_from_tables(where: str, raw: Any) -> tuple[ConduitSegment, ...]:
    if isinstance(raw, Mapping) or not _is_array(raw):
        raise ConfigError(
            f"{where}: 'conduit.segment' must be an array of tables written [[conduit.segment]], "
            f"got {show(raw) if not isinstance(raw, Mapping) else 'a single table'}"
        )
    if len(raw) == 0:
        raise ConfigError(f"{where}: 'conduit.segment' must hold at least one segment")
    segments = []
    for i, item in enumerate(raw, start=1):
        key = f"conduit.segment[{i}]"
        entry = table(where, key, item)
        _reject_unknown(where, key, entry.keys(), _SEGMENT_KEYS)
        missing = [k for k in _SEGMENT_KEYS if k not in entry]
        if missing:
            raise ConfigError(
                f"{where}: '{key}' is missing '{missing[0]}' (give length and diameter)"
            )
        length, diameter = _validate_segment(where, key, entry["length"], entry["diameter"])
        segments.append(ConduitSegment(length, diameter))
    return tuple(segments)


def _as_list(value: Any) -> list | None:
    """A list/tuple/1-D array as a list of its items; ``None`` for anything else."""
    if isinstance(value, np.ndarray):
        return value.tolist() if value.ndim == 1 else None
    return list(value) if _is_array(value) else None


def _segments_from_length_diameter(where: str, length: Any, diameter: Any) -> tuple:
    if not _is_array(length) and not _is_array(diameter):
        length, diameter = _validate_segment(where, "conduit", length, diameter)
        return (ConduitSegment(length, diameter),)
    lengths = _as_list(length)
    diameters = _as_list(diameter)
    if lengths is None or diameters is None or len(lengths) != len(diameters) or not lengths:
        raise ConfigError(
            f"{where}: 'conduit.length' and 'conduit.diameter' must both be numbers (one segment) "
            f"or both non-empty arrays of the same length (one entry per segment), got "
            f"{show(length)} and {show(diameter)}"
        )
    segments = []
    for i, (li, di) in enumerate(zip(lengths, diameters, strict=True), start=1):
        li = bounded(where, f"conduit.length[{i}]", li, _LENGTH)
        di = bounded(where, f"conduit.diameter[{i}]", di, _DIAMETER)
        segments.append(ConduitSegment(li, di))
    return tuple(segments)


def _machine_from(where: str, raw: Mapping) -> Machine:
    _reject_unknown(where, "machine", raw.keys(), _MACHINE_KEYS)
    values = {f.name: raw.get(f.name, f.default) for f in fields(Machine)}
    return Machine(**_validate_machine(where, values))


def _conduit_from(where: str, raw: Mapping) -> Conduit:
    _reject_unknown(where, "conduit", raw.keys(), _CONDUIT_KEYS)
    has_tables = "segment" in raw
    has_scalars = "length" in raw or "diameter" in raw
    if has_tables and has_scalars:
        raise ConfigError(
            f"{where}: give either 'conduit.length' and 'conduit.diameter' (one segment) or "
            f"[[conduit.segment]] tables, not both"
        )
    if has_tables:
        segments = _segments_from_tables(where, raw["segment"])
    elif has_scalars:
        segments = _segments_from_length_diameter(
            where,
            raw.get("length", _TABLE1_SEGMENT.length),
            raw.get("diameter", _TABLE1_SEGMENT.diameter),
        )
    else:
        segments = (_TABLE1_SEGMENT,)
    defaults = Conduit()
    values = {
        "segments": segments,
        "roughness": raw.get("roughness", defaults.roughness),
        "friction_factor": raw.get("friction_factor", defaults.friction_factor),
        "water_inertia": raw.get("water_inertia", defaults.water_inertia),
        "minor_losses": raw.get("minor_losses", defaults.minor_losses),
    }
    return Conduit(**_validate_conduit(where, values))


def _limits_from(where: str, raw: Mapping) -> Limits:
    _reject_unknown(where, "limits", raw.keys(), _LIMITS_KEYS)
    values = {f.name: raw.get(f.name, f.default) for f in fields(Limits)}
    return Limits(**_validate_limits(where, values))



def rig_from_dict(d: Mapping[str, Any], source: str = "<dict>", cls: type[Rig] = Rig) -> Rig:
    """A rig from a nested mapping (the rules of :meth:`rptcal.rig.Rig.from_dict`).

    Parameters
    ----------
    d : mapping
        ``{"machine": {...}, "conduit": {...}, "limits": {...}}``.
    source : str
        Where ``d`` came from, the prefix of every error message.
    cls : type
        The class built (:class:`~rptcal.rig.Rig` or a subclass).

    Returns
    -------
    Rig

    Raises
    ------
    ConfigError
        One line naming ``source``, the key and what is wrong.
    """
    if not isinstance(d, Mapping):
        raise ConfigError(f"{source}: a rig must be a table of tables, got {show(d)}")
    _reject_unknown(source, "", d.keys(), tuple(_SECTIONS))
    machine = _machine_from(source, table(source, "machine", d.get("machine", {})))
    conduit = _conduit_from(source, table(source, "conduit", d.get("conduit", {})))
    limits = _limits_from(source, table(source, "limits", d.get("limits", {})))
    return cls(machine=machine, conduit=conduit, limits=limits)


# --------------------------------------------------------------------------------------------------
# writing TOML
# --------------------------------------------------------------------------------------------------


def _line(key: str, value: Any, comment: str) -> str:
    return f"{key + ' = ' + toml_value(value):<40} # {comment}"


def rig_toml(rig: Rig) -> str:
    """The rig as rig-file text, with the unit of every value in a comment.

    One segment is written as ``length`` and ``diameter`` in ``[conduit]``, several as
    ``[[conduit.segment]]`` tables. :meth:`rptcal.rig.Rig.from_toml` of the text gives back an
    equal rig.

    Parameters
    ----------
    rig : Rig
        The rig.

    Returns
    -------
    str
        TOML text.
    """
    m, c, lim = rig.machine, rig.conduit, rig.limits
    lines = [
        "# rptcal rig file (SPEC §2). SI units; the unit of each value is in its comment.",
        "",
        "[machine]",
        _line("runner_radius", m.runner_radius, "R, runner tip radius [m]"),
        _line("runner_area", m.runner_area, "A, runner flow area [m²] (default π·R²)"),
        _line("rho", m.rho, "ρ, water density [kg/m³]"),
        _line("g", m.g, "g, gravitational acceleration [m/s²]"),
        _line("nu", m.nu, "ν, kinematic viscosity [m²/s]"),
        "",
        "[conduit]",
    ]
    if len(c.segments) == 1:
        lines += [
            _line("length", c.segments[0].length, "L, conduit length [m]"),
            _line("diameter", c.segments[0].diameter, "D, conduit diameter [m]"),
        ]
    lines += [
        _line("roughness", c.roughness, "e, absolute wall roughness [m]"),
        _line("friction_factor", c.friction_factor, '"rough" (eq. 5) or "colebrook" (Re)'),
        _line("water_inertia", c.water_inertia, "rigid water column (Σ L/(g·A))·dQ/dt"),
        "",
        "[conduit.minor_losses]                  # k_i, minor loss coefficients [-] (eq. 6)",
    ]
    lines += [_line(toml_key(name), k, "[-]") for name, k in c.minor_losses.items()]
    if len(c.segments) > 1:
        for s in c.segments:
            lines += [
                "",
                "[[conduit.segment]]",
                _line("length", s.length, "segment length [m]"),
                _line("diameter", s.diameter, "segment diameter [m]"),
            ]
    lines += [
        "",
        "[limits]",
        _line("torque_max", lim.torque_max, "|τ̂*| clamp per drive [N·m]"),
        _line("torque_rate_max", lim.torque_rate_max, "|dτ̂*/dt| clamp [N·m/s]"),
        _line("omega_max", lim.omega_max, "trip speed [rad/s]"),
        "",
    ]
    return "\n".join(lines)
