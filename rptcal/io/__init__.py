"""File formats and logger channel names: the only package that knows them (docs/architecture.md).

The readers and writers most callers need are re-exported here; the lead's ``hdf5tree`` and
``fragment`` modules are imported from their own modules.
"""

from __future__ import annotations

from rptcal.io.atomic import atomic_write, atomic_write_bytes, atomic_write_text, ensure_can_write
from rptcal.io.channels import ChannelMap, apply_channel_map, load_channel_map
from rptcal.io.logs import RigLog, read_log
from rptcal.io.tables import bool_column, numeric_column, read_table, write_table
from rptcal.io.units import split_unit, to_si, unit_factor

__all__ = [
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "ensure_can_write",
    "ChannelMap",
    "apply_channel_map",
    "load_channel_map",
    "RigLog",
    "read_log",
    "bool_column",
    "numeric_column",
    "read_table",
    "write_table",
    "split_unit",
    "to_si",
    "unit_factor",
]
