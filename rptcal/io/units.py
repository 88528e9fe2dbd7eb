"""Units in column names (SPEC §3.1): ``"name [unit]"`` parsing and conversion to SI.

A column name may carry its unit in square brackets, ``omega1 [rpm]``, ``Q [l/s]``,
``tau1 [kN·m]``. :func:`split_unit` separates name and unit, :func:`to_si` converts values with
``si = value·factor + offset``. A unit that is not in the table is an error, never passed through.

Spelling rules (see :func:`normalize_unit`):

* whitespace around operators is ignored (``m3 / s`` = ``m3/s``), whitespace between two factors
  multiplies (``N m`` = ``N·m``);
* ``·``, ``⋅``, ``.`` and ``*`` are the same product sign (``N·m`` = ``N.m`` = ``N*m``); ``Nm``
  is an accepted alias too;
* powers may be written ``³``, ``3`` or ``^3`` (``m³/s`` = ``m3/s`` = ``m^3/s``);
* ``µ`` (micro sign) and ``μ`` (Greek mu) are the same as ``u``;
* otherwise the spelling is case-sensitive, as SI is (``mW`` ≠ ``MW``, ``ms`` ≠ ``Ms``); a few
  customary upper-case forms (``RPM``, ``HZ``, ``KW``) are listed as aliases where they are not
  ambiguous.

Rotational speed: ``rpm`` (= ``1/min``, ``rev/min``, ``r/min``) is 2π/60 rad/s, ``rev/s`` and ``Hz``
are 2π rad/s. ``Hz`` is read as a *shaft* speed (revolutions per second) because that is what it
means on a speed channel of a rig log; do not tag a sampling-rate column with ``[Hz]`` if it must
stay in 1/s.

Dimensionless: ``1``, ``-`` and an empty unit leave the value as is; ``%`` divides by 100 (for an
efficiency given in percent).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from rptcal.errors import InputError

__all__ = [
    "Unit",
    "UNITS",
    "normalize_unit",
    "lookup_unit",
    "is_known_unit",
    "unit_factor",
    "split_unit",
    "to_si",
]


@dataclass(frozen=True)
class Unit:
    """A unit and its conversion to SI: ``si = value·factor + offset``.

    Parameters
    ----------
    symbol : str
        Canonical spelling.
    factor : float
        Multiplier to the SI unit ``si``.
    offset : float
        Added after the multiplication (non-zero for °C only).
    si : str
        The SI unit the value is converted to.
    quantity : str
        What the unit measures.
    """

    symbol: str
    factor: float
    offset: float
    si: str
    quantity: str


_TWO_PI = 2.0 * math.pi

# canonical symbol, factor, offset, SI unit, quantity, aliases (before normalisation)
_TABLE: list[tuple[str, float, float, str, str, tuple[str, ...]]] = [
    # rotational speed
    ("rad/s", 1.0, 0.0, "rad/s", "angular speed", ("rad.s^-1", "rad.s-1", "rad/sec")),
    ("rpm", _TWO_PI / 60.0, 0.0, "rad/s", "angular speed",
     ("RPM", "1/min", "rev/min", "r/min", "min^-1", "min-1", "U/min")),
    ("rev/s", _TWO_PI, 0.0, "rad/s", "angular speed", ("r/s", "rps")),
    ("Hz", _TWO_PI, 0.0, "rad/s", "angular speed (revolutions per second)", ("HZ", "hz")),
    ("deg/s", math.pi / 180.0, 0.0, "rad/s", "angular speed", ("°/s",)),
    # angular acceleration
    ("rad/s²", 1.0, 0.0, "rad/s²", "angular acceleration", ()),
    # angle
    ("rad", 1.0, 0.0, "rad", "angle", ()),
    ("deg", math.pi / 180.0, 0.0, "rad", "angle", ("°",)),
    ("rev", _TWO_PI, 0.0, "rad", "angle", ()),
    # flow rate
    ("m³/s", 1.0, 0.0, "m³/s", "volume flow rate", ()),
    ("l/s", 1.0e-3, 0.0, "m³/s", "volume flow rate", ("L/s",)),
    ("m³/h", 1.0 / 3600.0, 0.0, "m³/s", "volume flow rate", ()),
    ("l/min", 1.0e-3 / 60.0, 0.0, "m³/s", "volume flow rate", ("L/min",)),
    # torque
    ("N·m", 1.0, 0.0, "N·m", "torque", ("Nm",)),
    ("kN·m", 1.0e3, 0.0, "N·m", "torque", ("kNm",)),
    ("mN·m", 1.0e-3, 0.0, "N·m", "torque", ("mNm",)),
    # friction coefficient alpha of eq. 10 (torque per speed)
    ("N·m·s", 1.0, 0.0, "N·m·s", "torque per angular speed", ("Nms", "N.m/(rad/s)", "Nm/(rad/s)",
                                                               "N.m.s/rad", "Nms/rad")),
    # force
    ("N", 1.0, 0.0, "N", "force", ()),
    ("kN", 1.0e3, 0.0, "N", "force", ()),
    # length
    ("m", 1.0, 0.0, "m", "length", ()),
    ("cm", 1.0e-2, 0.0, "m", "length", ()),
    ("mm", 1.0e-3, 0.0, "m", "length", ()),
    ("um", 1.0e-6, 0.0, "m", "length", ()),
    # area, kinematic viscosity, speed, acceleration
    ("m²", 1.0, 0.0, "m²", "area", ()),
    ("cm²", 1.0e-4, 0.0, "m²", "area", ()),
    ("mm²", 1.0e-6, 0.0, "m²", "area", ()),
    ("m²/s", 1.0, 0.0, "m²/s", "kinematic viscosity", ()),
    ("mm²/s", 1.0e-6, 0.0, "m²/s", "kinematic viscosity", ("cSt",)),
    ("m/s", 1.0, 0.0, "m/s", "speed", ()),
    ("m/s²", 1.0, 0.0, "m/s²", "acceleration", ()),
    # time
    ("s", 1.0, 0.0, "s", "time", ("sec",)),
    ("ms", 1.0e-3, 0.0, "s", "time", ()),
    ("us", 1.0e-6, 0.0, "s", "time", ()),
    ("min", 60.0, 0.0, "s", "time", ()),
    ("h", 3600.0, 0.0, "s", "time", ()),
    # pressure
    ("Pa", 1.0, 0.0, "Pa", "pressure", ()),
    ("kPa", 1.0e3, 0.0, "Pa", "pressure", ()),
    ("MPa", 1.0e6, 0.0, "Pa", "pressure", ()),
    ("bar", 1.0e5, 0.0, "Pa", "pressure", ()),
    ("mbar", 1.0e2, 0.0, "Pa", "pressure", ()),
    # power
    ("W", 1.0, 0.0, "W", "power", ()),
    ("kW", 1.0e3, 0.0, "W", "power", ("KW",)),
    ("MW", 1.0e6, 0.0, "W", "power", ()),
    # mass, inertia, density
    ("kg", 1.0, 0.0, "kg", "mass", ()),
    ("kg·m²", 1.0, 0.0, "kg·m²", "moment of inertia", ("kgm2", "kgm²")),
    ("kg/m³", 1.0, 0.0, "kg/m³", "density", ()),
    # temperature
    ("K", 1.0, 0.0, "K", "temperature", ()),
    ("°C", 1.0, 273.15, "K", "temperature", ("degC", "deg C")),
    # electrical (drive channels)
    ("V", 1.0, 0.0, "V", "voltage", ()),
    ("A", 1.0, 0.0, "A", "current", ()),
    # dimensionless
    ("1", 1.0, 0.0, "1", "dimensionless", ("-", "")),
    ("%", 1.0e-2, 0.0, "1", "fraction in percent", ("percent",)),
]

_SUPERSCRIPTS = str.maketrans({"²": "2", "³": "3", "⁻": "-", "¹": "1",
                               "µ": "u", "μ": "u", "⋅": ".", "·": ".", "*": ".", "×": "."})
_OPERATOR_SPACE = re.compile(r"\s*([/^.()])\s*")
_POWER = re.compile(r"\^")


def normalize_unit(unit: str) -> str:
    """Reduce a unit spelling to the lookup key of the unit table.

    Parameters
    ----------
    unit : str
        A unit as written, e.g. ``"kN · m"``, ``"m^3/s"``.

    Returns
    -------
    str
        The normalised key, e.g. ``"kN.m"``, ``"m3/s"``.
    """
    text = unit.strip().translate(_SUPERSCRIPTS)
    text = _OPERATOR_SPACE.sub(r"\1", text)
    text = re.sub(r"\s+", ".", text)
    return _POWER.sub("", text)


def _build_index() -> dict[str, Unit]:
    index: dict[str, Unit] = {}
    for symbol, factor, offset, si, quantity, aliases in _TABLE:
        unit = Unit(symbol, factor, offset, si, quantity)
        for spelling in (symbol, *aliases):
            key = normalize_unit(spelling)
            previous = index.get(key)
            if previous is not None and previous != unit:  # pragma: no cover - table consistency
                raise RuntimeError(f"unit table: '{spelling}' is {previous.symbol} and {symbol}")
            index[key] = unit
    return index


_INDEX = _build_index()

#: Every known unit by canonical symbol.
UNITS: dict[str, Unit] = {row[0]: _INDEX[normalize_unit(row[0])] for row in _TABLE}

_COMMON = ("rad/s", "rpm", "Hz", "m³/s", "l/s", "m³/h", "N·m", "kN·m", "m", "mm", "s", "ms", "Pa",
           "bar", "kW", "kg·m²", "kg/m³", "1", "%")
_KNOWN_SHORT = ", ".join(_COMMON) + f", … {len(UNITS) - len(_COMMON)} more"


def lookup_unit(unit: str, *, where: str = "") -> Unit:
    """Find a unit in the table.

    Parameters
    ----------
    unit : str
        The unit as written (any accepted spelling).
    where : str
        Context for the error message (file and column).

    Returns
    -------
    Unit
        The unit with its conversion to SI.

    Raises
    ------
    InputError
        The unit is not known.
    """
    found = _INDEX.get(normalize_unit(unit))
    if found is None:
        prefix = f"{where}: " if where else ""
        raise InputError(f"{prefix}unknown unit '[{unit}]' (known: {_KNOWN_SHORT})")
    return found


def is_known_unit(unit: str) -> bool:
    """Whether ``unit`` is a known unit spelling."""
    return normalize_unit(unit) in _INDEX


def unit_factor(unit: str, *, where: str = "") -> float:
    """The factor that converts a value in ``unit`` to SI.

    Parameters
    ----------
    unit : str
        The unit as written.
    where : str
        Context for the error message.

    Returns
    -------
    float
        ``si / value`` (for °C, which has an offset, the factor of a temperature difference).
    """
    return lookup_unit(unit, where=where).factor


_BRACKETS = re.compile(r"^(?P<name>.*?)\s*\[(?P<unit>[^\[\]]*)\]\s*$")
_PARENS = re.compile(r"^(?P<name>.*?)\s*\((?P<unit>[^()]*)\)\s*$")


def split_unit(name: str) -> tuple[str, str | None]:
    """Split a column name into the name and its unit.

    The unit is given in square brackets, ``"omega1 [rpm]"`` or ``"omega1[rpm]"`` (SPEC §3.1).
    Parentheses, ``"omega1 (rpm)"``, are accepted only when they hold a known unit, so a name such
    as ``"Q (filtered)"`` stays whole. Empty brackets, ``"zeta []"``, mean no unit.

    Parameters
    ----------
    name : str
        The column name as written.

    Returns
    -------
    tuple of (str, str or None)
        The name without the unit, stripped, and the unit (stripped) or ``None``.
    """
    text = str(name).strip()
    match = _BRACKETS.match(text)
    if match:
        unit = match["unit"].strip()
        return match["name"].strip(), (unit or None)
    match = _PARENS.match(text)
    if match and match["name"].strip() and match["unit"].strip() and is_known_unit(match["unit"]):
        return match["name"].strip(), match["unit"].strip()
    return text, None


def to_si(values, unit: str | None, *, where: str = "") -> np.ndarray:
    """Convert values given in ``unit`` to SI.

    Parameters
    ----------
    values : array_like
        Numbers in ``unit``.
    unit : str or None
        The unit as written; ``None`` means the values are SI already.
    where : str
        Context for the error message (file and column).

    Returns
    -------
    numpy.ndarray
        float64 values in the SI unit of ``unit``.

    Raises
    ------
    InputError
        The unit is not known.
    """
    array = np.asarray(values, dtype=np.float64)
    if unit is None:
        return array.copy()
    found = lookup_unit(unit, where=where)
    if found.factor == 1.0 and found.offset == 0.0:
        return array.copy()
    return array * found.factor + found.offset
