"""The table formats (SPEC §3.1): one module per format, each giving raw columns or a frame.

:mod:`~rptcal.io.formats.text` (CSV and other text), :mod:`~rptcal.io.formats.parquet`,
:mod:`~rptcal.io.formats.hdf5`, :mod:`~rptcal.io.formats.mat` (MATLAB v5 and v7.3) and
:mod:`~rptcal.io.formats.mdf` (ASAM MDF, through :mod:`rptcal.io.mdf`). Names, units and cell
conversion, common to them all, are :mod:`rptcal.io.columns`; the facade is
:mod:`rptcal.io.tables`.
"""

from __future__ import annotations

# the suffixes without importing the readers (and pandas, h5py): rptcal.io.suffixes
from rptcal.io.suffixes import (
    ALL_SUFFIXES,
    HDF5_SUFFIXES,
    MAT_SUFFIXES,
    MDF_SUFFIXES,
    PARQUET_SUFFIXES,
    TEXT_SUFFIXES,
)

__all__ = ["TEXT_SUFFIXES", "PARQUET_SUFFIXES", "HDF5_SUFFIXES", "MAT_SUFFIXES", "MDF_SUFFIXES",
           "ALL_SUFFIXES"]
