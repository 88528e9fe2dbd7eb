"""The C side of the runtime's buffer layout: slot constants and exact C99 number literals.

The C step (``rptcal/codegen/c/*.c``) reads the parameter buffer ``P`` and the state buffer ``S``
through the slot constants of the Python runtime (``E_DT``, ``SR_OX``, ``C_FALLHEAD`` …). They are
not copied by hand: :func:`layout_header` collects every upper-case integer and float constant of
the runtime modules the step is made of (:data:`LAYOUT_MODULES`, the leading underscore of a
private name dropped) and writes them as ``#define`` lines of ``rptcal_layout.h``, so the C code and
the Python code cannot drift apart (a renamed slot does not compile, a moved one moves in both).

Numbers are written as C99 hexadecimal floating constants (:func:`c_double`), which a conforming
compiler converts exactly, so the parameters in C are the Python buffer bit for bit.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Iterable, Sequence

from rptcal.errors import RptcalError

__all__ = ["LAYOUT_MODULES", "layout_constants", "layout_header", "c_double", "c_string",
           "c_array"]

#: The runtime modules whose constants the C step uses, in the order of their definitions.
LAYOUT_MODULES = ("lookup", "rpt4q", "rpt", "conduit", "correction", "safety", "derivative",
                  "observer", "step")


def _constant_name(name: str) -> str | None:
    """The C name of a module attribute, or None when it is not a constant (upper case)."""
    bare = name.lstrip("_")
    if not bare or not bare[0].isalpha() or bare.upper() != bare:
        return None
    if not bare.replace("_", "").isalnum():
        return None
    return bare


def layout_constants() -> list[tuple[str, int | float, str]]:
    """Every constant of the runtime modules as ``(C name, value, module)``.

    Returns
    -------
    list of tuple
        One entry per name, in module order (a name imported by a later module is listed once,
        where it is first seen).

    Raises
    ------
    RptcalError
        Two modules define the same C name with different values.
    """
    seen: dict[str, tuple[int | float, str]] = {}
    out: list[tuple[str, int | float, str]] = []
    for short in LAYOUT_MODULES:
        module = importlib.import_module(f"rptcal.runtime.{short}")
        for attr, value in vars(module).items():
            name = _constant_name(attr)
            if name is None or isinstance(value, bool) or not isinstance(value, int | float):
                continue
            if name in seen:
                if seen[name][0] != value:
                    raise RptcalError(f"C layout: {name} is {seen[name][0]!r} in "
                                      f"rptcal.runtime.{seen[name][1]} but {value!r} in "
                                      f"rptcal.runtime.{short}")
                continue
            seen[name] = (value, short)
            out.append((name, value, short))
    return out


def c_double(x: float) -> str:
    """A C99 literal of the double ``x`` that converts exactly.

    Integer values below 2⁵³ are written in decimal (``12.0``), other finite values as
    hexadecimal floating constants (``0x1.91eb851eb851fp+1``), non-finite ones as ``NAN``,
    ``INFINITY``, ``-INFINITY`` (``<math.h>``).
    """
    x = float(x)
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    if x == 0.0:
        return "-0.0" if math.copysign(1.0, x) < 0 else "0.0"
    if x.is_integer() and abs(x) < 2.0**53:
        return f"{int(x)}.0"
    text = x.hex()                                  # 0x1.91eb851eb8520p+1
    mantissa, exponent = text.split("p")
    if "." in mantissa:
        mantissa = mantissa.rstrip("0").rstrip(".")
    return f"{mantissa}p{exponent}"


def c_string(text: str) -> str:
    """``text`` as a C string literal (ASCII; other characters as escapes)."""
    out = []
    for ch in text:
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif ch == "\n":
            out.append("\\n")
        elif 32 <= ord(ch) < 127:
            out.append(ch)
        else:
            out.extend(f"\\x{b:02x}\"\"" for b in ch.encode("utf-8"))
    return '"' + "".join(out) + '"'


def c_array(name: str, values: Sequence[float], *, per_line: int = 4) -> str:
    """A ``static const double name[n] = {...};`` definition of ``values``."""
    lines = [f"static const double {name}[{len(values)}] = {{"]
    row: list[str] = []
    for v in values:
        row.append(c_double(v))
        if len(row) == per_line:
            lines.append("    " + ", ".join(row) + ",")
            row = []
    if row:
        lines.append("    " + ", ".join(row) + ",")
    lines.append("};")
    return "\n".join(lines) + "\n"


def _define(name: str, value: int | float) -> str:
    if isinstance(value, int):
        return f"#define {name} {value}"
    return f"#define {name} ({c_double(value)})  /* {value!r} */"


def layout_header(extra: Iterable[tuple[str, int | float]] = ()) -> str:
    """The text of ``rptcal_layout.h``: the runtime's constants as ``#define`` lines.

    Parameters
    ----------
    extra : iterable of (str, number)
        More constants to define (e.g. ``RPTCAL_PI``), after the runtime's.

    Returns
    -------
    str
    """
    lines = [
        "/*",
        " * rptcal_layout.h - the slot constants of the parameter buffer P and the state buffer S,",
        " * and the other constants of the step, generated from the Python runtime",
        " * (rptcal/runtime/{" + ",".join(LAYOUT_MODULES) + "}.py) by rptcal.codegen.c_layout.",
        " * Do not edit: the C step and the Python step share these values by construction.",
        " */",
        "#ifndef RPTCAL_LAYOUT_H",
        "#define RPTCAL_LAYOUT_H",
    ]
    module = None
    for name, value, short in layout_constants():
        if short != module:
            lines += ["", f"/* rptcal/runtime/{short}.py */"]
            module = short
        lines.append(_define(name, value))
    extra = list(extra)
    if extra:
        lines += ["", "/* rptcal.codegen */"]
        lines += [_define(name, value) for name, value in extra]
    lines += ["", "#endif /* RPTCAL_LAYOUT_H */", ""]
    return "\n".join(lines)
