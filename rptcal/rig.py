"""The rig file (SPEC §2): the machine, the conduit and the drive limits, with the paper's defaults.

A rig file is TOML with three tables, ``[machine]``, ``[conduit]`` and ``[limits]``. Every value is
in SI units; every key is optional (a missing key takes the default of the paper, Table 1) and an
unknown key is an error that suggests the closest known key, so a typo never passes silently::

    [machine]
    runner_radius = 0.138        # R [m]
    runner_area = 0.0598         # A [m²], default π·R²
    rho = 998.0                  # [kg/m³]
    g = 9.81                     # [m/s²]
    nu = 1.0e-6                  # kinematic viscosity [m²/s]

    [conduit]
    length = 16.05               # [m]  (or [[conduit.segment]] tables with length and diameter)
    diameter = 0.5               # [m]
    roughness = 0.05e-3          # absolute wall roughness [m]
    friction_factor = "rough"    # "rough" (eq. 5 as printed) or "colebrook" (with Re)
    water_inertia = true         # rigid water column (Σ L/(gA))·dQ/dt
    minor_losses = { entrance = 0.45, exit = 1.0 }   # name → k [-], eq. 6

    [limits]
    torque_max = 235.0           # |τ̂*| clamp per drive [N·m]
    torque_rate_max = 20000.0    # [N·m/s]
    omega_max = 165.0            # trip speed [rad/s]

``minor_losses`` is a free map of fitting name → loss coefficient k ≥ 0. When a file gives it, it
replaces the default map as a whole (so a fitting can be removed); when a file omits it, the six
coefficients of Table 1 apply.

The conduit is a chain of segments of constant diameter. A file gives either ``length`` and
``diameter`` in ``[conduit]`` (one segment; a missing one takes its default) or one
``[[conduit.segment]]`` table per segment, never both. For storage in HDF5 attributes,
:meth:`Rig.to_dict` can also write ``length`` and ``diameter`` as equal-length arrays (one entry per
segment), which :meth:`Rig.from_dict` and the file reader accept as well.

The dataclasses validate their values when constructed, whichever way (file, dict or code), so a
:class:`Rig` in hand is always physically sensible.
"""

from __future__ import annotations

import difflib
import math
import numbers
import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

from rptcal.errors import ConfigError

__all__ = [
    "FRICTION_FACTORS",
    "TABLE1_MINOR_LOSSES",
    "Machine",
    "ConduitSegment",
    "Conduit",
    "Limits",
    "Rig",
    "load_rig",
]

FrictionFactor = Literal["rough", "colebrook"]

#: The friction-factor models a conduit may use (SPEC §2).
FRICTION_FACTORS: tuple[str, ...] = ("rough", "colebrook")


class _FrozenDict(dict):
    """A read-only ``dict`` (hashable), so that a frozen dataclass holding a map stays immutable.

    It is a real ``dict`` subclass, so ``json.dumps``, h5py and ``isinstance(x, dict)`` accept it.
    """

    __slots__ = ()

    def _read_only(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("this map is read-only; build a new object instead")

    __setitem__ = __delitem__ = _read_only  # type: ignore[assignment]
    clear = pop = popitem = setdefault = update = _read_only  # type: ignore[assignment]
    __ior__ = _read_only  # type: ignore[assignment]

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(frozenset(self.items()))

    def __copy__(self) -> _FrozenDict:
        return self

    def __deepcopy__(self, memo: dict) -> _FrozenDict:
        return self


#: Minor loss coefficients k_i [-] of the paper's conduit (Table 1, eq. 6).
TABLE1_MINOR_LOSSES: Mapping[str, float] = _FrozenDict(
    {
        "entrance": 0.45,
        "exit": 1.0,
        "cfd_domain": 5.21,
        "bend_90": 0.2,
        "open_close_valve": 0.4,
        "flow_control_valve": 0.39,
    }
)

# --------------------------------------------------------------------------------------------------
# value checking (shared by the dataclass constructors and the file/dict reader)
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Range:
    """An allowed interval of a real value; ``None`` bounds are open-ended (but finite)."""

    unit: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = True
    hi_open: bool = False

    def contains(self, x: float) -> bool:
        if not math.isfinite(x):
            return False
        if self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo):
            return False
        if self.hi is not None and (x >= self.hi if self.hi_open else x > self.hi):
            return False
        return True

    def describe(self, name: str) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if self.lo is not None and self.hi is not None:
            lo_op = "<" if self.lo_open else "≤"
            hi_op = "<" if self.hi_open else "≤"
            return f"{self.lo:g} {lo_op} {name} {hi_op} {self.hi:g}{unit}"
        if self.lo is not None:
            op = ">" if self.lo_open else "≥"
            return f"{name} {op} {self.lo:g}{unit}, finite"
        if self.hi is not None:
            op = "<" if self.hi_open else "≤"
            return f"{name} {op} {self.hi:g}{unit}, finite"
        return f"{name} finite"


_RADIUS = _Range("m", 0.0, 10.0)
_RHO = _Range("kg/m³", 500.0, 2000.0, lo_open=False)
_G = _Range("m/s²", 9.7, 9.9, lo_open=False)
_NU = _Range("m²/s", 0.0, 1.0e-3, hi_open=True)
_LENGTH = _Range("m", 0.0, 1.0e5)
_DIAMETER = _Range("m", 0.0, 20.0)
_K_MINOR = _Range("", 0.0, lo_open=False)
_TORQUE = _Range("N·m", 0.0)
_TORQUE_RATE = _Range("N·m/s", 0.0)
_OMEGA = _Range("rad/s", 0.0)

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _key_part(name: str) -> str:
    """A TOML key component: bare when possible, else a quoted basic string."""
    return name if _BARE_KEY.fullmatch(name) else _toml_string(name)


def _join(*parts: str) -> str:
    return ".".join(p for p in parts if p)


def _show(value: Any) -> str:
    """A value as the user wrote it (TOML spelling for booleans), shortened if long."""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, np.integer):
        value = int(value)
    elif isinstance(value, np.floating):
        value = float(value)
    elif isinstance(value, np.ndarray):
        value = value.tolist()
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_bool(value: Any) -> bool:
    return isinstance(value, bool | np.bool_)


def _real(where: str, key: str, value: Any) -> float:
    """``value`` as a float; booleans and non-numbers are rejected."""
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{where}: '{key}' must be a number, got {_show(value)}")
    return float(value)


def _checked(where: str, key: str, value: Any, allowed: _Range, symbol: str | None = None) -> float:
    """``value`` as a float inside ``allowed``, else a ConfigError naming key, value and range.

    ``symbol`` is the name used in the range text (default: the last component of ``key``).
    """
    x = _real(where, key, value)
    if not allowed.contains(x):
        name = symbol or re.sub(r"\[\d+\]$", "", key.rsplit(".", 1)[-1])
        raise ConfigError(
            f"{where}: '{key}' = {_show(value)} is out of range (allowed: {allowed.describe(name)})"
        )
    return x


def _string(where: str, key: str, value: Any) -> str:
    if isinstance(value, bytes | np.bytes_):
        try:
            value = bytes(value).decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError(f"{where}: '{key}' is not valid UTF-8 text") from None
    if not isinstance(value, str):
        raise ConfigError(f"{where}: '{key}' must be a string, got {_show(value)}")
    return str(value)


def _choice(where: str, key: str, value: Any, choices: tuple[str, ...]) -> str:
    text = _string(where, key, value)
    if text not in choices:
        allowed = ", ".join(f"'{c}'" for c in choices)
        close = difflib.get_close_matches(text, choices, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ConfigError(f"{where}: '{key}' must be one of {allowed}, got {_show(value)}{hint}")
    return text


def _boolean(where: str, key: str, value: Any) -> bool:
    if not _is_bool(value):
        raise ConfigError(f"{where}: '{key}' must be true or false, got {_show(value)}")
    return bool(value)


def _table(where: str, key: str, value: Any) -> Mapping:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}: '{key}' must be a table, got {_show(value)}")
    return value


def _is_array(value: Any) -> bool:
    return isinstance(value, list | tuple | np.ndarray)


# --------------------------------------------------------------------------------------------------
# the dataclasses
# --------------------------------------------------------------------------------------------------


def _validate_machine(where: str, v: Mapping[str, Any]) -> dict[str, float]:
    radius = _checked(where, "machine.runner_radius", v["runner_radius"], _RADIUS)
    disc = math.pi * radius**2
    if v["runner_area"] is None:
        area = disc
    else:
        area = _real(where, "machine.runner_area", v["runner_area"])
        # An annular flow area cannot exceed the disc of the runner tip radius; the relative
        # tolerance only absorbs the rounding of π·R² computed in another order.
        if not (math.isfinite(area) and 0.0 < area <= disc * (1.0 + 1e-9)):
            raise ConfigError(
                f"{where}: 'machine.runner_area' = {_show(v['runner_area'])} is out of range "
                f"(allowed: 0 < runner_area ≤ π·runner_radius² = {disc:.6g} m²)"
            )
    return {
        "runner_radius": radius,
        "runner_area": area,
        "rho": _checked(where, "machine.rho", v["rho"], _RHO),
        "g": _checked(where, "machine.g", v["g"], _G),
        "nu": _checked(where, "machine.nu", v["nu"], _NU),
    }


@dataclass(frozen=True)
class Machine:
    """The pump-turbine as the RPT model sees it (SPEC §2 ``[machine]``).

    Parameters
    ----------
    runner_radius : float
        Runner tip radius R, used in the tip speed ratio λ = R·ω/(Q/A) (eq. 2) [m].
    runner_area : float or None
        Runner flow area A of eq. (1)–(2); ``None`` means π·R² (0.0598 m² for the paper's R).
        After construction it always holds a number. ``dataclasses.replace`` keeps it, so pass
        ``runner_area=None`` when changing the radius [m²].
    rho : float
        Water density ρ [kg/m³].
    g : float
        Gravitational acceleration g [m/s²].
    nu : float
        Kinematic viscosity ν, only used by the Reynolds-dependent friction factor [m²/s].

    Raises
    ------
    ConfigError
        If a value has the wrong type or lies outside its physically sensible range.
    """

    runner_radius: float = 0.138
    runner_area: float | None = None
    rho: float = 998.0
    g: float = 9.81
    nu: float = 1.0e-6

    def __post_init__(self) -> None:
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        for name, value in _validate_machine("Machine", values).items():
            object.__setattr__(self, name, value)


def _validate_segment(where: str, key: str, length: Any, diameter: Any) -> tuple[float, float]:
    return (
        _checked(where, f"{key}.length", length, _LENGTH),
        _checked(where, f"{key}.diameter", diameter, _DIAMETER),
    )


@dataclass(frozen=True)
class ConduitSegment:
    """A length of conduit of constant circular cross-section.

    Parameters
    ----------
    length : float
        Segment length along the conduit axis [m].
    diameter : float
        Inner diameter [m].
    """

    length: float
    diameter: float

    def __post_init__(self) -> None:
        length, diameter = _validate_segment(
            "ConduitSegment", "conduit.segment", self.length, self.diameter
        )
        object.__setattr__(self, "length", length)
        object.__setattr__(self, "diameter", diameter)

    @property
    def area(self) -> float:
        """Cross-section area π·D²/4 [m²]."""
        return math.pi * self.diameter**2 / 4.0


#: The paper's conduit as one segment (Table 1).
_TABLE1_SEGMENT = ConduitSegment(length=16.05, diameter=0.5)


def _validate_conduit(where: str, v: Mapping[str, Any]) -> dict[str, Any]:
    segments = v["segments"]
    if not _is_array(segments) or isinstance(segments, np.ndarray):
        raise ConfigError(
            f"{where}: 'conduit.segments' must be a tuple of ConduitSegment, got {_show(segments)}"
        )
    if len(segments) == 0:
        raise ConfigError(f"{where}: the conduit must have at least one segment")
    for i, segment in enumerate(segments, start=1):
        if not isinstance(segment, ConduitSegment):
            raise ConfigError(
                f"{where}: 'conduit.segment[{i}]' must be a ConduitSegment, got {_show(segment)}"
            )
    d_min = min(s.diameter for s in segments)
    roughness = _real(where, "conduit.roughness", v["roughness"])
    # e ≥ D/2 would fill the pipe with roughness; it also keeps eq. (5)'s log argument below 0.14.
    if not (math.isfinite(roughness) and 0.0 <= roughness < d_min / 2.0):
        raise ConfigError(
            f"{where}: 'conduit.roughness' = {_show(v['roughness'])} is out of range "
            f"(allowed: 0 ≤ roughness < {d_min / 2.0:g} m, half the smallest conduit diameter)"
        )
    losses_in = _table(where, "conduit.minor_losses", v["minor_losses"])
    losses: dict[str, float] = {}
    for name, k in losses_in.items():
        if not isinstance(name, str) or not name or not name.isprintable():
            raise ConfigError(
                f"{where}: minor loss names must be non-empty printable text, got {_show(name)}"
            )
        key = _join("conduit.minor_losses", _key_part(name))
        losses[name] = _checked(where, key, k, _K_MINOR, symbol="k")
    return {
        "segments": tuple(segments),
        "roughness": roughness,
        "friction_factor": _choice(
            where, "conduit.friction_factor", v["friction_factor"], FRICTION_FACTORS
        ),
        "water_inertia": _boolean(where, "conduit.water_inertia", v["water_inertia"]),
        "minor_losses": _FrozenDict(losses),
    }


@dataclass(frozen=True)
class Conduit:
    """The conduit between the reservoirs (SPEC §2 ``[conduit]``, Table 1, eq. 4–6).

    Parameters
    ----------
    segments : tuple of ConduitSegment
        The conduit as a chain of constant-diameter segments (a list is accepted and stored as a
        tuple). Default: one segment of 16.05 m × 0.5 m (Table 1).
    roughness : float
        Absolute wall roughness e of eq. (5), the same for every segment [m].
    friction_factor : {"rough", "colebrook"}
        ``"rough"``: eq. (5) as printed (fully rough Colebrook, independent of Re);
        ``"colebrook"``: the full Colebrook–White equation with the Reynolds number.
    water_inertia : bool
        ``True``: rigid water column, (Σ L_j/(g·A_j))·dQ/dt = H_drive − h_loss;
        ``False``: quasi-static, Q solves H_drive(Q) = h_loss(Q).
    minor_losses : mapping of str to float
        Minor loss coefficients k_i of eq. (6), fitting name → k; stored read-only [-].

    Raises
    ------
    ConfigError
        If a value has the wrong type or lies outside its physically sensible range.
    """

    segments: tuple[ConduitSegment, ...] = (_TABLE1_SEGMENT,)
    roughness: float = 0.05e-3
    friction_factor: FrictionFactor = "rough"
    water_inertia: bool = True
    minor_losses: Mapping[str, float] = field(default_factory=lambda: TABLE1_MINOR_LOSSES)

    def __post_init__(self) -> None:
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        for name, value in _validate_conduit("Conduit", values).items():
            object.__setattr__(self, name, value)

    @property
    def total_length(self) -> float:
        """Σ L_j, the total conduit length L of eq. (4) [m]."""
        return math.fsum(s.length for s in self.segments)

    @property
    def lengths(self) -> np.ndarray:
        """Segment lengths L_j, shape (n_segments,) [m]."""
        return np.array([s.length for s in self.segments], dtype=float)

    @property
    def diameters(self) -> np.ndarray:
        """Segment diameters D_j, shape (n_segments,) [m]."""
        return np.array([s.diameter for s in self.segments], dtype=float)

    @property
    def areas(self) -> np.ndarray:
        """Segment cross-section areas A_j = π·D_j²/4, shape (n_segments,) [m²]."""
        return np.array([s.area for s in self.segments], dtype=float)

    @property
    def k_minor_total(self) -> float:
        """Σ k_i, the sum of the minor loss coefficients of eq. (6) [-]."""
        return math.fsum(self.minor_losses.values())

    def inertance(self, g: float) -> float:
        """Water-column inertance Σ L_j/(g·A_j) of the rigid-column equation (SPEC §2).

        Parameters
        ----------
        g : float
            Gravitational acceleration [m/s²].

        Returns
        -------
        float
            The factor of dQ/dt in (Σ L_j/(g·A_j))·dQ/dt = H_drive − h_loss [s²/m²].
        """
        return math.fsum(s.length / (g * s.area) for s in self.segments)


def _validate_limits(where: str, v: Mapping[str, Any]) -> dict[str, float]:
    return {
        "torque_max": _checked(where, "limits.torque_max", v["torque_max"], _TORQUE),
        "torque_rate_max": _checked(
            where, "limits.torque_rate_max", v["torque_rate_max"], _TORQUE_RATE
        ),
        "omega_max": _checked(where, "limits.omega_max", v["omega_max"], _OMEGA),
    }


@dataclass(frozen=True)
class Limits:
    """What the emulator may send to a drive (SPEC §2 ``[limits]``).

    Parameters
    ----------
    torque_max : float
        Clamp of |τ̂*| per drive (the 37 kW induction machine at 1500 rpm) [N·m].
    torque_rate_max : float
        Clamp of |dτ̂*/dt| [N·m/s].
    omega_max : float
        Speed above which the emulator trips to its safe state [rad/s].
    """

    torque_max: float = 235.0
    torque_rate_max: float = 20000.0
    omega_max: float = 165.0

    def __post_init__(self) -> None:
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        for name, value in _validate_limits("Limits", values).items():
            object.__setattr__(self, name, value)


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


def _reject_unknown(where: str, table: str, keys: Any, allowed: tuple[str, ...]) -> None:
    """Raise on the first key not in ``allowed``, suggesting the closest known key."""
    for key in keys:
        if key in allowed:
            continue
        name = key if isinstance(key, str) else str(key)
        path = _join(table, _key_part(name))
        elsewhere = [
            _join(section, name)
            for section, known in _SECTIONS.items()
            if section != table and name in known and table in ("", *_SECTIONS)
        ]
        close = difflib.get_close_matches(name, allowed, n=1)
        if elsewhere:
            hint = f" (did you mean '{elsewhere[0]}'?)"
        elif close:
            hint = f" (did you mean '{_join(table, close[0])}'?)"
        else:
            hint = " (known keys: " + ", ".join(_join(table, k) for k in allowed) + ")"
        raise ConfigError(f"{where}: unknown key '{path}'{hint}")


def _segments_from_tables(where: str, raw: Any) -> tuple[ConduitSegment, ...]:
    if isinstance(raw, Mapping) or not _is_array(raw):
        raise ConfigError(
            f"{where}: 'conduit.segment' must be an array of tables written [[conduit.segment]], "
            f"got {_show(raw) if not isinstance(raw, Mapping) else 'a single table'}"
        )
    if len(raw) == 0:
        raise ConfigError(f"{where}: 'conduit.segment' must hold at least one segment")
    segments = []
    for i, item in enumerate(raw, start=1):
        key = f"conduit.segment[{i}]"
        table = _table(where, key, item)
        _reject_unknown(where, key, table.keys(), _SEGMENT_KEYS)
        missing = [k for k in _SEGMENT_KEYS if k not in table]
        if missing:
            raise ConfigError(
                f"{where}: '{key}' is missing '{missing[0]}' (give length and diameter)"
            )
        length, diameter = _validate_segment(where, key, table["length"], table["diameter"])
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
            f"{_show(length)} and {_show(diameter)}"
        )
    segments = []
    for i, (li, di) in enumerate(zip(lengths, diameters, strict=True), start=1):
        li = _checked(where, f"conduit.length[{i}]", li, _LENGTH)
        di = _checked(where, f"conduit.diameter[{i}]", di, _DIAMETER)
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


# --------------------------------------------------------------------------------------------------
# writing TOML
# --------------------------------------------------------------------------------------------------


def _toml_string(text: str) -> str:
    """A TOML basic string (escapes quotes, backslashes and every control character)."""
    out = ['"']
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if not math.isfinite(value):  # cannot happen for a validated Rig
            raise ValueError(f"non-finite value {value!r} in a rig")
        return repr(value)  # shortest round-trip form; always valid TOML for finite floats
    if isinstance(value, str):
        return _toml_string(value)
    raise TypeError(f"cannot write {type(value).__name__} to a rig file")


def _line(key: str, value: Any, comment: str) -> str:
    return f"{key + ' = ' + _toml_value(value):<40} # {comment}"


# --------------------------------------------------------------------------------------------------
# the rig
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Rig:
    """The rig file as an object: machine, conduit and drive limits (SPEC §2).

    ``Rig()`` is the paper's rig (Table 1 and the SPEC defaults).

    Parameters
    ----------
    machine : Machine
        Runner geometry and fluid properties.
    conduit : Conduit
        Conduit geometry, friction model and minor losses.
    limits : Limits
        What the emulator may send to a drive.
    """

    machine: Machine = field(default_factory=Machine)
    conduit: Conduit = field(default_factory=Conduit)
    limits: Limits = field(default_factory=Limits)

    def __post_init__(self) -> None:
        for name, cls in (("machine", Machine), ("conduit", Conduit), ("limits", Limits)):
            value = getattr(self, name)
            if not isinstance(value, cls):
                raise ConfigError(f"Rig: '{name}' must be a {cls.__name__}, got {_show(value)}")

    @property
    def conduit_inertance(self) -> float:
        """Σ L_j/(g·A_j) with this rig's g, the factor of dQ/dt (SPEC §2) [s²/m²]."""
        return self.conduit.inertance(self.machine.g)

    # -- dict ------------------------------------------------------------------------------------

    def to_dict(self, *, segment_arrays: bool = False) -> dict[str, dict[str, Any]]:
        """The rig as plain Python values, nested like the rig file.

        Parameters
        ----------
        segment_arrays : bool
            ``False``: the conduit segments are ``conduit["segment"]``, a list of
            ``{"length", "diameter"}`` dicts (as ``[[conduit.segment]]``). ``True``: they are
            ``conduit["length"]`` and ``conduit["diameter"]``, two equal-length lists, a layout that
            fits HDF5 attributes.

        Returns
        -------
        dict
            ``{"machine": {...}, "conduit": {...}, "limits": {...}}`` of floats, bools, strings,
            lists and dicts (JSON-serialisable); ``machine.runner_area`` is always the number in
            use. :meth:`from_dict` of it gives back an equal rig.
        """
        conduit: dict[str, Any] = {}
        if segment_arrays:
            conduit["length"] = [s.length for s in self.conduit.segments]
            conduit["diameter"] = [s.diameter for s in self.conduit.segments]
        else:
            conduit["segment"] = [
                {"length": s.length, "diameter": s.diameter} for s in self.conduit.segments
            ]
        conduit.update(
            roughness=self.conduit.roughness,
            friction_factor=self.conduit.friction_factor,
            water_inertia=self.conduit.water_inertia,
            minor_losses=dict(self.conduit.minor_losses),
        )
        return {
            "machine": {f.name: getattr(self.machine, f.name) for f in fields(Machine)},
            "conduit": conduit,
            "limits": {f.name: getattr(self.limits, f.name) for f in fields(Limits)},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<dict>") -> Rig:
        """Build a rig from a nested mapping, with the same rules as the rig file.

        Missing tables and keys take the defaults; unknown keys, wrong types and out-of-range
        values raise. Numpy scalars and 1-D arrays (as read back from HDF5 attributes) are
        accepted; numpy booleans are booleans, not numbers.

        Parameters
        ----------
        d : mapping
            ``{"machine": {...}, "conduit": {...}, "limits": {...}}``, e.g. from :meth:`to_dict`.
        source : str
            Where ``d`` came from, the prefix of every error message.

        Returns
        -------
        Rig

        Raises
        ------
        ConfigError
            One line naming ``source``, the key and what is wrong.
        """
        if not isinstance(d, Mapping):
            raise ConfigError(f"{source}: a rig must be a table of tables, got {_show(d)}")
        _reject_unknown(source, "", d.keys(), tuple(_SECTIONS))
        machine = _machine_from(source, _table(source, "machine", d.get("machine", {})))
        conduit = _conduit_from(source, _table(source, "conduit", d.get("conduit", {})))
        limits = _limits_from(source, _table(source, "limits", d.get("limits", {})))
        return cls(machine=machine, conduit=conduit, limits=limits)

    # -- TOML ------------------------------------------------------------------------------------

    @classmethod
    def from_toml(cls, text: str, source: str = "<string>") -> Rig:
        """Parse rig-file text.

        Parameters
        ----------
        text : str
            TOML text of a rig file.
        source : str
            File name (or other label) used as the prefix of every error message.

        Returns
        -------
        Rig

        Raises
        ------
        ConfigError
            On a TOML syntax error (naming the line and column) or an invalid value.
        """
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{source}: {_describe_toml_error(exc)}") from None
        return cls.from_dict(data, source=source)

    def to_toml(self) -> str:
        """The rig as rig-file text, with the unit of every value in a comment.

        One segment is written as ``length`` and ``diameter`` in ``[conduit]``, several as
        ``[[conduit.segment]]`` tables. :meth:`from_toml` of the text gives back an equal rig.

        Returns
        -------
        str
            TOML text.
        """
        m, c, lim = self.machine, self.conduit, self.limits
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
        lines += [_line(_key_part(name), k, "[-]") for name, k in c.minor_losses.items()]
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


_TOML_POSITION = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")
_TOML_END = re.compile(r"\s*\(at end of document\)\s*$")


def _describe_toml_error(exc: tomllib.TOMLDecodeError) -> str:
    """``"line 3, column 7: TOML syntax error: Invalid value"`` from tomllib's message."""
    message = str(exc)
    position = _TOML_POSITION.search(message)
    if position:
        what = message[: position.start()]
        return f"line {position.group(1)}, column {position.group(2)}: TOML syntax error: {what}"
    end = _TOML_END.search(message)
    if end:
        return f"end of file: TOML syntax error: {message[: end.start()]}"
    return f"TOML syntax error: {message}"


def load_rig(path: str | os.PathLike[str] | None = None) -> Rig:
    """Read a rig file (SPEC §2).

    Parameters
    ----------
    path : str, path-like or None
        The TOML rig file; ``None`` gives the paper's rig, ``Rig()``.

    Returns
    -------
    Rig

    Raises
    ------
    ConfigError
        If the file is missing or unreadable, is not valid TOML (the message names the line), has
        an unknown key (the message suggests the closest known one), a value of the wrong type or
        out of its range. Every message starts with the file name.
    """
    if path is None:
        return Rig()
    name = os.fspath(path)
    try:
        with open(name, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise ConfigError(f"{name}: file not found") from None
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read file ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(f"{name}: line {line}: not valid UTF-8 text") from None
    return Rig.from_toml(text, source=name)
