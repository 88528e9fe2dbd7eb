"""TOML with long arrays of numbers, parsed in a fraction of :func:`tomllib.loads`' time.

A plant file (``rptcal synth`` writes one, 270 kB) is mostly arrays of numbers: the DTC drive's
error map and the friction tables. :mod:`tomllib` parses them a character at a time (some 65 ms
for that file, on every ``rptcal emulate``). :func:`loads` gives the very same document: every
array of plain decimal numbers that is a key's value (``x = [1.5, -2e-3, …]``, nested or over
several lines, with a trailing comma) is read by :func:`json.loads` — JSON's number grammar is
TOML's without the leading ``+``, and both turn a number's text into the same ``float`` or
``int`` — and the rest by :mod:`tomllib`, with a placeholder string where the array was.
Anything else (a ``+`` sign, ``inf``, ``_`` in a number, a comment inside the array, a
document with multi-line strings) is left to :mod:`tomllib`, and so is every error: when the
document does not parse, :func:`loads` parses the original text with :mod:`tomllib` to raise
its message (with the line and column of the original).
"""

from __future__ import annotations

import json
import re
import secrets
import tomllib
from typing import Any

__all__ = ["loads"]

#: What the scanner stops at: a string (skipped), a comment (skipped) or ``= [``.
_TOKEN = re.compile(r'"(?:[^"\\\n]|\\.)*"|\'[^\'\n]*\'|#[^\n]*|=[ \t]*\[')
#: The longest run of characters that an array of plain decimal numbers consists of.
_NUMERIC = re.compile(r"[0-9eE+\-., \t\r\n\[\]]*")
_BARE_CR = re.compile(r"\r(?!\n)")
_TRAILING_COMMA = re.compile(r",(\s*)\]")
_LEADING_COMMA = re.compile(r"\[\s*,")
#: Arrays shorter than this are left to tomllib (nothing to gain).
_MIN_LENGTH = 64


def _array_end(run: str) -> int | None:
    """End of the bracket-balanced array at the start of ``run`` (None if it does not close).

    The brackets are found with :meth:`str.find` (a 2-D table of 130 kB has some sixty): the
    opening brackets before each closing one go deeper, the closing one comes back up.
    """
    depth = 0
    opening = run.find("[")
    pos = 0
    while True:
        closing = run.find("]", pos)
        if closing < 0:
            return None
        while 0 <= opening < closing:
            depth += 1
            opening = run.find("[", opening + 1)
        depth -= 1
        pos = closing + 1
        if depth == 0:
            return pos


def _restore(obj: Any, token: str, arrays: list) -> Any:
    if isinstance(obj, dict):
        return {k: _restore(v, token, arrays) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_restore(v, token, arrays) for v in obj]
    if isinstance(obj, str) and obj.startswith(token):
        return arrays[int(obj[len(token):])]
    return obj


def loads(text: str) -> dict[str, Any]:
    """:func:`tomllib.loads`, faster for documents with long arrays of numbers.

    Parameters
    ----------
    text : str
        The TOML document.

    Returns
    -------
    dict
        What :func:`tomllib.loads` returns for ``text``.

    Raises
    ------
    tomllib.TOMLDecodeError
        Exactly as :func:`tomllib.loads` raises it for ``text``.
    """
    if '"""' in text or "'''" in text:
        return tomllib.loads(text)
    token = f"@array-{secrets.token_hex(12)}:"   # a placeholder no document holds
    parts: list[str] = []
    arrays: list = []
    pos = 0
    scan = 0        # the scanner goes on after the array it took, not through it
    while (m := _TOKEN.search(text, scan)) is not None:
        scan = m.end()
        if m.group()[0] != "=":
            continue
        start = m.end() - 1                       # the "["
        run = _NUMERIC.match(text, start).group()
        end = _array_end(run)
        if end is None or end < _MIN_LENGTH:
            continue
        literal = run[:end]
        if _LEADING_COMMA.search(literal) or _BARE_CR.search(literal):
            continue                              # not TOML (JSON takes them): tomllib says so
        try:
            value = json.loads(_TRAILING_COMMA.sub(r"\1]", literal))
        except ValueError:
            continue
        parts += [text[pos:start], f'"{token}{len(arrays)}"']
        arrays.append(value)
        pos = scan = start + end
    if not arrays:
        return tomllib.loads(text)
    parts.append(text[pos:])
    try:
        doc = tomllib.loads("".join(parts))
    except tomllib.TOMLDecodeError:
        return tomllib.loads(text)                # raises with the original positions
    return _restore(doc, token, arrays)
