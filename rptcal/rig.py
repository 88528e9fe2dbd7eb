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

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

from rptcal.errors import ConfigError
from rptcal.io.config import (
    Range,
    boolean,
    bounded,
    choice,
    parse_toml,
    read_text,
    real,
    show,
    table,
    toml_key,
)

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
# value checking (shared by the dataclass constructors and the file/dict reader, rptcal.rig_file)
# --------------------------------------------------------------------------------------------------

_RADIUS = Range("m", 0.0, 10.0)
_RHO = Range("kg/m³", 500.0, 2000.0, lo_open=False)
_G = Range("m/s²", 9.7, 9.9, lo_open=False)
_NU = Range("m²/s", 0.0, 1.0e-3, hi_open=True)
_LENGTH = Range("m", 0.0, 1.0e5)
_DIAMETER = Range("m", 0.0, 20.0)
_K_MINOR = Range("", 0.0, lo_open=False)
_TORQUE = Range("N·m", 0.0)
_TORQUE_RATE = Range("N·m/s", 0.0)
_OMEGA = Range("rad/s", 0.0)


def _is_array(value: Any) -> bool:
    return isinstance(value, list | tuple | np.ndarray)


def _bounded(where: str, section: str, v: Mapping[str, Any], ranges: Mapping[str, Range]
             ) -> dict[str, float]:
    """``{key: bounded(where, "section.key", v[key], range)}`` for each key of ``ranges``."""
    return {key: bounded(where, f"{section}.{key}", v[key], rng) for key, rng in ranges.items()}


def _set_validated(obj: Any, validate) -> None:
    """Check a frozen dataclass's fields with ``validate(where, values)`` and store what it gives
    (floats for numbers, a read-only map …); ``where`` is the class name."""
    values = {f.name: getattr(obj, f.name) for f in fields(obj)}
    for name, value in validate(type(obj).__name__, values).items():
        object.__setattr__(obj, name, value)

# --------------------------------------------------------------------------------------------------
# the dataclasses
# --------------------------------------------------------------------------------------------------


def _validate_machine(where: str, v: Mapping[str, Any]) -> dict[str, float]:
    radius = bounded(where, "machine.runner_radius", v["runner_radius"], _RADIUS)
    disc = math.pi * radius**2
    if v["runner_area"] is None:
        area = disc
    else:
        area = real(where, "machine.runner_area", v["runner_area"])
        # An annular flow area cannot exceed the disc of the runner tip radius; the relative
        # tolerance only absorbs the rounding of π·R² computed in another order.
        if not (math.isfinite(area) and 0.0 < area <= disc * (1.0 + 1e-9)):
            raise ConfigError(
                f"{where}: 'machine.runner_area' = {show(v['runner_area'])} is out of range "
                f"(allowed: 0 < runner_area ≤ π·runner_radius² = {disc:.6g} m²)"
            )
    return {"runner_radius": radius, "runner_area": area,
            **_bounded(where, "machine", v, {"rho": _RHO, "g": _G, "nu": _NU})}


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
        _set_validated(self, _validate_machine)


def _validate_segment(where: str, key: str, length: Any, diameter: Any) -> tuple[float, float]:
    v = _bounded(where, key, {"length": length, "diameter": diameter},
                 {"length": _LENGTH, "diameter": _DIAMETER})
    return v["length"], v["diameter"]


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
            f"{where}: 'conduit.segments' must be a tuple of ConduitSegment, got {show(segments)}"
        )
    if len(segments) == 0:
        raise ConfigError(f"{where}: the conduit must have at least one segment")
    for i, segment in enumerate(segments, start=1):
        if not isinstance(segment, ConduitSegment):
            raise ConfigError(
                f"{where}: 'conduit.segment[{i}]' must be a ConduitSegment, got {show(segment)}"
            )
    d_min = min(s.diameter for s in segments)
    roughness = real(where, "conduit.roughness", v["roughness"])
    # e ≥ D/2 would fill the pipe with roughness; it also keeps eq. (5)'s log argument below 0.14.
    if not (math.isfinite(roughness) and 0.0 <= roughness < d_min / 2.0):
        raise ConfigError(
            f"{where}: 'conduit.roughness' = {show(v['roughness'])} is out of range "
            f"(allowed: 0 ≤ roughness < {d_min / 2.0:g} m, half the smallest conduit diameter)"
        )
    losses_in = table(where, "conduit.minor_losses", v["minor_losses"])
    losses: dict[str, float] = {}
    for name, k in losses_in.items():
        if not isinstance(name, str) or not name or not name.isprintable():
            raise ConfigError(
                f"{where}: minor loss names must be non-empty printable text, got {show(name)}"
            )
        key = f"conduit.minor_losses.{toml_key(name)}"
        losses[name] = bounded(where, key, k, _K_MINOR, symbol="k")
    return {
        "segments": tuple(segments),
        "roughness": roughness,
        "friction_factor": choice(
            where, "conduit.friction_factor", v["friction_factor"], FRICTION_FACTORS
        ),
        "water_inertia": boolean(where, "conduit.water_inertia", v["water_inertia"]),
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
        _set_validated(self, _validate_conduit)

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
    return _bounded(where, "limits", v, {"torque_max": _TORQUE, "torque_rate_max": _TORQUE_RATE,
                                         "omega_max": _OMEGA})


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
        _set_validated(self, _validate_limits)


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
                raise ConfigError(f"Rig: '{name}' must be a {cls.__name__}, got {show(value)}")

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
        from rptcal.rig_file import rig_from_dict

        return rig_from_dict(d, source, cls=cls)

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
        data = parse_toml(text, source)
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
        from rptcal.rig_file import rig_toml

        return rig_toml(self)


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
    name, text = read_text(path, "a rig file")
    return Rig.from_toml(text, source=name)
