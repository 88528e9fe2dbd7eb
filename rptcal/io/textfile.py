"""Small text configuration files: the reader now lives in :mod:`rptcal.io.config`.

Kept so that ``from rptcal.io.textfile import read_text, read_toml`` goes on working.
"""

from __future__ import annotations

from rptcal.io.config import read_text, read_toml

__all__ = ["read_text", "read_toml"]
