"""The sweep table (SPEC §7.3): one row per run, the measures flattened to dotted columns."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["flatten_summary", "rows_frame"]


def flatten_summary(obj: Any, prefix: str = "") -> dict[str, Any]:
    """The numeric leaves of a summary, keyed by dotted paths (lists: ``name[1]``, 1-based).

    Parameters
    ----------
    obj : dict, list or scalar
        The ``emulate --json`` summary (or a part of it).
    prefix : str
        Key of ``obj`` itself.

    Returns
    -------
    dict
        ``{path: float, int or bool}``; strings and None are left out.
    """
    out: dict[str, Any] = {}
    if isinstance(obj, Mapping):
        for k, v in obj.items():
            out.update(flatten_summary(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(obj, (list, tuple, np.ndarray)):
        for i, v in enumerate(list(obj), start=1):
            out.update(flatten_summary(v, f"{prefix}[{i}]"))
    elif isinstance(obj, (bool, np.bool_)):
        out[prefix] = bool(obj)
    elif isinstance(obj, numbers.Integral):
        out[prefix] = int(obj)
    elif isinstance(obj, numbers.Real):
        out[prefix] = float(obj)
    return out


def rows_frame(rows: Sequence[Mapping[str, Any]]):
    """The sweep table: one row per run, the input columns first, then ``status``, ``error``
    and the measures in order of first appearance (a measure a run lacks is NaN).

    Parameters
    ----------
    rows : sequence of dict
        The rows of :func:`run_sweep`.

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    columns: dict[str, None] = {}
    for r in rows:
        for k in r:
            if k in ("status", "error"):
                continue
            columns.setdefault(k, None)
    first = list(rows[0]) if rows else []
    inputs = first[:first.index("status")] if "status" in first else first
    rest = [c for c in columns if c not in inputs]
    frame = pd.DataFrame.from_records(list(rows), columns=inputs + ["status", "error"] + rest)
    for c in rest:
        if frame[c].dtype == object:       # bools with gaps (failed rows): keep them numeric
            frame[c] = pd.to_numeric(frame[c].map(lambda v: math.nan if v is None else v),
                                     errors="coerce")
    return frame
