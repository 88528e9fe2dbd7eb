"""Figures of the DTC calibration: the torque error map (paper Fig. 8) and the check (Fig. 10).

Functions take arrays (or a :class:`rptcal.dtc.DTCFit`) and return a matplotlib
:class:`~matplotlib.figure.Figure` built without pyplot (no global state, any backend); they can
also draw into given axes, so the HTML report can compose them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from rptcal.report.axes import figure_and_axes
from rptcal.report.stage_panels import draw_dtc

__all__ = ["plot_torque_error", "plot_calibration_check", "plot_dtc_summary"]

_CMAP = "viridis"


def plot_torque_error(omega, tau_set, error, *, filled=None, points=None,
                      im_friction=None, runner: str | None = None,
                      axes: Sequence[Axes] | None = None, title: str | None = None) -> Figure:
    """The torque error ε = τ − τ̂ against ω, one line per setpoint (paper Fig. 8).

    Two panels, named as in the paper: turbine mode (the IM motoring, τ̂·ω ≥ 0) and pump mode
    (the IM generating, τ̂·ω < 0). With ``im_friction`` each panel also shows the error an ideal
    drive would have, −τ_f,IM(ω): the sensor between the IM and the AF-PMSM reads the air-gap
    torque minus the IM friction (the paper's comparison with the IM friction of Fig. 6).

    Parameters
    ----------
    omega : array_like
        Held speeds (n_omega) [rad/s].
    tau_set : array_like
        Setpoints (n_tau) [N·m].
    error : array_like
        ε, shape (n_tau, n_omega) [N·m].
    filled : array_like of bool, optional
        Cells without a measurement (drawn with open markers).
    points : tuple of array_like, optional
        ``(omega, tau_set, error)`` of the individual segments, drawn as small dots [SI].
    im_friction : tuple of array_like, optional
        ``(omega, tau_f)``, the IM friction table of the emulator setup [rad/s], [N·m]; drawn
        as −τ_f,IM(ω) (linear interpolation, constant beyond the table ends).
    runner : str, optional
        Drivetrain name (``"runner1"``), put in front of each panel title.
    axes : pair of Axes, optional
        Draw into these (turbine mode, pump mode) instead of a new figure.
    title : str, optional
        Figure title.

    Returns
    -------
    Figure
        The figure holding the panels.
    """
    w = np.asarray(omega, dtype=float)
    s = np.asarray(tau_set, dtype=float)
    e = np.asarray(error, dtype=float)
    fill = np.zeros(e.shape, dtype=bool) if filled is None else np.asarray(filled, dtype=bool)
    fig, axes = figure_and_axes(axes, (11, 4.2), 1, 2, sharey=True)
    norm = Normalize(vmin=float(s.min()), vmax=float(s.max()) if s.max() > s.min() else
                     float(s.min()) + 1.0)
    cmap = colormaps[_CMAP]
    # Motoring where τ̂·ω ≥ 0; a setpoint within round-off of zero counts as zero (motoring).
    s_zero = np.abs(s) <= 1e-9 * max(1.0, float(np.abs(s).max()))
    motoring = (s[:, None] * w[None, :] >= 0.0) | s_zero[:, None]
    if im_friction is not None:
        fw = np.asarray(im_friction[0], dtype=float)
        ft = np.asarray(im_friction[1], dtype=float)
        order = np.argsort(fw)
        fw, ft = fw[order], ft[order]
    for ax, sel, name in ((axes[0], motoring, "motoring"), (axes[1], ~motoring, "generating")):
        for i in range(s.size):
            cols = np.flatnonzero(sel[i])
            if cols.size == 0:
                continue
            c = cmap(norm(s[i]))
            ax.plot(w[cols], e[i, cols], "-", color=c, lw=1.2)
            meas = cols[~fill[i, cols]]
            ax.plot(w[meas], e[i, meas], "o", color=c, ms=3.5)
            gap = cols[fill[i, cols]]
            if gap.size:
                ax.plot(w[gap], e[i, gap], "o", mfc="none", color=c, ms=4.5)
        if points is not None:
            pw, ps, pe = (np.asarray(a, dtype=float) for a in points)
            # A setpoint within round-off of zero (the end of a ramp to 0) counts as zero.
            zero = np.abs(ps) <= 1e-9 * max(1.0, float(np.abs(ps).max(initial=0.0)))
            pm = (ps * pw >= 0.0) | zero
            pk = pm if name == "motoring" else ~pm
            ax.plot(pw[pk], pe[pk], ".", color="0.55", ms=2.0, zorder=0)
        if im_friction is not None and w.size:
            grid = np.linspace(float(w.min()), float(w.max()), 200)
            ax.plot(grid, -np.interp(grid, fw, ft), color="C1", lw=2.0, ls="-", zorder=4,
                    label="−τ_f,IM(ω): IM friction (ideal drive)")
            ax.legend(fontsize="x-small", loc="best")
        ax.axhline(0.0, color="0.7", lw=0.8, zorder=0)
        ax.set_xlabel("ω [rad/s]")
        mode = "turbine mode (IM motoring" if name == "motoring" else "pump mode (IM generating"
        head = f"{runner}: " if runner else ""
        ax.set_title(f"{head}{mode}, τ̂·ω {'≥' if name == 'motoring' else '<'} 0)",
                     fontsize="medium")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("ε = τ − τ̂ [N·m]")
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=list(axes), label="setpoint τ̂ [N·m]",
                 shrink=0.9)
    if title:
        fig.suptitle(title)
    return fig


def plot_calibration_check(desired, calibrated, measured, *, omega=None,
                           measured_label: str = "measured torque τ",
                           axes: Sequence[Axes] | None = None, title: str | None = None
                           ) -> Figure:
    """The DTC calibration check per constant-speed segment (paper Fig. 10).

    Top: the desired torque (the emulator's setpoint τ̂_r), the calibrated setpoint τ̂*_r sent to
    the drive and the measured torque. Bottom: their deviations from the desired torque, so that
    errors of a few N·m stay visible beside setpoints of hundreds. Cases are ordered by speed,
    then desired torque.

    Parameters
    ----------
    desired : array_like
        Desired torque per case [N·m].
    calibrated : array_like
        Calibrated setpoint per case [N·m].
    measured : array_like
        Measured (or estimated) torque reached per case [N·m].
    omega : array_like, optional
        Speed per case, for the ordering and the second axis label [rad/s].
    measured_label : str
        Legend of the measured series.
    axes : pair of Axes, optional
        Draw into these (values, deviations).
    title : str, optional
        Title.

    Returns
    -------
    Figure
        The figure.
    """
    d = np.asarray(desired, dtype=float)
    c = np.asarray(calibrated, dtype=float)
    m = np.asarray(measured, dtype=float)
    w = np.zeros_like(d) if omega is None else np.asarray(omega, dtype=float)
    order = np.lexsort((d, w))
    d, c, m, w = d[order], c[order], m[order], w[order]
    x = np.arange(d.size)
    fig, axes = figure_and_axes(axes, (9, 5.5), 2, 1, title=title, sharex=True,
                                height_ratios=(3, 2))
    top, bottom = axes
    top.plot(x, d, "o", ms=4, mfc="none", label="setpoint τ̂_r (desired)")
    top.plot(x, c, "x", ms=4, label="calibrated setpoint τ̂*_r")
    top.plot(x, m, ".", ms=4, label=measured_label)
    top.set_ylabel("torque [N·m]")
    top.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.005, 1.0), borderaxespad=0.0)
    top.grid(True, alpha=0.3)
    bottom.axhline(0.0, color="0.6", lw=0.8)
    bottom.plot(x, c - d, "x", ms=4, color="C1", label="τ̂*_r − τ̂_r")
    bottom.plot(x, m - d, ".", ms=4, color="C2", label=f"{measured_label} − τ̂_r")
    bottom.set_ylabel("deviation [N·m]")
    bottom.set_xlabel("case (ordered by ω, then τ̂_r)" if omega is not None else "case")
    bottom.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.005, 1.0),
                  borderaxespad=0.0)
    bottom.grid(True, alpha=0.3)
    for ax in axes:    # cases are categories: whole-number ticks, room for the end markers
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.margins(x=0.06, y=0.12)
    if omega is not None and w.size:
        # Mark where the speed changes.
        for k in np.flatnonzero(np.abs(np.diff(w)) > 1e-9 * max(1.0, float(np.abs(w).max()))):
            for ax in axes:
                ax.axvline(k + 0.5, color="0.85", lw=0.6, zorder=0)
    return fig


def plot_dtc_summary(fits: Mapping[str, object]) -> Figure:
    """One row per drivetrain: the error map (motoring, generating) and the calibration check.

    The check uses the cross-validated calibration: for each measured segment the desired torque
    it reached, the setpoint τ̂* the calibration built without its setpoint would send, and the
    torque that setpoint would give (desired + cross-validated error).

    Parameters
    ----------
    fits : mapping of str to DTCFit
        ``{"runner1": fit, ...}``.

    Returns
    -------
    Figure
        The figure.
    """
    n = max(1, len(fits))
    fig = Figure(figsize=(20, 4.6 * n), layout="constrained")
    subs = np.atleast_1d(fig.subfigures(n, 1, squeeze=False).ravel())
    for sub, (name, fit) in zip(subs, fits.items(), strict=False):
        grid = sub.add_gridspec(2, 3, width_ratios=(1, 1, 1.3), height_ratios=(3, 2))
        ax_m = sub.add_subplot(grid[:, 0])
        ax_g = sub.add_subplot(grid[:, 1], sharey=ax_m)
        ax_v = sub.add_subplot(grid[0, 2])
        ax_d = sub.add_subplot(grid[1, 2], sharex=ax_v)
        draw_dtc((ax_m, ax_g, ax_v, ax_d), {name: fit}, runner_in_check=False)
        sub.suptitle(f"{name}: torque error ε = τ − τ̂ of the drive (Fig. 8) and the calibration "
                     f"with reference '{fit.reference}'", fontsize="large")
    return fig
