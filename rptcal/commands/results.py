"""What the stage functions return: result objects that are also the summary dicts of before.

``rptcal.fit_friction``, ``rptcal.identify_inertia`` and ``rptcal.calibrate_dtc`` return a
:class:`FrictionResult`, :class:`InertiaResult` or :class:`DtcResult` (after python-control's
``TimeResponseData`` and :class:`rptcal.runtime.run.Run`):

* it is a read-only :class:`~collections.abc.Mapping` over the ``--json`` summary, as the dict
  returned before: ``r["runner1"]["alpha"]``, ``r.keys()``, ``dict(r)``,
  ``json.dumps(dict(r))``, ``r == {...}``;
* :meth:`~StageResult.to_frame`: the identified parameters as a pandas DataFrame, one row per
  drivetrain (and machine), uncertainties beside the values, the units in ``frame.attrs["units"]``
  (``long=True``: one row per parameter with ``value``, ``uncertainty`` and ``unit`` columns);
* :meth:`~StageResult.plot`: the stage's figure, the one ``--plot`` writes (or its panels drawn
  into the caller's axes);
* :meth:`~StageResult.save`: the fragment, with the checks of ``output=`` (never over an input,
  never a bundle version, the HDF5 suffix, no overwrite without ``force``).

The stage functions build the fragment in memory whether or not ``output`` is given, so
``save(path)`` writes the fragment that ``output=path`` would have written (only ``created`` and
the provenance's ``fragment`` column, the file's name, can differ).
"""

from __future__ import annotations

import math
import os
from abc import abstractmethod
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rptcal.commands.outputs import PLOT, FigureRule, check_outputs, figure_format
from rptcal.console import info
from rptcal.io.fragment import Fragment

__all__ = ["SummaryResult", "StageResult", "FrictionResult", "InertiaResult", "DtcResult",
           "check_stage_outputs", "write_stage_outputs"]


def _unit(column: str) -> str | None:
    from rptcal.units import unit_of

    return {"offset": "N·m", "offset_std": "N·m"}.get(column) or unit_of(column)


def _number(value: Any) -> float:
    """A summary value as a float (None: NaN)."""
    return math.nan if value is None else float(value)


class SummaryResult(Mapping):
    """A read-only mapping over ``self.summary`` with :meth:`to_frame`.

    Subclasses give ``summary``, the rows of the frame (:meth:`_rows`), the uncertainty column of
    each value column (:attr:`_UNCERTAINTY`) and the columns that identify a row
    (:attr:`_KEYS`).
    """

    summary: dict[str, Any]
    _KEYS: tuple[str, ...] = ()
    _UNCERTAINTY: dict[str, str] = {}

    def __getitem__(self, key: str) -> Any:
        return self.summary[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.summary)

    def __len__(self) -> int:
        return len(self.summary)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(map(str, self.summary))})"

    def _rows(self) -> list[dict[str, Any]]:
        """The rows of :meth:`to_frame`; each stage's result defines them (the bundle results
        override :meth:`to_frame` itself)."""
        raise TypeError(f"{type(self).__name__} has no table of parameters")

    def to_frame(self, long: bool = False):
        """The result as a pandas DataFrame.

        Parameters
        ----------
        long : bool
            ``False``: one row per item, the values and their uncertainties as columns, the unit
            of each numeric column in ``frame.attrs["units"]``. ``True``: one row per item and
            parameter, with the columns ``parameter``, ``value``, ``uncertainty`` (NaN where
            none is known) and ``unit``.

        Returns
        -------
        pandas.DataFrame
        """
        import pandas as pd

        rows = self._rows()
        wide = pd.DataFrame(rows, columns=list(rows[0]) if rows else list(self._KEYS))
        units = {c: u for c in wide.columns
                 if c not in self._KEYS and pd.api.types.is_numeric_dtype(wide[c].dtype)
                 and (u := _unit(c)) is not None}
        if not long:
            wide.attrs["units"] = units
            return wide
        stds = set(self._UNCERTAINTY.values())
        out = []   # a NaN value is a parameter that does not apply (J of the hydraulic setup)
        for row in rows:
            keys = {k: row[k] for k in self._KEYS if k in row}
            for name, value in row.items():
                if name in keys or name in stds or not isinstance(value, (int, float)) \
                        or isinstance(value, bool) or math.isnan(value):
                    continue
                u = self._UNCERTAINTY.get(name)
                out.append({**keys, "parameter": name, "value": float(value),
                            "uncertainty": _number(row.get(u)) if u else math.nan,
                            "unit": units.get(name, "")})
        return pd.DataFrame(out, columns=[*self._KEYS, "parameter", "value", "uncertainty",
                                          "unit"])


# --- the outputs of a stage -------------------------------------------------------------------

def check_stage_outputs(output: str | os.PathLike | None, plot: str | os.PathLike | None,
                        force: bool, inputs: Sequence[str | os.PathLike], *,
                        figure: FigureRule = PLOT) -> tuple[Path | None, Path | None, str | None]:
    """:func:`rptcal.commands.outputs.check_outputs` of a stage whose fragment is optional.

    Returns
    -------
    tuple
        ``(fragment or None, figure or None, figure format or None)``.
    """
    if output is not None:
        return check_outputs(output, plot, force, inputs, fragment=True, figure=figure)
    if plot is None:
        return None, None, None
    plot_path, _, _ = check_outputs(plot, None, force, inputs)
    return None, plot_path, figure_format(plot_path, figure)


def write_stage_outputs(out_path: Path | None, fragment: Fragment, plot_path: Path | None,
                        figure_bytes: bytes | None, *, force: bool, say: bool = True) -> None:
    """Write the fragment (when there is an output) and then the figure (rendered beforehand),
    atomically; with ``say``, an info line per file."""
    from rptcal.io.fragment import write_fragment
    from rptcal.report.figure_file import write_figure

    if out_path is not None:
        write_fragment(out_path, fragment, force=force)
        if say:
            info(f"wrote {out_path}")
    if figure_bytes is not None and plot_path is not None:
        write_figure(figure_bytes, plot_path, force=force)
        if say:
            info(f"wrote {plot_path}")


@dataclass(eq=False, repr=False)
class StageResult(SummaryResult):
    """The result of a stage: its summary, its fragment and what its figure is drawn from.

    Parameters
    ----------
    summary : dict
        The ``--json`` summary (the dict the stage function returned before).
    fragment : Fragment
        The fragment (written to ``output`` if one was given).
    inputs : list of Path
        The stage's input files (no output may be one of them).
    output : Path or None
        Where the fragment was written; None when not.
    """

    summary: dict[str, Any]
    fragment: Fragment
    inputs: list[Path] = field(default_factory=list)
    output: Path | None = None
    _KEYS = ("runner",)

    def _node(self, group: str):
        return self.fragment.groups.get(group)

    # -- the fragment ------------------------------------------------------------------------

    def save(self, path: str | os.PathLike, *, force: bool = False) -> Path:
        """Write the fragment (HDF5) atomically, with the checks of the stage's ``output=``.

        Parameters
        ----------
        path : path
            ``.h5`` or ``.hdf5``; never one of the stage's inputs nor a bundle version.
        force : bool
            Replace an existing file.

        Returns
        -------
        Path

        Raises
        ------
        InputError, OutputExistsError
            As ``output=`` of the stage.
        """
        out, _, _ = check_outputs(path, None, force, self.inputs, fragment=True)
        write_stage_outputs(out, self.fragment, None, None, force=force)
        return out

    # -- the figure --------------------------------------------------------------------------

    @property
    @abstractmethod
    def panels(self) -> int:
        """How many axes :meth:`plot` draws into (``ax=``)."""

    @abstractmethod
    def _figure(self):
        """A new figure of the stage, the one ``--plot`` writes."""

    @abstractmethod
    def _draw(self, axes: list) -> None:
        """Draw the stage's panels into ``axes`` (:attr:`panels` of them)."""

    def plot(self, ax=None):
        """The stage's figure (the one ``plot=`` / ``--plot`` writes).

        Parameters
        ----------
        ax : matplotlib.axes.Axes or sequence of Axes, optional
            Draw the figure's panels into these instead (:attr:`panels` of them, in the
            figure's order).

        Returns
        -------
        matplotlib.figure.Figure
            The new figure, or the figure of the first of ``ax``.

        Raises
        ------
        ValueError
            ``ax`` holds another number of axes than :attr:`panels`.
        """
        if ax is None:
            return self._figure()
        axes = list(np.ravel(np.asarray(ax, dtype=object)))
        if len(axes) != self.panels:
            raise ValueError(f"{type(self).__name__}.plot: the figure has {self.panels} "
                             f"panel(s), got {len(axes)} axes")
        self._draw(axes)
        return axes[0].figure


# --- friction ---------------------------------------------------------------------------------

_FRICTION_COLUMNS = ("alpha", "alpha_std", "beta", "beta_std", "n_plateaus", "rmse")


@dataclass(eq=False, repr=False)
class FrictionResult(StageResult):
    """The result of :func:`rptcal.fit_friction` (eq. 10, Fig. 6).

    Parameters
    ----------
    setup : str
        ``hydraulic`` or ``emulator``.
    series : list of dict
        The figure's series (keyword arguments of
        :class:`~rptcal.report.friction_plot.FrictionSeries`).
    """

    setup: str = "hydraulic"
    series: list[dict[str, Any]] = field(default_factory=list)
    _KEYS = ("setup", "runner", "component")
    _UNCERTAINTY = {"alpha": "alpha_std", "beta": "beta_std", "offset": "offset_std",
                    "J": "J_std"}

    def _rows(self) -> list[dict[str, Any]]:
        from rptcal.bundle.layout import friction_group

        rows = []
        for name, entry in self.summary.items():
            r = int(name.removeprefix("runner"))
            attrs = getattr(self._node(friction_group(self.setup, name)), "attrs", {})
            if self.setup == "hydraulic":
                parts = [("drivetrain", entry, "")]
            elif entry.get("component") == "im+pmsm":
                parts = [("drivetrain", entry, None), ("im", entry["im"], "_im"),
                         ("pmsm", entry["pmsm"], "_pmsm")]
            else:
                parts = [(entry["component"], entry, f"_{entry['component']}")]
            for component, values, suffix in parts:
                row = {"setup": self.setup, "runner": r, "component": component}
                row.update({k: _number(values.get(k)) for k in _FRICTION_COLUMNS})
                known = suffix is not None
                row["offset"] = _number(attrs.get(f"offset{suffix}")) if known else math.nan
                row["offset_std"] = _number(attrs.get(f"offset{suffix}_std")) if known \
                    else math.nan
                row["offset_source"] = str(attrs.get(f"offset{suffix}_source", "")) if known \
                    else ""
                row["J"] = _number(attrs.get(f"J{suffix}")) if suffix else math.nan
                row["J_std"] = _number(attrs.get(f"J{suffix}_std")) if suffix else math.nan
                rows.append(row)
        return rows

    def _friction_series(self):
        from rptcal.report.friction_plot import FrictionSeries

        return [FrictionSeries(**kw) for kw in self.series]

    @property
    def panels(self) -> int:
        from rptcal.report.stage_panels import friction_panels

        return len(friction_panels(self._friction_series()))

    def _figure(self):
        from rptcal.report.friction_plot import friction_figure

        return friction_figure(self._friction_series(),
                               title=f"Friction characterisation, {self.setup} setup")

    def _draw(self, axes: list) -> None:
        from rptcal.report.stage_panels import draw_friction

        draw_friction(axes, self._friction_series())


# --- inertia ----------------------------------------------------------------------------------

@dataclass(eq=False, repr=False)
class InertiaResult(StageResult):
    """The result of :func:`rptcal.identify_inertia` (eq. 11, §4.1).

    Parameters
    ----------
    setup : str
        ``hydraulic`` or ``emulator``.
    coastdowns : list of (str, Coastdown)
        The analysed coast-downs with their labels, for the figure.
    """

    setup: str = "hydraulic"
    coastdowns: list[tuple[str, Any]] = field(default_factory=list)
    _KEYS = ("setup", "runner", "method")
    _UNCERTAINTY = {"J": "J_u", "J_fit": "J_fit_u", "J_steps": "J_steps_u"}

    def _rows(self) -> list[dict[str, Any]]:
        from rptcal.bundle.layout import inertia_group

        rows = []
        for name, entry in self.summary.items():
            r = int(name.removeprefix("runner"))
            attrs = getattr(self._node(inertia_group(self.setup, r)), "attrs", {})
            rows.append({"setup": self.setup, "runner": r, "method": entry.get("method", ""),
                         "J": _number(entry.get("J")), "J_u": _number(entry.get("J_u")),
                         "J_std": _number(entry.get("J_std")),
                         "n_tests": int(entry.get("n_tests", 0)),
                         "J_fit": _number(entry.get("J_fit")),
                         "J_fit_u": _number(attrs.get("J_fit_u")),
                         "J_steps": _number(entry.get("J_steps")),
                         "J_steps_u": _number(entry.get("J_steps_u")),
                         "n_steps": int(entry.get("n_steps", 0) or 0),
                         "omega_end": _number(attrs.get("omega_end"))})
        return rows

    def _series(self):
        from rptcal.report.friction_plot import CoastdownSeries

        return [CoastdownSeries(label, cd.t_plot, cd.omega_plot, cd.t_model, cd.omega_model,
                                cd.omega_model_fit, cd.T0, cd.T, cd.J, cd.J_fit)
                for label, cd in self.coastdowns]

    @property
    def panels(self) -> int:
        return len(self.coastdowns)

    def _figure(self):
        from rptcal.report.friction_plot import coastdown_figure

        return coastdown_figure(self._series(), title=f"Coast-downs, {self.setup} setup")

    def _draw(self, axes: list) -> None:
        from rptcal.report.stage_panels import draw_coastdowns

        draw_coastdowns(axes, self._series())


# --- DTC ------------------------------------------------------------------------------------

@dataclass(eq=False, repr=False)
class DtcResult(StageResult):
    """The result of :func:`rptcal.calibrate_dtc` (§4.2, Fig. 8, 10).

    Parameters
    ----------
    reference : str
        ``shaft`` or ``airgap``.
    fits : dict of int to DTCFit
        The calibration of each drivetrain.
    """

    reference: str = "shaft"
    fits: dict[int, Any] = field(default_factory=dict)
    _KEYS = ("runner", "reference")
    _UNCERTAINTY = {"drive_lag": "drive_lag_std"}

    def _rows(self) -> list[dict[str, Any]]:
        rows = []
        for r, fit in sorted(self.fits.items()):
            entry = self.summary.get(f"runner{r}", {})
            rows.append({"runner": r, "reference": self.reference,
                         "raw_rmse": _number(entry.get("raw_rmse")),
                         "calibrated_rmse": _number(entry.get("calibrated_rmse")),
                         "drive_lag": _number(entry.get("drive_lag")),
                         "drive_lag_std": _number(entry.get("drive_lag_std")),
                         "J_im_steps": _number(entry.get("J_im_steps")),
                         "omega_min": fit.omega_range[0], "omega_max": fit.omega_range[1],
                         "tau_min": fit.tau_range[0], "tau_max": fit.tau_range[1],
                         "n_segments": len(fit.segments)})
        return rows

    def _named(self) -> dict[str, Any]:
        return {f"runner{r}": f for r, f in self.fits.items()}

    @property
    def panels(self) -> int:
        from rptcal.report.stage_panels import DTC_PANELS

        return DTC_PANELS * len(self.fits)

    def _figure(self):
        from rptcal.report.dtc_plot import plot_dtc_summary

        return plot_dtc_summary(self._named())

    def _draw(self, axes: list) -> None:
        from rptcal.report.stage_panels import draw_dtc

        draw_dtc(axes, self._named())
