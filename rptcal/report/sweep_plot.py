"""Summary figures of a scenario sweep (``rptcal sweep --plot``, SPEC §7.3).

* a 2-D grid (or more: the worst over the other keys): the worst overshoot gap (emulated minus
  hydraulic-setup overshoot of the speed steps [percentage points]) as a heat map over the plane
  of the first two grid keys, e.g. kp × ki; failed runs are hatched;
* a 1-D grid: the same gap against the key;
* a Monte-Carlo set: the distribution of the inertia seen in the coast-down (eq. 11) per runner,
  with the hydraulic setup's J_a it must reproduce.

Functions take the sweep table (:func:`rptcal.sweep.rows_frame`) and return a matplotlib
:class:`~matplotlib.figure.Figure` built without pyplot.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

from rptcal.report.axes import figure_and_axes

__all__ = ["plot_sweep", "plot_gap_map", "plot_gap_line", "plot_inertia_distribution",
           "GAP_COLUMN"]

#: The measure the grid figures show [percentage points].
GAP_COLUMN = "fidelity.worst_overshoot_gap"


def _values(frame, column: str) -> np.ndarray:
    if column not in frame:
        return np.full(len(frame), np.nan)
    v = np.asarray(frame[column], dtype=float)
    ok = np.asarray(frame["status"] == "ok") if "status" in frame else np.ones(len(v), bool)
    return np.where(ok, v, np.nan)


def _worst(frame, keys: Sequence[str], column: str) -> tuple[list[list], np.ndarray, np.ndarray]:
    """The largest ``|column|`` of the successful runs in each cell of the grid of ``keys``.

    Returns the values of each key in first-seen order, the worst value per cell (NaN where no
    successful run has one) [unit of ``column``] and the number of failed runs per cell, both of
    shape ``(len(values of keys[0]), …)``.
    """
    values = [list(dict.fromkeys(frame[k].tolist())) for k in keys]
    worst = np.full(tuple(len(v) for v in values), np.nan)
    n_failed = np.zeros(worst.shape, int)
    for *cell, v, ok in zip(*(frame[k] for k in keys), _values(frame, column),
                            frame["status"] == "ok", strict=True):
        at = tuple(vs.index(c) for vs, c in zip(values, cell, strict=True))
        n_failed[at] += not ok
        if np.isfinite(v):
            worst[at] = abs(v) if np.isnan(worst[at]) else max(worst[at], abs(v))
    return values, worst, n_failed


def _label(v) -> str:
    if isinstance(v, (int, float, np.number)) and not isinstance(v, bool):
        return f"{v:g}"
    return str(v).rsplit("/", 1)[-1]          # a scenario path: its file name


def plot_gap_map(frame, x_key: str, y_key: str, ax=None, *, column: str = GAP_COLUMN):
    """Heat map of ``column`` over two grid keys (the worst over any other inputs).

    Parameters
    ----------
    frame : pandas.DataFrame
        The sweep table.
    x_key, y_key : str
        Grid keys on the horizontal and vertical axes.
    ax : matplotlib.axes.Axes, optional
        Where to draw (a new figure when None).
    column : str
        The measure [percentage points for the overshoot gap].

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = figure_and_axes(ax, (6.4, 4.8))
    (ys, xs), grid, n_failed = _worst(frame, (y_key, x_key), column)
    failed = n_failed > 0
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    cb = fig.colorbar(im, ax=ax)
    cb.set_label("worst overshoot gap [points]" if column == GAP_COLUMN else column)
    for i in range(len(ys)):
        for j in range(len(xs)):
            if failed[i, j] and np.isnan(grid[i, j]):
                ax.add_patch(_hatch(j, i))
                ax.text(j, i, "failed", ha="center", va="center", fontsize=8, color="0.2")
            elif np.isfinite(grid[i, j]):
                ax.text(j, i, f"{grid[i, j]:.3g}", ha="center", va="center", fontsize=8,
                        color="w")
    ax.set_xticks(range(len(xs)), [_label(v) for v in xs])
    ax.set_yticks(range(len(ys)), [_label(v) for v in ys])
    ax.set_xlabel(x_key)
    ax.set_ylabel(y_key)
    ax.set_title("emulated − hydraulic-setup overshoot, worst speed step"
                 if column == GAP_COLUMN else column, fontsize=10)
    return fig


def _hatch(j: int, i: int):
    from matplotlib.patches import Rectangle

    return Rectangle((j - 0.5, i - 0.5), 1.0, 1.0, fill=False, hatch="//", edgecolor="0.5")


def plot_gap_line(frame, key: str, ax=None, *, column: str = GAP_COLUMN):
    """``column`` against one grid key (the worst over any other inputs; failed runs marked).

    Parameters
    ----------
    frame : pandas.DataFrame
        The sweep table.
    key : str
        The grid key.
    ax : matplotlib.axes.Axes, optional
        Where to draw.
    column : str
        The measure [percentage points for the overshoot gap].

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = figure_and_axes(ax, (6.4, 4.0))
    (xs,), worst, nfail = _worst(frame, (key,), column)
    numeric = all(isinstance(v, (int, float, np.number)) and not isinstance(v, bool) for v in xs)
    pos = np.asarray(xs, dtype=float) if numeric else np.arange(len(xs), dtype=float)
    ax.plot(pos, worst, "o-", label="worst overshoot gap" if column == GAP_COLUMN else column)
    if nfail.any():
        ax.plot(pos[nfail > 0], np.zeros(int((nfail > 0).sum())), "x", color="C3",
                label="failed runs")
    if not numeric:
        ax.set_xticks(pos, [_label(v) for v in xs])
    ax.set_xlabel(key)
    ax.set_ylabel("overshoot gap [points]" if column == GAP_COLUMN else column)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def plot_inertia_distribution(frame, axes: Sequence | None = None):
    """Histograms of the inertia seen in the coast-down (eq. 11) per runner, with J_a.

    Parameters
    ----------
    frame : pandas.DataFrame
        The sweep table of a Monte-Carlo set (``inertia.runnerN.J_seen``, ``…J_a`` [kg·m²]).
    axes : sequence of two matplotlib.axes.Axes, optional
        Where to draw.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = figure_and_axes(axes, (9.0, 3.8), 1, 2)
    n_failed = int((frame["status"] != "ok").sum()) if "status" in frame else 0
    for r, ax in zip((1, 2), axes, strict=True):
        j = _values(frame, f"inertia.runner{r}.J_seen")
        j = j[np.isfinite(j)]
        if j.size:
            ax.hist(j, bins=max(5, min(40, int(np.sqrt(j.size)) * 2)), color="C0", alpha=0.8,
                    label=f"J seen ({j.size} runs)")
            ax.axvline(np.mean(j), color="C0", ls="--", lw=1,
                       label=f"mean {np.mean(j):.4g}, std {np.std(j):.2g}")
        ja = _values(frame, f"inertia.runner{r}.J_a")
        ja = ja[np.isfinite(ja)]
        if ja.size:
            ax.axvline(float(np.median(ja)), color="C3", lw=1.5,
                       label=f"J_a of the hydraulic setup {np.median(ja):.4g}")
        if not j.size:
            ax.text(0.5, 0.5, "no coast-down in the runs", transform=ax.transAxes,
                    ha="center", va="center")
        ax.set_xlabel(f"inertia seen, runner {r} [kg·m²]")
        ax.set_ylabel("runs")
        ax.legend(fontsize=7)
    title = "inertia seen under the calibration uncertainty (Monte-Carlo)"
    if n_failed:
        title += f"; {n_failed} failed runs left out"
    fig.suptitle(title, fontsize=10)
    return fig


def plot_sweep(frame, grid_keys: Sequence[str], monte_carlo: bool) -> Figure:
    """The summary figure of a sweep: the inertia distribution of a Monte-Carlo set, else the
    overshoot gap over the grid (a heat map for two or more keys, a line for one).

    Parameters
    ----------
    frame : pandas.DataFrame
        The sweep table.
    grid_keys : sequence of str
        The grid keys in file order (``scenario`` may be one).
    monte_carlo : bool
        Whether the sweep has Monte-Carlo draws.

    Returns
    -------
    matplotlib.figure.Figure
    """
    keys = [k for k in grid_keys if k in frame and frame[k].nunique() > 1]
    if monte_carlo:
        return plot_inertia_distribution(frame)
    if len(keys) >= 2:
        fig = plot_gap_map(frame, keys[1], keys[0])
        if len(keys) > 2:
            fig.axes[0].set_title(f"worst overshoot gap (the worst over {', '.join(keys[2:])})",
                                  fontsize=10)
        return fig
    if keys:
        return plot_gap_line(frame, keys[0])
    return plot_gap_line(frame, "run")
