"""What ``rptcal.bundle_inspect``, ``bundle_validate`` and ``bundle_diff`` return.

Each result is a read-only mapping over the summary the function returned before (the ``--json``
of ``rptcal bundle inspect|validate|diff``: ``r["groups"]``, ``dict(r)``, ``json.dumps(dict(r))``
as before) with :meth:`to_frame`, a pandas DataFrame of what the summary lists:

* :class:`InspectResult` — one row per numeric parameter of the bundle (the rig and every stage
  group): ``group``, ``parameter``, ``value``, ``uncertainty`` (NaN where none is stored),
  ``unit``;
* :class:`ValidationResult` — one row per finding: ``kind`` (``error``, ``warning``,
  ``missing``: an absent stage group, ``unresolved``) and ``message``; ``bool(result)`` is
  whether the bundle is valid;
* :class:`DiffResult` — one row per change: ``kind`` (``parameter``, ``table``, ``added``,
  ``removed``), ``group``, ``name``, ``old``, ``new``, ``abs_change``, ``rel_change``, ``unit``
  (for a table ``old`` and ``new`` are the elements of its largest change).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rptcal.commands.results import SummaryResult

__all__ = ["InspectResult", "ValidationResult", "DiffResult"]


def _unit(name: str) -> str:
    from rptcal.units import unit_of

    return unit_of(name) or ""


def _real(value: Any) -> float | None:
    """A number of a summary as a float; None for anything else (text, flags, lists)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


def _frame(rows: list[dict[str, Any]], columns: tuple[str, ...]):
    import pandas as pd

    return pd.DataFrame(rows, columns=list(columns))


@dataclass(eq=False, repr=False)
class InspectResult(SummaryResult):
    """The result of :func:`rptcal.bundle_inspect` (:func:`rptcal.bundle.inspect`).

    Parameters
    ----------
    summary : dict
        ``path``, ``name``, ``version``, the hashes, ``rig``, ``groups`` (parameters and
        datasets per group), ``groups_missing``, ``unresolved``, ``provenance`` …
    """

    summary: dict[str, Any]

    def to_frame(self):
        """One row per numeric parameter: ``group``, ``parameter``, ``value``, ``uncertainty``,
        ``unit`` (module notes).

        Returns
        -------
        pandas.DataFrame
        """
        from rptcal.bundle.layout import rig_group

        rows = []

        def add(group: str, name: str, value: Any) -> None:
            if isinstance(value, dict) and "value" in value:
                v, u = _real(value["value"]), _real(value.get("std"))
            else:
                v, u = _real(value), None
            if v is not None:
                rows.append({"group": group, "parameter": name, "value": v,
                             "uncertainty": math.nan if u is None else u, "unit": _unit(name)})

        for section, values in (self.summary.get("rig") or {}).items():
            for name, value in values.items():
                if isinstance(value, dict) and "value" not in value:   # minor_losses: k [-]
                    for key, k in value.items():
                        add(rig_group(section), f"{name}.{key}", k)
                else:
                    add(rig_group(section), name, value)
        for group, entry in self.summary.get("groups", {}).items():
            for name, value in entry.get("parameters", {}).items():
                add(group, name, value)
        return _frame(rows, ("group", "parameter", "value", "uncertainty", "unit"))


@dataclass(eq=False, repr=False)
class ValidationResult(SummaryResult):
    """The result of :func:`rptcal.bundle_validate`; true when the bundle is valid.

    Parameters
    ----------
    summary : dict
        ``valid``, ``error``, ``errors``, ``warnings``, ``groups_present``, ``groups_missing``,
        ``unresolved`` … (:func:`rptcal.bundle.validate`; ``chain`` with ``chain=True``).
    """

    summary: dict[str, Any]

    def __bool__(self) -> bool:
        return bool(self.summary.get("valid"))

    def to_frame(self):
        """One row per finding: ``kind`` and ``message`` (module notes).

        Returns
        -------
        pandas.DataFrame
        """
        rows = [{"kind": kind, "message": str(m)}
                for kind, key in (("error", "errors"), ("warning", "warnings"),
                                  ("missing", "groups_missing"), ("unresolved", "unresolved"))
                for m in self.summary.get(key) or []]
        return _frame(rows, ("kind", "message"))


@dataclass(eq=False, repr=False)
class DiffResult(SummaryResult):
    """The result of :func:`rptcal.bundle_diff` (:func:`rptcal.bundle.diff`).

    Parameters
    ----------
    summary : dict
        ``a``, ``b``, ``identical``, ``same_content``, ``bundle``, ``parameters``, ``tables``,
        ``added``, ``removed``, ``provenance``.
    """

    summary: dict[str, Any]

    def to_frame(self):
        """One row per change: ``kind``, ``group``, ``name``, ``old``, ``new``, ``abs_change``,
        ``rel_change``, ``unit`` (module notes).

        Returns
        -------
        pandas.DataFrame
        """
        nan = math.nan
        rows = []
        for p in self.summary.get("parameters", []):
            old, new = p.get("old"), p.get("new")
            rows.append({"kind": "parameter", "group": p["group"], "name": p["name"],
                         "old": old, "new": new, "abs_change": p.get("abs_change", nan),
                         "rel_change": p.get("rel_change", nan), "unit": _unit(p["name"])})
        for t in self.summary.get("tables", []):
            rows.append({"kind": "table", "group": t["group"], "name": t["name"],
                         "old": t.get("old"), "new": t.get("new"),
                         "abs_change": t.get("max_abs_change", nan),
                         "rel_change": t.get("rel_change", nan), "unit": _unit(t["name"])})
        for kind in ("added", "removed"):
            for item in self.summary.get(kind, []):
                rows.append({"kind": kind, "group": "", "name": str(item), "old": None,
                             "new": None, "abs_change": nan, "rel_change": nan, "unit": ""})
        frame = _frame(rows, ("kind", "group", "name", "old", "new", "abs_change", "rel_change",
                              "unit"))
        for c in ("abs_change", "rel_change"):
            frame[c] = frame[c].astype(float)
        return frame
