"""How the report shows paths: relative to the project folder, never an absolute local path."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

__all__ = ["display_path", "display_command"]


def display_path(path: str | os.PathLike, bases: Sequence[str | os.PathLike] = ()) -> str:
    """A path as the report shows it: relative to a base folder, never an absolute local path.

    Parameters
    ----------
    path : path
        The path (as recorded, e.g. in the provenance).
    bases : sequence of path
        Folders to show it relative to, first match wins (the project folder, the current
        folder).

    Returns
    -------
    str
        The relative path (POSIX separators) when ``path`` lies under a base (or is relative
        already), else ``…/`` and its last two parts.
    """
    p = Path(str(path))
    if not p.is_absolute():
        return p.as_posix()
    real = Path(os.path.realpath(p))
    for b in bases:
        root = Path(os.path.realpath(b))
        if real == root or root in real.parents:
            return real.relative_to(root).as_posix() or "."
    return "…/" + "/".join(p.parts[-2:])


def display_command(command: str, bases: Sequence[str | os.PathLike] = ()) -> str:
    """A recorded command line with its absolute paths shown as :func:`display_path` does."""
    out = []
    for tok in str(command).split(" "):
        key, sep, val = tok.partition("=")
        if tok.startswith("/"):
            tok = display_path(tok, bases)
        elif sep and val.startswith("/"):
            tok = f"{key}={display_path(val, bases)}"
        out.append(tok)
    return " ".join(out)
