"""Configuration files (TOML): one reader and one set of checks for every loader.

The rig file (:mod:`rptcal.rig_file`), scenarios (:mod:`rptcal.runtime.scenario`), plant files
(:mod:`rptcal.runtime.plant_file`), sweep files (:mod:`rptcal.sweep`), project files
(:mod:`rptcal.pipeline.project`) and channel maps (:mod:`rptcal.io.channels`) are read and checked
here, so that each kind of mistake gets one kind of message: one line that starts with the file
(or other source) and names the dotted key.

Reading
    :func:`read_text`, :func:`parse_toml`, :func:`read_toml`: a missing file, a folder, an
    unreadable file, text that is not UTF-8 (with the line), a TOML syntax error (with the line
    and column, ``rig.toml: line 3, column 5: TOML syntax error: Invalid value``). A kind of file
    may phrase two of these its own way (:class:`Wording`, the channel map's).
Keys
    :func:`reject_unknown` (an unknown key, with the closest known key or else the known keys),
    :func:`did_you_mean`, :func:`require` (a missing key).
Values
    :func:`real`, :func:`number` and :func:`bounded` (a number inside a :class:`Range`),
    :func:`whole`, :func:`boolean`, :func:`string`, :func:`table` and :func:`choice` (a value
    among choices, with the closest one suggested). Every message shows the value as TOML spells
    it (:func:`show`).
Writing
    :func:`toml_key`, :func:`toml_string`, :func:`toml_value`.

Only the standard library: reading a scenario must stay fast (``rptcal emulate``). Values read
back from HDF5 may be numpy scalars or arrays; they can only exist once numpy is imported, so
numpy is looked up in :data:`sys.modules` rather than imported.
"""

from __future__ import annotations

import difflib
import math
import numbers
import os
import re
import sys
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rptcal.errors import ConfigError

__all__ = ["Wording", "read_text", "parse_toml", "read_toml", "did_you_mean", "reject_unknown",
           "require", "show", "is_bool", "real", "Range", "number", "bounded", "whole",
           "boolean", "string", "table", "choice", "dotted", "toml_key", "toml_string",
           "toml_value"]


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Wording:
    """How one kind of file phrases two of its reading errors (``str.format`` templates).

    Parameters
    ----------
    not_found : str
        A missing file; ``{name}`` is the file.
    syntax : str
        A TOML syntax error; ``{name}`` is the file, ``{position}`` ``"line 3, column 5: "``
        (or ``"end of file: "``, or empty) and ``{message}`` what tomllib says is wrong.
    """

    not_found: str = "{name}: file not found"
    syntax: str = "{name}: {position}TOML syntax error: {message}"


#: The wording of every file but the channel maps.
DEFAULT = Wording()


def read_text(path: str | os.PathLike, what: str, wording: Wording = DEFAULT) -> tuple[str, str]:
    """The file's name and its UTF-8 text.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What it should be, for the folder message (``"a scenario file"``).
    wording : Wording
        The phrasing of a missing file.

    Returns
    -------
    (str, str)
        The path as given (``os.fspath``) and the text.

    Raises
    ------
    ConfigError
        Missing, a folder, unreadable, or not UTF-8 (naming the line); one line naming the file.
    """
    name = os.fspath(path)
    try:
        with open(name, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise ConfigError(wording.not_found.format(name=name)) from None
    except IsADirectoryError:
        raise ConfigError(f"{name}: cannot read file (is a folder, expected {what})") from None
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read file ({exc.strerror or exc})") from None
    try:
        return name, raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise ConfigError(f"{name}: line {line}: not valid UTF-8 text") from None


_TOML_POSITION = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")
_TOML_END = re.compile(r"\s*\(at end of document\)\s*$")


def _toml_error_parts(exc: tomllib.TOMLDecodeError) -> tuple[str, str]:
    """``("line 3, column 7: ", "Invalid value")`` from tomllib's message."""
    message = str(exc)
    position = _TOML_POSITION.search(message)
    if position:
        return (f"line {position.group(1)}, column {position.group(2)}: ",
                message[: position.start()])
    end = _TOML_END.search(message)
    if end:
        return "end of file: ", message[: end.start()]
    return "", message


def parse_toml(text: str, source: str, wording: Wording = DEFAULT) -> dict[str, Any]:
    """Parse TOML text.

    Parameters
    ----------
    text : str
        The text.
    source : str
        The file (or other label) the messages start with.
    wording : Wording
        The phrasing of a syntax error.

    Returns
    -------
    dict

    Raises
    ------
    ConfigError
        A syntax error: ``rig.toml: line 3, column 5: TOML syntax error: Invalid value``.
    """
    from rptcal.io.toml_fast import loads  # tomllib's document, long numeric arrays faster

    try:
        return loads(text)
    except tomllib.TOMLDecodeError as exc:
        position, message = _toml_error_parts(exc)
        raise ConfigError(wording.syntax.format(name=source, position=position,
                                                message=message)) from None


def read_toml(path: str | os.PathLike, what: str,
              wording: Wording = DEFAULT) -> tuple[str, dict[str, Any]]:
    """The file's name and its parsed TOML (:func:`read_text`, then :func:`parse_toml`).

    Parameters
    ----------
    path : path
        The file.
    what : str
        What it should be, for the folder message (``"a scenario file"``).
    wording : Wording
        The phrasing of a missing file and of a syntax error.

    Returns
    -------
    (str, dict)
        The path as given and the parsed document.

    Raises
    ------
    ConfigError
        See :func:`read_text` and :func:`parse_toml`.
    """
    name, text = read_text(path, what, wording)
    return name, parse_toml(text, name, wording)


# --------------------------------------------------------------------------------------------
# keys
# --------------------------------------------------------------------------------------------

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def dotted(*parts: str) -> str:
    """The non-empty parts joined with dots: ``dotted("", "mode") == "mode"``."""
    return ".".join(p for p in parts if p)


def did_you_mean(name: str, known: Sequence[str], *, table: str = "") -> str:
    """``" (did you mean 'table.close'?)"`` for the closest known name, ``""`` if none is close.

    Parameters
    ----------
    name : str
        What was given.
    known : sequence of str
        What may be given.
    table : str
        The dotted table the suggestion is prefixed with (``""``: none).
    """
    close = difflib.get_close_matches(name, known, n=1)
    return f" (did you mean '{dotted(table, close[0])}'?)" if close else ""


def reject_unknown(where: str, table: str, keys: Iterable[Any], known: Sequence[str], *,
                   siblings: Mapping[str, Sequence[str]] | None = None,
                   qualified: bool = True) -> None:
    """Raise on the first key that is not known, suggesting the closest known key.

    Parameters
    ----------
    where : str
        The file (the start of the message).
    table : str
        The dotted table the keys are in (``""``: the top level, ``"profile[2]"``).
    keys : iterable
        The keys given.
    known : sequence of str
        The keys the table may hold.
    siblings : mapping, optional
        Other tables and their keys: a key known in one of them is suggested there
        (``[conduit] rho`` → ``did you mean 'machine.rho'?``).
    qualified : bool
        Name the suggestion and the known keys with the table (``'pmsm1.kp'``), else bare
        (``'kp'``).

    Raises
    ------
    ConfigError
        ``file: unknown key 'pmsm1.kpp' (did you mean 'pmsm1.kp'?)``, or with ``(known keys:
        …)`` when no known key is close.
    """
    prefix = table if qualified else ""
    for key in keys:
        if key in known:
            continue
        name = key if isinstance(key, str) else str(key)
        elsewhere = [dotted(other, name) for other, names in (siblings or {}).items()
                     if other != table and name in names]
        if elsewhere:
            hint = f" (did you mean '{elsewhere[0]}'?)"
        else:
            hint = did_you_mean(name, known, table=prefix) or (
                " (known keys: " + ", ".join(dotted(prefix, k) for k in known) + ")")
        raise ConfigError(f"{where}: unknown key '{dotted(table, toml_key(name))}'{hint}")


def require(where: str, mapping: Mapping, key: str, table: str = "", *, why: str = "") -> Any:
    """``mapping[key]``, or a ConfigError ``file: missing key 'table.key'`` (``why`` in brackets)."""
    if key not in mapping:
        note = f" ({why})" if why else ""
        raise ConfigError(f"{where}: missing key '{dotted(table, key)}'{note}")
    return mapping[key]


# --------------------------------------------------------------------------------------------
# values
# --------------------------------------------------------------------------------------------

def _numpy():
    """numpy if it is imported (only then can a value be a numpy type), else None."""
    return sys.modules.get("numpy")


def is_bool(value: Any) -> bool:
    """Whether ``value`` is a boolean (``bool`` or ``numpy.bool_``; never a number)."""
    if isinstance(value, bool):
        return True
    np = _numpy()
    return np is not None and isinstance(value, np.bool_)


def show(value: Any) -> str:
    """A value as the user wrote it (TOML spelling for booleans), shortened if long."""
    if is_bool(value):
        return "true" if value else "false"
    np = _numpy()
    if np is not None:
        if isinstance(value, np.integer):
            value = int(value)
        elif isinstance(value, np.floating):
            value = float(value)
        elif isinstance(value, np.ndarray):
            value = value.tolist()
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def real(where: str, key: str, value: Any) -> float:
    """``value`` as a float; booleans and non-numbers are a ConfigError naming the key."""
    if is_bool(value) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{where}: '{key}' must be a number, got {show(value)}")
    return float(value)


@dataclass(frozen=True)
class Range:
    """An allowed interval of a real value; ``None`` bounds are open-ended (but finite).

    Two notations are in use, :meth:`inequality` (the rig file: ``500 ≤ rho ≤ 2000 kg/m³``)
    and :meth:`interval` (scenarios and plant files: ``in (0, 1000] m``).
    """

    unit: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = True
    hi_open: bool = False

    def contains(self, x: float) -> bool:
        """Whether ``x`` is finite and inside the range."""
        if not math.isfinite(x):
            return False
        if self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo):
            return False
        if self.hi is not None and (x >= self.hi if self.hi_open else x > self.hi):
            return False
        return True

    def inequality(self, name: str) -> str:
        """``"0 < nu < 0.001 m²/s"``, ``"torque_max > 0 N·m, finite"``."""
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

    def interval(self) -> str:
        """``"in (0, 1000] m"``, ``"≥ 0 s"``."""
        if self.lo is not None and self.hi is not None:
            text = (f"in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}"
                    f"{')' if self.hi_open else ']'}")
        elif self.lo is not None:
            text = f"{'>' if self.lo_open else '≥'} {self.lo:g}"
        elif self.hi is not None:
            text = f"{'<' if self.hi_open else '≤'} {self.hi:g}"
        else:
            text = "finite"
        return f"{text} {self.unit}" if self.unit else text


def _inside(where: str, key: str, value: Any, allowed: Range, described: str) -> float:
    x = real(where, key, value)
    if not allowed.contains(x):
        raise ConfigError(f"{where}: '{key}' = {show(value)} is out of range "
                          f"(allowed: {described})")
    return x


def bounded(where: str, key: str, value: Any, allowed: Range, symbol: str | None = None) -> float:
    """``value`` as a float inside ``allowed``, the range written as an inequality.

    ``symbol`` is the name in the range text (default: the last component of ``key`` without an
    index): ``rig.toml: 'machine.rho' = 3000 is out of range (allowed: 500 ≤ rho ≤ 2000 kg/m³)``.
    """
    name = symbol or re.sub(r"\[\d+\]$", "", key.rsplit(".", 1)[-1])
    return _inside(where, key, value, allowed, allowed.inequality(name))


def number(where: str, key: str, value: Any, lo: float | None, hi: float | None, unit: str, *,
           lo_open: bool = False) -> float:
    """``value`` as a float in [lo, hi] (``(lo, hi]`` with ``lo_open``), written as an interval.

    ``scenario.toml: 'fallhead' = -1.0 is out of range (allowed: in (0, 1000] m)``.
    """
    allowed = Range(unit, lo, hi, lo_open=lo_open)
    return _inside(where, key, value, allowed, allowed.interval())


def whole(where: str, key: str, value: Any, lo: int | None = None, hi: int | None = None, *,
          note: str = "") -> int:
    """``value`` as an int in [lo, hi] (any int without bounds); ``note`` explains the range.

    ``plant.toml: 'encoder_ppr' must be a whole number in [0, 10000000], got 'x'``.
    """
    has_range = lo is not None and hi is not None
    if is_bool(value) or not isinstance(value, numbers.Integral) or (
            has_range and not lo <= value <= hi):
        allowed = f" in [{lo}, {hi}]" if has_range else ""
        why = f" ({note})" if note else ""
        raise ConfigError(f"{where}: '{key}' must be a whole number{allowed}{why}, got "
                          f"{show(value)}")
    return int(value)


def boolean(where: str, key: str, value: Any) -> bool:
    """``value`` as a bool (``true``/``false`` only)."""
    if not is_bool(value):
        raise ConfigError(f"{where}: '{key}' must be true or false, got {show(value)}")
    return bool(value)


def _is_bytes(value: Any) -> bool:
    np = _numpy()
    return isinstance(value, bytes) or (np is not None and isinstance(value, np.bytes_))


def string(where: str, key: str, value: Any) -> str:
    """``value`` as a str (UTF-8 bytes, as HDF5 attributes may be, are decoded)."""
    if _is_bytes(value):
        try:
            value = bytes(value).decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError(f"{where}: '{key}' is not valid UTF-8 text") from None
    if not isinstance(value, str):
        raise ConfigError(f"{where}: '{key}' must be a string, got {show(value)}")
    return str(value)


def table(where: str, key: str, value: Any) -> Mapping:
    """``value`` if it is a table (a mapping)."""
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}: '{key}' must be a table, got {show(value)}")
    return value


def _listed(choices: Sequence[str], alternatives: bool) -> str:
    quoted = [f"'{c}'" for c in choices]
    if alternatives and len(quoted) > 1:
        return ", ".join(quoted[:-1]) + " or " + quoted[-1]
    return "one of " + ", ".join(quoted)


def choice(where: str, key: str, value: Any, choices: Sequence[str], *,
           alternatives: bool = False) -> str:
    """``value`` if it is a string among ``choices``, else the closest choice is suggested.

    ``rig.toml: 'conduit.friction_factor' must be one of 'rough', 'colebrook', got 'colbrook'
    (did you mean 'colebrook'?)``; with ``alternatives`` the choices read ``'pump' or
    'turbine'``. A value that is not text: ``'mode' must be a string, got 1 ('pump' or
    'turbine')``.
    """
    listed = _listed(choices, alternatives)
    if not (isinstance(value, str) or _is_bytes(value)):
        raise ConfigError(f"{where}: '{key}' must be a string, got {show(value)} ({listed})")
    text = string(where, key, value)
    if text not in choices:
        raise ConfigError(f"{where}: '{key}' must be {listed}, got {show(value)}"
                          f"{did_you_mean(text, choices)}")
    return text


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------

def toml_string(text: str) -> str:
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


def toml_key(name: str) -> str:
    """A TOML key component: bare when possible, else a quoted basic string."""
    return name if _BARE_KEY.fullmatch(name) else toml_string(name)


def toml_value(value: Any) -> str:
    """A value as TOML: booleans, integers, floats (shortest round trip; ``nan``, ``inf``),
    strings, lists and inline tables of them."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in value) + "]"
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{toml_key(str(k))} = {toml_value(x)}"
                                for k, x in value.items()) + " }"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")
