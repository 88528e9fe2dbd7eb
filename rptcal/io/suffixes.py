"""The file suffixes of each table format (SPEC §3.1), in a module that imports nothing heavy.

The format modules (:mod:`rptcal.io.formats`) and the commands that check an output's suffix
take them from here, so that checking a suffix does not import pandas or h5py.
"""

from __future__ import annotations

__all__ = ["TEXT_SUFFIXES", "PARQUET_SUFFIXES", "HDF5_SUFFIXES", "MAT_SUFFIXES", "MDF_SUFFIXES",
           "ALL_SUFFIXES"]

TEXT_SUFFIXES = (".csv", ".txt", ".tsv")
PARQUET_SUFFIXES = (".parquet", ".pq")
HDF5_SUFFIXES = (".h5", ".hdf5", ".hdf")
MAT_SUFFIXES = (".mat",)
MDF_SUFFIXES = (".mf4", ".mdf")
ALL_SUFFIXES = TEXT_SUFFIXES + PARQUET_SUFFIXES + HDF5_SUFFIXES + MAT_SUFFIXES + MDF_SUFFIXES
