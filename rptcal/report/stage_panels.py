"""The stage figures drawn into axes the caller gives (``result.plot(ax=...)``).

:mod:`rptcal.report.friction_plot` and :mod:`rptcal.report.dtc_plot` make the ``--plot`` figures
of ``fit-friction``, ``identify-inertia`` and ``calibrate-dtc`` as a whole; the result objects of
the Python API (:mod:`rptcal.commands.results`) also draw the same panels into a user's axes, one
axes per panel, in the order of the figure:

* friction (paper Fig. 6): one panel per drivetrain (:func:`draw_friction`);
* coast-downs (§4.1): one panel per coast-down (:func:`draw_coastdowns`);
* DTC (paper Fig. 8 and 10): four panels per drivetrain — the error map in turbine and in pump
  mode, the calibration check and its deviations (:func:`draw_dtc`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rptcal.report.friction_plot import CoastdownSeries, FrictionSeries

__all__ = ["friction_panels", "draw_friction", "draw_friction_series", "draw_coastdowns",
           "DTC_PANELS", "draw_dtc"]

#: Panels per drivetrain of the DTC figure.
DTC_PANELS = 4


def friction_panels(series: Sequence[FrictionSeries]) -> list[str]:
    """The panels of the friction figure, in order (one per drivetrain)."""
    return list(dict.fromkeys(s.panel for s in series)) or [""]


def draw_friction(axes: Sequence, series: Sequence[FrictionSeries]) -> None:
    """Friction torque against speed, one axes per panel (:func:`friction_panels`).

    Parameters
    ----------
    axes : sequence of matplotlib.axes.Axes
        One per panel.
    series : sequence of FrictionSeries
        Plateau means [rad/s], [N·m] and the models through them.
    """
    colors = [f"C{i}" for i in range(10)]
    for ax, panel in zip(axes, friction_panels(series), strict=True):
        members = [s for s in series if s.panel == panel]
        for k, s in enumerate(members):
            draw_friction_series(ax, s, colors[k % len(colors)])
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_xlabel("rotational speed ω [rad/s]")
        ax.set_ylabel("friction torque τ_f [N·m]")
        ax.grid(True, lw=0.4, alpha=0.6)
        if members:
            ax.legend(fontsize=7)
        if panel:
            ax.set_title(panel, fontsize=9)


def draw_friction_series(ax, s: FrictionSeries, color: str) -> None:
    """One friction series into ``ax``: plateau means with ±1 std error bars and the model line.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Where to draw.
    s : FrictionSeries
        Plateau means [rad/s], [N·m] and the model through them; hydraulic series solid, emulator
        ones dashed.
    color : str
        Matplotlib colour of the points and the line.
    """
    style = "-" if s.setup == "hydraulic" else "--"
    lo = hi = None
    if s.omega is not None and len(s.omega):
        w = np.asarray(s.omega, dtype=float)
        y = np.asarray(s.tau, dtype=float)
        err = None if s.std is None else np.asarray(s.std, dtype=float)
        ax.errorbar(w, y, yerr=err, fmt="o", ms=3.0, color=color, capsize=1.5, lw=0.7,
                    label=f"{s.label} plateaus (±1 std)")
        lo, hi = float(w.min()), float(w.max())
    if s.omega_range is not None:
        lo, hi = s.omega_range
    if s.model is not None and lo is not None:
        grid = np.linspace(lo, hi, 400)
        if lo < 0.0 < hi:  # draw the jump of sign(ω) at standstill
            grid = np.unique(np.concatenate([grid, [-1e-9, 1e-9]]))
        kind = "eq. (10)" if s.setup == "hydraulic" else "table"
        ax.plot(grid, np.asarray(s.model(grid), dtype=float), style, color=color, lw=1.3,
                label=f"{s.label} {kind}")


def draw_coastdowns(axes: Sequence, tests: Sequence[CoastdownSeries]) -> None:
    """Measured coast-down speed [rad/s] with the eq. (11) and fitted trajectories, one axes per
    coast-down."""
    for ax, c in zip(axes, tests, strict=True):
        ax.plot(c.t, c.omega, color="0.45", lw=0.6, label="measured ω")
        ax.plot(c.t_model, c.omega_model, "C0-", lw=1.4, label=f"eq. (11): J = {c.J:.4f} kg·m²")
        if c.omega_model_fit is not None:
            ax.plot(c.t_model, c.omega_model_fit, "C3--", lw=1.2,
                    label=f"fit: J = {c.J_fit:.4f} kg·m²")
        for x in (c.T0, c.T):
            if np.isfinite(x):
                ax.axvline(x, color="0.7", lw=0.6, ls=":")
        ax.set_title(c.label, fontsize=8)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("ω [rad/s]")
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(fontsize=7)


def draw_dtc(axes: Sequence, fits: Mapping[str, object], *, runner_in_check: bool = True) -> None:
    """The error map ε = τ − τ̂ [N·m] (Fig. 8) and the cross-validated calibration check
    (Fig. 10), :data:`DTC_PANELS` axes per drivetrain.

    Parameters
    ----------
    axes : sequence of matplotlib.axes.Axes
        ``DTC_PANELS × len(fits)``: per drivetrain turbine mode, pump mode, check, deviations.
    fits : mapping of str to DTCFit
        ``{"runner1": fit, ...}``.
    runner_in_check : bool
        Put the drivetrain name in front of the calibration check's title (the figure of
        :func:`~rptcal.report.dtc_plot.plot_dtc_summary` names it in the row title instead).
    """
    from rptcal.report.dtc_plot import plot_calibration_check, plot_torque_error

    if len(axes) != DTC_PANELS * len(fits):
        raise ValueError(f"{DTC_PANELS * len(fits)} axes needed, got {len(axes)}")
    for k, (name, fit) in enumerate(fits.items()):
        ax_m, ax_g, ax_v, ax_d = axes[DTC_PANELS * k: DTC_PANELS * (k + 1)]
        em, seg = fit.error_map, fit.segments
        plot_torque_error(em.omega, em.tau_set, em.error, filled=em.filled, runner=name,
                          points=(seg.omega, seg.tau_set, seg.error), axes=(ax_m, ax_g))
        ok = np.isfinite(fit.cv_setpoint)
        cal = f"{fit.calibrated_rmse:.3g}" if np.isfinite(fit.calibrated_rmse) else "n/a"
        head = f"{name}: " if runner_in_check else ""
        plot_calibration_check(fit.desired[ok], fit.cv_setpoint[ok],
                               fit.desired[ok] + fit.cv_error[ok],
                               omega=em.omega[em.omega_label[ok]],
                               measured_label="torque reached (cross-validated)",
                               axes=(ax_v, ax_d),
                               title=f"{head}calibration check (Fig. 10): RMS error "
                                     f"uncalibrated {fit.raw_rmse:.3g} N·m, calibrated {cal} N·m")
