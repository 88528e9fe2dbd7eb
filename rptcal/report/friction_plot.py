"""Figures of the friction and inertia characterisation (paper Fig. 6 and the coast-downs of §4.1).

Functions take arrays and result objects and return a :class:`matplotlib.figure.Figure`; they never
write files or print, so the commands and the HTML report can both use them. The panels are drawn
by :mod:`rptcal.report.stage_panels` (the one implementation, also behind ``result.plot(ax=...)``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from matplotlib.figure import Figure

from rptcal.report.stage_panels import draw_coastdowns, draw_friction, friction_panels

__all__ = ["FrictionSeries", "CoastdownSeries", "friction_figure", "coastdown_figure"]


@dataclass
class FrictionSeries:
    """One friction characterisation to draw: plateau points and the model through them.

    Attributes
    ----------
    label : str
        Legend text, e.g. ``"hydraulic runner1"`` or ``"emulator runner1 im"``.
    omega, tau, std : numpy.ndarray or None
        Plateau mean speeds [rad/s], torques [N·m] and their standard deviations (error bars)
        [N·m]; ``None`` for a curve without points (e.g. a drivetrain sum).
    model : callable or None
        ``tau_f = model(omega)`` drawn as a line over the plateau speed range [N·m].
    setup : str
        ``hydraulic`` or ``emulator``: hydraulic series are drawn solid, emulator ones dashed.
    omega_range : (float, float) or None
        Speed range of the model line; default the plateau speed range [rad/s].
    panel : str
        Series with the same panel share one axes (e.g. ``"runner1"``); panels side by side.
    """

    label: str
    omega: np.ndarray | None = None
    tau: np.ndarray | None = None
    std: np.ndarray | None = None
    model: Callable | None = None
    setup: str = "hydraulic"
    omega_range: tuple[float, float] | None = field(default=None)
    panel: str = ""


@dataclass
class CoastdownSeries:
    """One coast-down to draw: the measured speed and the model trajectories.

    Attributes
    ----------
    label : str
        Title, e.g. ``"coastdown_1.parquet runner1"``.
    t, omega : numpy.ndarray
        Measured speed (decimated) [s], [rad/s].
    t_model, omega_model : numpy.ndarray
        Model trajectory with J of eq. (11) [s], [rad/s].
    omega_model_fit : numpy.ndarray or None
        Model trajectory with J_fit [rad/s].
    T0, T : float
        Start and end of the free deceleration [s].
    J, J_fit : float
        The two inertias [kg·m²].
    """

    label: str
    t: np.ndarray
    omega: np.ndarray
    t_model: np.ndarray
    omega_model: np.ndarray
    omega_model_fit: np.ndarray | None = None
    T0: float = float("nan")
    T: float = float("nan")
    J: float = float("nan")
    J_fit: float = float("nan")


def friction_figure(series: Sequence[FrictionSeries], *, title: str | None = None) -> Figure:
    """Friction torque versus speed: plateau means with ±1 std error bars and the fitted models.

    The analogue of the paper's Fig. 6; series of both setups may be mixed.

    Parameters
    ----------
    series : sequence of FrictionSeries
        What to draw.
    title : str or None
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (not shown, not saved).
    """
    panels = friction_panels(series)
    fig = Figure(figsize=(6.0 * len(panels), 4.5), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False).ravel()
    draw_friction(axes, series)
    if title:
        fig.suptitle(title)
    return fig


def coastdown_figure(tests: Sequence[CoastdownSeries], *, title: str | None = None) -> Figure:
    """Measured coast-down speeds with the model trajectories, one panel per test.

    Parameters
    ----------
    tests : sequence of CoastdownSeries
        The coast-downs.
    title : str or None
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    n = max(1, len(tests))
    cols = min(3, n)
    rows = int(np.ceil(n / cols))
    fig = Figure(figsize=(4.2 * cols, 3.2 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    draw_coastdowns(axes[:len(tests)], tests)
    for ax in axes[len(tests):]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title)
    return fig
