"""Figure of the C_h and η tables: the analogue of the paper's Fig. 4.

C_h and η against λ for each runner, one line per ζ (colour map over ζ), the measured runs as
markers in the colour of their ζ (or, from a bundle, each line's own points), the stability limits
(the ends of the lines) as black triangles; one column per mode, four rows (C_h1, C_h2, η1, η2). The
functions take lookup objects and arrays and return a matplotlib :class:`~matplotlib.figure.Figure`
(created without pyplot, so no global backend state is touched); the caller saves it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from rptcal.tables import MODES, Table2D, TableSet

__all__ = ["plot_tables", "plot_table_lines", "line_points"]

_ROWS = (("Ch", 1), ("Ch", 2), ("eta", 1), ("eta", 2))
_YLABEL = {"Ch": "$C_{{h{i}}}$ [-]", "eta": "$\\eta_{{{i}}}$ [-]"}


def _measured_arrays(measured: Any) -> dict[str, np.ndarray] | None:
    if measured is None:
        return None
    if hasattr(measured, "as_dict"):
        return {k: np.asarray(v, dtype=float) for k, v in measured.as_dict().items()}
    return {k: np.asarray(v, dtype=float) for k, v in dict(measured).items()}


def line_points(x, y, *, rtol: float = 1e-6) -> np.ndarray:
    """Indices of the points a piecewise-linear line was built from: its ends and its bends.

    A table's λ breakpoints are the union of every ζ line's own points; on one line, the
    breakpoints of other lines lie on its straight segments. The points where the slope changes
    (and the two ends) are the line's own points, e.g. its CFD runs (a run exactly on the
    straight line between its neighbours cannot be told apart and is not returned).

    Parameters
    ----------
    x, y : array_like
        The line (finite samples, ``x`` increasing).
    rtol : float
        Relative tolerance of a slope change, against the line's value range.

    Returns
    -------
    numpy.ndarray
        Indices into ``x``.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.size <= 2:
        return np.arange(x.size)
    slope = np.diff(y) / np.diff(x)
    scale = max(float(np.ptp(y)), 1e-12) / max(float(np.ptp(x)), 1e-12)
    bend = np.abs(np.diff(slope)) > rtol * max(scale, 1e-12) * 10.0
    return np.concatenate([[0], np.flatnonzero(bend) + 1, [x.size - 1]])


def plot_table_lines(ax, table: Table2D, *, norm: Normalize, cmap: str = "viridis",
                     measured_lambda=None, measured_value=None, measured_zeta=None,
                     points: bool = False, limits: bool = False) -> None:
    """Draw one table on an axis: one line per ζ, and the measured runs as markers.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Target axis.
    table : Table2D
        The table (λ on the x axis).
    norm : matplotlib.colors.Normalize
        ζ → colour scale [-].
    cmap : str
        Colour map name.
    measured_lambda, measured_value, measured_zeta : array_like, optional
        Measured runs: λ of this runner [-], the tabulated quantity [-] and ζ [-].
    points : bool
        Mark each line's own points (its ends and bends, :func:`line_points`): the CFD runs
        the table was built from, where the runs themselves are not at hand.
    limits : bool
        Draw the stability limits: the ends of every ζ line (``lambda_min``, ``lambda_max``)
        as black triangles, joined across ζ by a dashed grey line.
    """
    colours = colormaps[cmap]
    x = table.lambda_
    lo_pts, hi_pts = [], []
    for j, z in enumerate(table.zeta):
        y = table.values[j]
        ok = np.isfinite(y)
        ax.plot(x[ok], y[ok], color=colours(norm(z)), lw=1.2)
        if not np.any(ok):
            continue
        xs, ys = x[ok], y[ok]
        if points:
            k = line_points(xs, ys)
            ax.plot(xs[k], ys[k], "o", ms=3.0, color=colours(norm(z)), mec="k", mew=0.3,
                    zorder=3)
        lmin = table.lambda_min[j] if table.lambda_min is not None else xs[0]
        lmax = table.lambda_max[j] if table.lambda_max is not None else xs[-1]
        lo_pts.append((float(lmin), float(np.interp(lmin, xs, ys))))
        hi_pts.append((float(lmax), float(np.interp(lmax, xs, ys))))
    if limits and lo_pts:
        for pts, marker in ((lo_pts, ">"), (hi_pts, "<")):
            a = np.array(pts)
            ax.plot(a[:, 0], a[:, 1], ls="--", color="0.45", lw=0.8, zorder=2)
            ax.plot(a[:, 0], a[:, 1], marker, ms=4.0, color="k", ls="none", zorder=4)
    if measured_lambda is not None and measured_value is not None:
        lam = np.asarray(measured_lambda, dtype=float)
        val = np.asarray(measured_value, dtype=float)
        zz = np.asarray(measured_zeta, dtype=float) if measured_zeta is not None else None
        ax.scatter(lam, val, s=10, c=None if zz is None else colours(norm(zz)),
                   edgecolors="k", linewidths=0.3, zorder=3)
    ax.grid(True, lw=0.3, alpha=0.5)


def plot_tables(tables: TableSet, measured: Mapping[str, Any] | None = None, *,
                cmap: str = "viridis", title: str | None = None, points: bool = False,
                limits: bool = True) -> Figure:
    """The Fig. 4 analogue: C_h and η against λ_i per runner, one line per ζ, per mode.

    Parameters
    ----------
    tables : TableSet
        The tables (one column of panels per mode present).
    measured : mapping, optional
        mode → measured runs, an :class:`~rptcal.tables.OperatingPoints` or a mapping with the
        arrays ``lambda1, lambda2, zeta, Ch1, Ch2, eta1, eta2`` [-], drawn as markers.
    cmap : str
        Colour map of ζ.
    title : str, optional
        Figure title.
    points : bool
        Mark each ζ line's own points (ends and bends) where ``measured`` is not given.
    limits : bool
        Draw the stability limits (the ends of the ζ lines, joined across ζ).

    Returns
    -------
    matplotlib.figure.Figure
        Four rows (C_h1, C_h2, η1, η2) × one column per mode, with a ζ colour bar per mode.
    """
    modes = [m for m in MODES if m in tables]
    ncol = max(len(modes), 1)
    fig = Figure(figsize=(5.2 * ncol, 11.0), layout="constrained")
    axes = fig.subplots(len(_ROWS), ncol, squeeze=False)
    for c, mode in enumerate(modes):
        mt = tables[mode]
        zeta = mt.runner1.Ch.zeta
        norm = Normalize(vmin=float(zeta[0]), vmax=float(zeta[-1]))
        meas = _measured_arrays(measured.get(mode)) if measured else None
        for r, (quantity, runner) in enumerate(_ROWS):
            ax = axes[r, c]
            table = mt.runner(runner)[quantity]
            kwargs: dict[str, Any] = {"points": points and meas is None, "limits": limits}
            if meas is not None:
                kwargs |= {"measured_lambda": meas[f"lambda{runner}"],
                           "measured_value": meas[f"{quantity}{runner}"],
                           "measured_zeta": meas["zeta"]}
            plot_table_lines(ax, table, norm=norm, cmap=cmap, **kwargs)
            ax.set_ylabel(_YLABEL[quantity].format(i=runner))
            if r == 0:
                ax.set_title(f"{mode} mode")
            ax.set_xlabel(f"$\\lambda_{runner}$ [-]")
        handles = [Line2D([], [], color="0.3", lw=1.2, label="one line per ζ")]
        if meas is not None:
            handles.append(Line2D([], [], marker="o", ls="none", mfc="0.6", mec="k", mew=0.3,
                                  ms=4, label="CFD runs"))
        elif points:
            handles.append(Line2D([], [], marker="o", ls="none", mfc="0.6", mec="k", mew=0.3,
                                  ms=4, label="line points (CFD runs)"))
        if limits:
            handles.append(Line2D([], [], marker=">", ls="--", color="0.45", mfc="k", mec="k",
                                  ms=4, lw=0.8, label="stability limits λ_min, λ_max"))
        axes[0, c].legend(handles=handles, fontsize="x-small", loc="best")
        sm = ScalarMappable(norm=norm, cmap=colormaps[cmap])
        fig.colorbar(sm, ax=list(axes[:, c]), label="$\\zeta = \\omega_2/\\omega_1$ [-]",
                     shrink=0.6)
    if title:
        fig.suptitle(title)
    return fig
