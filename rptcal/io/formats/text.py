"""Text tables (``.csv``, ``.txt``, ``.tsv``): delimiter, decimal comma, units row.

The delimiter is detected (``,`` ``;`` tab ``|`` or blanks); with ``;`` and numbers such as
``1,5`` the decimal separator is the comma. UTF-8 (with or without BOM), falling back to cp1252
and Latin-1. A units row right under the header (HBK catman, dSPACE ControlDesk: ``s, rad/s,
N·m`` or ``[s], [rpm]``, empty cells for no unit) is recognised when every non-empty cell is a
known unit or in brackets, and applies as ``name [unit]`` headers do; it is not a data row.
"""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import pandas as pd

from rptcal.errors import InputError
from rptcal.io.suffixes import TEXT_SUFFIXES
from rptcal.io.units import is_known_unit, lookup_unit, split_unit

__all__ = ["TEXT_SUFFIXES", "read_text_table"]



def read_text_table(source: Path) -> pd.DataFrame:
    """A text table as read (raw header names, a units row applied as ``name [unit]``)."""
    raw = source.read_bytes()
    if not raw.strip():
        raise InputError(f"{source}: empty file")
    text = None
    for encoding in ("utf-8-sig", "cp1252", "latin-1"):
        try:
            text = raw.decode(encoding)
            break
        except UnicodeDecodeError:
            continue
    assert text is not None  # latin-1 decodes any byte string
    lines = [ln for ln in text[:65536].splitlines() if ln.strip()]
    if len(text) > 65536 and len(lines) > 1:
        lines.pop()  # possibly cut in the middle
    header = lines[0]
    sample = lines[1:50]
    sep, decimal = _sniff(header, sample, source.suffix.lower())
    names = _split_line(header, sep)
    units = _units_row(source, names, lines[1:3], sep, decimal) if len(lines) > 1 else None
    if units is not None:
        text = _drop_second_line(text)
        sep, decimal = _sniff(header, lines[2:51], source.suffix.lower())
    try:
        frame = pd.read_csv(io.StringIO(text), sep=sep, decimal=decimal, skipinitialspace=True,
                            engine="c", skip_blank_lines=True)
        flags = [c for c in frame.columns if pd.api.types.is_bool_dtype(frame[c].dtype)]
        if flags:
            # pandas turns the words true/false into booleans: keep such columns as written
            # (a column parsed to bool on purpose, e.g. ``converged``, is parsed from the text)
            frame = pd.read_csv(io.StringIO(text), sep=sep, decimal=decimal,
                                skipinitialspace=True, engine="c", skip_blank_lines=True,
                                dtype={c: str for c in flags})
    except pd.errors.EmptyDataError as exc:
        raise InputError(f"{source}: empty file") from exc
    except pd.errors.ParserError as exc:
        message = str(exc).strip().splitlines()[-1]
        found = re.search(r"line (\d+)", message)
        if found:
            row = int(found.group(1)) - 1
            message = f"data row {row}: wrong number of fields ({message})"
        raise InputError(f"{source}: {message}") from exc
    for position, name in enumerate(names):
        if name and names.index(name) != position:
            raise InputError(f"{source}: columns {names.index(name) + 1} and {position + 1} are "
                             f"both named '{name}'")
    frame.columns = [str(c).strip() for c in frame.columns]
    unnamed = [c for c in frame.columns if c.startswith("Unnamed: ")]
    if unnamed:
        position = list(frame.columns).index(unnamed[0]) + 1
        raise InputError(f"{source}: column {position} has no name in the header")
    if units is not None and len(names) == frame.shape[1]:
        frame.columns = [_with_unit(source, name, unit) for name, unit in zip(names, units,
                                                                              strict=True)]
    return frame


def _split_line(line: str, sep: str) -> list[str]:
    """The cells of one line of a text table, stripped."""
    if sep == r"\s+":
        cells = line.split()
    else:
        cells = next(csv.reader([line], delimiter=sep, skipinitialspace=True), [])
    return [c.strip() for c in cells]


_BRACKETED = re.compile(r"\[(?P<unit>[^\[\]]*)\]")
#: Cells of a units row that mean "no unit".
_NO_UNIT = ("", "-")


def _cell_kind(cell: str, decimal: str) -> str:
    """``blank``, ``unit`` (a known unit or ``[…]``), ``number`` or ``word``."""
    if not cell:
        return "blank"
    if _BRACKETED.fullmatch(cell):
        return "unit"
    try:
        float(cell.replace(decimal, ".") if decimal != "." else cell)
        return "number"
    except ValueError:
        pass
    return "unit" if is_known_unit(cell) else "word"


def _units_row(source: Path, names: list[str], rows: list[str], sep: str,
               decimal: str) -> list[str | None] | None:
    """The units of the row right under the header, or ``None`` if it is a data row.

    A units row has at least one cell that is a known unit (not a number) or in brackets, and
    every other cell empty, a known unit or in brackets (``1`` counts as the unit 1). A row of
    units but for a few words, over columns that hold numbers below it, is a units row with an
    unknown unit: an error naming the column and the unit.
    """
    cells = _split_line(rows[0], sep)
    if len(cells) > len(names):
        return None
    cells += [""] * (len(names) - len(cells))
    kinds = [_cell_kind(c, decimal) for c in cells]
    plain_numbers = [c for c, k in zip(cells, kinds, strict=True)
                     if k == "number" and not is_known_unit(c)]
    if "unit" not in kinds or plain_numbers:
        return None
    if "word" in kinds:
        below = _split_line(rows[1], sep) if len(rows) > 1 else []
        below += [""] * (len(names) - len(below))
        words = [i for i, k in enumerate(kinds) if k == "word"]
        if not all(_cell_kind(below[i], decimal) == "number" for i in words):
            return None  # a data row of text (a units row would leave text columns empty)
    units: list[str | None] = []
    for name, cell in zip(names, cells, strict=True):
        match = _BRACKETED.fullmatch(cell)
        unit = (match["unit"] if match else cell).strip()
        if unit in _NO_UNIT:
            units.append(None)
            continue
        lookup_unit(unit, where=f"{source}: units row, column '{name}'")  # unknown: an error
        units.append(unit)
    return units


def _with_unit(source: Path, name: str, unit: str | None) -> str:
    """The header name with the unit of the units row, as ``name [unit]``."""
    if unit is None:
        return name
    base, own = split_unit(name)
    if own is None:
        return f"{name} [{unit}]"
    if lookup_unit(own, where=f"{source}: column '{name}'") != lookup_unit(unit):
        raise InputError(f"{source}: column '{name}': unit [{own}] in the header disagrees "
                         f"with '{unit}' in the units row")
    return name


def _drop_second_line(text: str) -> str:
    """``text`` without its second non-blank line (the units row)."""
    seen = 0
    for match in re.finditer(r"[^\r\n]*(?:\r\n|\r|\n|$)", text):
        if match.group().strip():
            seen += 1
            if seen == 2:
                return text[:match.start()] + text[match.end():]
    return text


def _sniff(header: str, sample: list[str], suffix: str) -> tuple[str, str]:
    """The delimiter and decimal separator of a text table."""
    candidates = ["\t", ";", ",", "|"] if suffix == ".tsv" else [",", ";", "\t", "|"]
    counts = {d: header.count(d) for d in candidates}
    best = max(candidates, key=lambda d: counts[d])
    if counts[best] == 0:
        fields = header.split()
        if len(fields) > 1 and sample and all(len(s.split()) == len(fields) for s in sample[:5]):
            return r"\s+", "."
        return ",", "."
    if best == ";" and sample:
        try:
            rows = list(csv.reader(sample[:20], delimiter=";"))
        except csv.Error:
            rows = []
        cells = [c.strip() for r in rows for c in r]
        comma = sum(bool(re.fullmatch(r"[-+]?\d+,\d+([eE][-+]?\d+)?", c)) for c in cells)
        dot = sum(bool(re.fullmatch(r"[-+]?\d*\.\d+([eE][-+]?\d+)?", c)) for c in cells)
        if comma > dot:
            return ";", ","
    return best, "."
