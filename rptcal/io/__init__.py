"""File formats and logger channel names: the only package that knows them (docs/architecture.md).

The readers and writers most callers need are available here (``from rptcal.io import
read_table``); the lead's ``hdf5tree`` and ``fragment`` modules are imported from their own
modules. They are imported when first asked for, so that a module that needs only
:mod:`rptcal.io.config` (a scenario or rig file) does not import pandas and h5py.
"""

from __future__ import annotations

from rptcal.lazy import lazy_exports

#: name → the module that defines it.
_EXPORTS = {
    "atomic_write": "rptcal.io.atomic",
    "atomic_write_bytes": "rptcal.io.atomic",
    "atomic_write_text": "rptcal.io.atomic",
    "ensure_can_write": "rptcal.io.atomic",
    "ChannelMap": "rptcal.io.channels",
    "apply_channel_map": "rptcal.io.channels",
    "load_channel_map": "rptcal.io.channels",
    "RigLog": "rptcal.io.logs",
    "read_log": "rptcal.io.logs",
    "bool_column": "rptcal.io.tables",
    "numeric_column": "rptcal.io.tables",
    "read_table": "rptcal.io.tables",
    "write_table": "rptcal.io.tables",
    "split_unit": "rptcal.io.units",
    "to_si": "rptcal.io.units",
    "unit_factor": "rptcal.io.units",
}

__all__ = list(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, lambda: globals())
