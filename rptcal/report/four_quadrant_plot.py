"""Figure of the four-quadrant tables: WH and WB of each runner over the direction (x, ψ).

Four panels (WH1, WH2 on top, WB1, WB2 below) of one mode's tables
(:class:`rptcal.tables.four_quadrant.FourQuadrant`) over the flow angle x [deg] (horizontal) and
the speed-ratio angle ψ [deg] (vertical), in the mode's frame (:mod:`rptcal.four_quadrant`):

* the coefficient as a colour map (diverging about 0, linear within the typical magnitude of
  the operating region and logarithmic beyond, since the coefficients grow a hundredfold towards
  the poles, where N² is the flow alone), with the zero contour drawn black (WB = 0: no
  torque, e.g. the runaway; WH = 0: no head);
* the extension (``source`` = 1: no CFD data there) hatched, the border of the data outlined;
* the zone boundaries: zero flow x = 0, ω1 = 0 (ψ = ±90°), ω2 = 0 (ψ = 0°, ±180°), and the zone
  names of :data:`rptcal.four_quadrant.ZONES` in the first panel;
* optionally an operating point's path (``path=(x, psi)`` [rad]), e.g. a pump trip through zero
  flow and zero speed, with its start and end marked.

The function returns a matplotlib :class:`~matplotlib.figure.Figure` (created without pyplot);
the caller saves it (:func:`rptcal.report.figure_file.write_figure`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import SymLogNorm
from matplotlib.figure import Figure

from rptcal.report.axes import figure_and_axes

__all__ = ["plot_four_quadrant", "wrap_path"]

_PANELS = (("WH", 1), ("WH", 2), ("WB", 1), ("WB", 2))
_LABEL = {"WH": "$W_{{H{i}}}$ [-]  ($h_{i} = N^2 W_{{H{i}}}/2g$)",
          "WB": "$W_{{B{i}}}$ [-]  ($\\tau_{{h{i}}} = \\rho A R N^2 W_{{B{i}}}$)"}
#: colour of an operating point's path
_PATH = "#1b9e2e"
#: |x| up to which the linear part of the colour scale is fitted [deg]
_SCALE_X = 30.0
#: (x, ψ) [deg] of each zone's label in a mode's frame
_ZONE_LABELS = (("normal", 45.0, 45.0), ("reverse flow", -45.0, 45.0),
                ("reverse both", -45.0, -135.0), ("reverse rotation", 45.0, -135.0),
                ("counter-rotation", 0.0, 135.0), ("counter-rotation", 0.0, -45.0))


def wrap_path(x, psi) -> tuple[np.ndarray, np.ndarray]:
    """A path of directions [rad] in degrees, broken (NaN) where ψ wraps around ±180°."""
    xd = np.degrees(np.asarray(x, dtype=float).ravel())
    pd = np.degrees(np.asarray(psi, dtype=float).ravel())
    if xd.size != pd.size:
        raise ValueError(f"path: {xd.size} x values but {pd.size} psi values")
    if xd.size < 2:
        return xd, pd
    jump = np.flatnonzero(np.abs(np.diff(pd)) > 180.0) + 1
    return np.insert(xd, jump, np.nan), np.insert(pd, jump, np.nan)


def _axes(fig_or_axes) -> tuple[Figure, list[Axes]]:
    if fig_or_axes is None:
        fig, axes = figure_and_axes(None, (11.0, 8.5), 2, 2, sharex=True, sharey=True)
        return fig, list(np.ravel(axes))
    if isinstance(fig_or_axes, Figure):
        axes = fig_or_axes.subplots(2, 2, sharex=True, sharey=True)
        return fig_or_axes, list(np.ravel(axes))
    axes = list(np.ravel(fig_or_axes)) if not isinstance(fig_or_axes, Axes) else [fig_or_axes]
    if len(axes) != 4:
        raise ValueError(f"plot_four_quadrant: needs 4 axes (WH1, WH2, WB1, WB2), got {len(axes)}")
    return axes[0].figure, axes


def _norm(values: np.ndarray, x_deg: np.ndarray) -> SymLogNorm:
    """Symmetric about 0, logarithmic beyond the typical magnitude of the operating region.

    The coefficients grow by two orders of magnitude from the operating region (|x| ≈ 10…20°,
    N² mostly the blade speed) to the poles (N² the flow alone): linear within the median |value|
    at |x| ≤ 30°, logarithmic beyond, so both show.
    """
    a = np.abs(values)
    near = a[:, np.abs(x_deg) <= _SCALE_X]
    lin = float(np.median(near)) if near.size else float(np.median(a))
    top = float(a.max())
    lin = lin if lin > 0.0 else max(top, 1.0) * 1e-3
    top = max(top, 10.0 * lin)
    return SymLogNorm(linthresh=lin, linscale=1.0, vmin=-top, vmax=top, base=10)


def _boundaries(ax: Axes) -> None:
    style = {"color": "0.25", "linewidth": 0.8, "linestyle": "--"}
    ax.axvline(0.0, **style)
    for p in (-180.0, -90.0, 0.0, 90.0, 180.0):
        ax.axhline(p, **style)


def plot_four_quadrant(fig_or_axes, four_quadrant, mode: str | None = None, *,
                       path: tuple[Sequence[float], Sequence[float]] | None = None,
                       cmap: str = "RdBu_r") -> Figure:
    """Draw one mode's four-quadrant tables (WH, WB of both runners over x, ψ).

    Parameters
    ----------
    fig_or_axes : Figure, sequence of 4 Axes, or None
        Where to draw: None makes a new figure, a Figure gets a 2 × 2 grid, 4 axes are used as
        WH1, WH2, WB1, WB2.
    four_quadrant : rptcal.tables.four_quadrant.FourQuadrant
        The tables (``Bundle.tables[mode].four_quadrant``).
    mode : str, optional
        The frame, for the title (default: the tables' own).
    path : (array_like, array_like), optional
        An operating point's path as directions (x, ψ) [rad] in the same frame, e.g. from
        :func:`rptcal.four_quadrant.direction` of a run's Q, ω1, ω2.
    cmap : str
        Diverging colour map.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = _axes(fig_or_axes)
    mode = mode or four_quadrant.mode
    t1 = four_quadrant.runner1
    xd = np.degrees(t1.x)
    pd = np.degrees(t1.psi)
    pts = wrap_path(*path) if path is not None else None
    for ax, (q, i) in zip(axes, _PANELS, strict=True):
        tab = four_quadrant.runner(i)
        v = np.asarray(getattr(tab, q), dtype=float)
        mesh = ax.pcolormesh(xd, pd, v, shading="gouraud", cmap=cmap, norm=_norm(v, xd),
                             rasterized=True)
        fig.colorbar(mesh, ax=ax, label=_LABEL[q].format(i=i), shrink=0.9)
        if np.nanmin(v) < 0.0 < np.nanmax(v):
            ax.contour(xd, pd, v, levels=[0.0], colors="k", linewidths=1.2)
        src = np.asarray(tab.source, dtype=float)
        if src.max() > 0.5:
            ax.contourf(xd, pd, src, levels=[0.5, 1.5], colors="none", hatches=["////"])
            if src.min() < 0.5:
                ax.contour(xd, pd, src, levels=[0.5], colors="0.1", linewidths=0.6)
        _boundaries(ax)
        if pts is not None:
            ax.plot(pts[0], pts[1], color=_PATH, linewidth=2.0, label="operating point")
            ok = np.flatnonzero(np.isfinite(pts[0]))
            if ok.size:
                ax.plot(pts[0][ok[0]], pts[1][ok[0]], "o", color=_PATH, markersize=6,
                        markeredgecolor="k", label="start")
                ax.plot(pts[0][ok[-1]], pts[1][ok[-1]], "s", color=_PATH, markersize=6,
                        markeredgecolor="k", label="end")
        ax.set_title(f"runner {i}: {q}{i}", loc="left", fontsize="medium")
        ax.set_xlim(-90.0, 90.0)
        ax.set_ylim(-180.0, 180.0)
        ax.set_xticks(np.arange(-90.0, 91.0, 30.0))
        ax.set_yticks(np.arange(-180.0, 181.0, 90.0))
    for ax in axes[2:]:
        ax.set_xlabel("flow angle x = atan2(Q/A, R·|ω|) [deg]")
    for ax in axes[::2]:
        ax.set_ylabel("speed ratio angle ψ = atan2(ω2, ω1) [deg]")
    for name, zx, zp in _ZONE_LABELS:
        axes[0].text(zx, zp, name, ha="center", va="center", fontsize="x-small", color="0.1",
                     bbox={"boxstyle": "round,pad=0.15", "facecolor": "white", "alpha": 0.6,
                           "linewidth": 0})
    if pts is not None:
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize="small")
    zones = ", ".join(z.replace("_", " ") for z in four_quadrant.extrapolated_zones) or "none"
    fig.suptitle(f"{mode} four-quadrant tables ({mode} frame); black: zero contour; hatched: "
                 f"extension (no data)\nzones with extension: {zones}", fontsize="medium")
    return fig
