"""Where a plot draws: into the axes it is given, or into a new figure of its own.

Every plotting function of :mod:`rptcal.report` takes optional axes (to draw into a larger figure)
and otherwise makes its own :class:`~matplotlib.figure.Figure` (constrained layout, no pyplot).
"""

from __future__ import annotations

from matplotlib.axes import Axes
from matplotlib.figure import Figure

__all__ = ["figure_and_axes"]


def figure_and_axes(axes, figsize: tuple[float, float], nrows: int = 1, ncols: int = 1, *,
                    title: str | None = None, title_on_axes: bool = True, **subplots):
    """The figure to draw on and its axes.

    Parameters
    ----------
    axes : matplotlib.axes.Axes, sequence of Axes, or None
        The axes given by the caller; None: make a new figure.
    figsize : (float, float)
        Size of a new figure [inch].
    nrows, ncols : int
        The grid of axes of a new figure (one row and column: a single Axes).
    title : str, optional
        The title: a new figure's suptitle, or (with ``title_on_axes``) the first given axes'
        title, left-aligned.
    title_on_axes : bool
        Whether ``title`` goes onto given axes.
    **subplots
        Passed to :meth:`matplotlib.figure.Figure.subplots` (``sharex``, ``height_ratios``…).

    Returns
    -------
    fig : matplotlib.figure.Figure
        The figure.
    axes : Axes or array of Axes
        The axes (as given, or those of the new figure).
    """
    if axes is None:
        fig = Figure(figsize=figsize, layout="constrained")
        axes = fig.subplots(nrows, ncols, **subplots)
        if title:
            fig.suptitle(title)
        return fig, axes
    first = axes if isinstance(axes, Axes) else axes[0]
    if title and title_on_axes:
        first.set_title(title, loc="left", fontsize="medium")
    return first.figure, axes
