"""ASAM MDF logs (``.mf4``, ``.mdf``) as tables: the channels of :mod:`rptcal.io.mdf` as columns.

Every channel is resampled onto one time base ``t`` (the fastest data group's time stamps, or a
uniform raster of ``rate`` Hz). A channel with a unit rptcal does not know is skipped unless it
is a canonical channel or mapped by the channel map (a logger records many channels that no
command reads).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from rptcal.errors import InputError
from rptcal.io.channels import channel_si
from rptcal.io.columns import TIME
from rptcal.io.mdf import MDF_SUFFIXES, read_mdf_columns
from rptcal.io.units import is_known_unit, split_unit

__all__ = ["MDF_SUFFIXES", "read_mdf", "check_rate", "column_word"]


def column_word(suffix: str) -> str:
    """What a column is called in messages: an MDF file has channels."""
    return "channel" if suffix in MDF_SUFFIXES else "column"


def check_rate(source: Path, rate: float | None) -> None:
    """Refuse a sample rate [Hz] for a file that is not MDF, or one that is not a positive number."""
    if rate is None:
        return
    if source.suffix.lower() not in MDF_SUFFIXES:
        raise InputError(f"{source}: a sample rate (--rate {rate:g}) applies to MDF logs "
                         f"({', '.join(MDF_SUFFIXES)}) only: this file has one time column")
    if not (isinstance(rate, int | float) and np.isfinite(rate) and rate > 0):
        raise InputError(f"{source}: the sample rate must be a positive number of Hz, got "
                         f"{rate!r}")


def read_mdf(source: Path, rate: float | None, cmap: Mapping[str, str] | None,
             skipped: list[str]) -> dict[str, object]:
    """The channels of an MDF file on one time base, named as columns (see :mod:`rptcal.io.mdf`).

    The time base is ``t`` unless the channel map maps ``t`` itself (to the master channel's
    name, or to another channel). A channel whose unit is unknown is skipped, unless it is a
    canonical channel or mapped by ``cmap`` (then :func:`rptcal.io.tables.read_table` reports
    the unit).
    """
    mapped = {split_unit(raw)[0] for raw in (cmap or {}).values()} | set((cmap or {}).values())

    def skip(name: str, unit: str) -> str | None:
        if unit and not is_known_unit(unit) and channel_si(name) is None and name not in mapped:
            return f"unknown unit '{unit}'"
        return None

    result = read_mdf_columns(source, rate=rate, skip=skip)
    skipped.extend(result.skipped)
    columns = result.columns
    if not (cmap and TIME in cmap):
        named_t = [c for c in columns if c != result.time_name and split_unit(c)[0] == TIME]
        if named_t:
            raise InputError(f"{source}: channel '{named_t[0]}' is named like the time base "
                             f"'{TIME}' (the time master '{split_unit(result.time_name)[0]}'); "
                             f"map '{TIME}' to one of them in a channel map")
        columns = {(TIME if c == result.time_name else c): v for c, v in columns.items()}
    return columns
