"""TableSet: all C_h, η tables of a fragment or bundle (SPEC §4.1; their groups, SPEC §5, are
read and written by :mod:`rptcal.bundle.layout`).

Per mode and runner the group ``/tables/<mode>/<runner>`` holds the breakpoints ``zeta`` (the ζ
lines, strictly increasing) and ``lambda`` (one λ grid common to every line), the values ``Ch``
and ``eta`` of shape (n_zeta, n_lambda), NaN outside the λ range of a line, and the stability
limits ``lambda_min``, ``lambda_max`` (n_zeta), the λ range of each line; its attributes are the
build statistics (``n_runs``, ``fit_rmse_Ch``…). A mode may also carry its four-quadrant tables
(``table_set[mode].four_quadrant``, :mod:`rptcal.tables.four_quadrant`; the subgroups
``/tables/<mode>/<runner>/four_quadrant`` of schema 1.1), None when the set has none.
"""

from __future__ import annotations

from collections.abc import Mapping

from rptcal.conventions import MODES
from rptcal.errors import BundleError, InputError
from rptcal.io.hdf5tree import Node, Tree
from rptcal.tables.lookup import QUANTITIES, ModeTables, RunnerTables, Table2D

__all__ = ["TableSet", "TABLE_DATASETS"]

#: The datasets of a table group
TABLE_DATASETS = ("lambda", "zeta", "Ch", "eta", "lambda_min", "lambda_max")


class TableSet(Mapping):
    """All C_h, η tables of a fragment or bundle: ``table_set[mode].runner1.Ch`` …

    A read-only mapping mode → :class:`ModeTables` holding the modes present.

    Parameters
    ----------
    modes : mapping
        mode → ModeTables.
    """

    def __init__(self, modes: Mapping[str, ModeTables]) -> None:
        for mode in modes:
            if mode not in MODES:
                raise InputError(f"table set: unknown mode {mode!r} (expected pump or turbine)")
        self._modes = {m: modes[m] for m in MODES if m in modes}

    def __getitem__(self, mode: str) -> ModeTables:
        try:
            return self._modes[mode]
        except KeyError:
            have = ", ".join(self._modes) or "none"
            raise KeyError(f"no {mode!r} tables (modes: {have})") from None

    def __iter__(self):
        return iter(self._modes)

    def __len__(self) -> int:
        return len(self._modes)

    def table(self, mode: str, runner: int | str, quantity: str) -> Table2D:
        """One table, e.g. ``table("pump", 1, "Ch")``."""
        return self[mode].runner(runner)[quantity]

    @classmethod
    def from_fragment_tree(cls, groups: Mapping[str, Node], *, source: str = "") -> TableSet:
        """Deprecated alias of :func:`rptcal.bundle.layout.read_tables` (the layout knows the
        groups)."""
        from rptcal.bundle.layout import read_tables

        return read_tables(groups, source=source)

    def to_tree(self) -> Tree:
        """Deprecated alias of :func:`rptcal.bundle.layout.write_tables`."""
        from rptcal.bundle.layout import write_tables

        return write_tables(self)

    def __repr__(self) -> str:
        return f"TableSet({', '.join(self._modes) or 'empty'})"


def _runner_tables(node: Node, path: str, name: str, where: str) -> RunnerTables:
    """The lookup objects of one table group (``name``: ``"<mode> <runner>"``)."""
    lacking = [n for n in TABLE_DATASETS if n not in node.datasets]
    if lacking:
        raise BundleError(f"{where}: {path} lacks the dataset(s) {', '.join(lacking)}")
    ds = node.datasets
    try:
        tabs = [Table2D(ds["lambda"], ds["zeta"], ds[q], ds["lambda_min"], ds["lambda_max"],
                        name=f"{name} {q}") for q in QUANTITIES]
    except InputError as exc:
        raise BundleError(f"{where}: {path}: {exc}") from None
    return RunnerTables(tabs[0], tabs[1], attrs=node.attrs)
