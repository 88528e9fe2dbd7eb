"""Small text configuration files (scenarios, plant files): read, decode, parse TOML.

One place for the one-line errors every such file gets: missing, a folder, unreadable, not UTF-8,
TOML syntax (with tomllib's line and column).
"""

from __future__ import annotations

import os
import tomllib
from typing import Any

from rptcal.errors import ConfigError

__all__ = ["read_text", "read_toml"]


def read_text(path: str | os.PathLike, what: str) -> tuple[str, str]:
    """The file's name and its UTF-8 text.

    Parameters
    ----------
    path : path
        The file.
    what : str
        What it should be, for the folder message ("a scenario file").

    Returns
    -------
    (str, str)
        The path as given and the text.

    Raises
    ------
    ConfigError
        Missing, a folder, unreadable, or not UTF-8 (one line naming the file).
    """
    name = os.fspath(path)
    try:
        with open(name, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise ConfigError(f"{name}: file not found") from None
    except IsADirectoryError:
        raise ConfigError(f"{name}: is a folder, expected {what}") from None
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read file ({exc.strerror or exc})") from None
    try:
        return name, raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{name}: not valid UTF-8 text") from None


def read_toml(path: str | os.PathLike, what: str) -> tuple[str, dict[str, Any]]:
    """The file's name and its parsed TOML (:func:`read_text`, then a syntax error names the
    line)."""
    name, text = read_text(path, what)
    try:
        return name, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{name}: TOML syntax error: {exc}") from None
