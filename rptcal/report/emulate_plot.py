"""Figures of an emulation run: the paper's Fig. 9 and Fig. 10 analogues.

* :func:`plot_emulation_run` (Fig. 9): the runner speeds (emulated, hydraulic-setup reference
  model, speed reference), the emulated hydraulic torques τ_h and runner torque setpoints τ_r
  (eq. 9) — which differ by the inertia torque in transients and by the friction correction in
  steady state —, and the flow rate (emulated and reference).
* :func:`plot_dtc_check` (Fig. 10): for every constant-speed segment, the runner torque setpoint
  τ̂_r, the DTC-calibrated setpoint τ̂*_r sent to the drive and the torque the drive delivered,
  drawn with :func:`rptcal.report.dtc_plot.plot_calibration_check`.
* :func:`plot_emulation`: both in one figure (``rptcal emulate --plot``).

Functions take a :class:`rptcal.runtime.run.Run` and return a matplotlib
:class:`~matplotlib.figure.Figure` built without pyplot; they can also draw into given axes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from rptcal.report.dtc_plot import plot_calibration_check

__all__ = ["plot_emulation_run", "plot_dtc_check", "plot_emulation"]


def _release(ax: Axes, run) -> None:
    if run.release_at is not None:
        ax.axvline(run.release_at, color="0.5", lw=0.8, ls=":")


def plot_emulation_run(run, *, axes: Sequence[Axes] | None = None,
                       title: str | None = None) -> Figure:
    """Speeds, torques and flow of a run against time (paper Fig. 9).

    Parameters
    ----------
    run : rptcal.runtime.run.Run
        The run.
    axes : three Axes, optional
        Draw into these (speeds, torques, flow).
    title : str, optional
        Title.

    Returns
    -------
    Figure
    """
    if axes is None:
        fig = Figure(figsize=(10, 8), layout="constrained")
        axes = fig.subplots(3, 1, sharex=True, height_ratios=(3, 3, 2))
        if title:
            fig.suptitle(title)
    else:
        fig = axes[0].figure
        if title:
            axes[0].set_title(title, loc="left", fontsize="medium")
    ax_w, ax_t, ax_q = axes
    t = run["t"]
    for i, c in ((1, "C0"), (2, "C1")):
        ax_w.plot(t, run[f"omega_ref{i}"], color=c, lw=0.8, ls="--", alpha=0.7,
                  label=f"ω{i} reference")
        ax_w.plot(t, run[f"omega{i}_ref_model"], color="0.3", lw=1.0, ls=":",
                  label=f"ω{i} hydraulic setup (model)")
        ax_w.plot(t, run[f"omega{i}"], color=c, lw=1.2, label=f"ω{i} emulated")
        ax_t.plot(t, run[f"tau_h{i}"], color=c, lw=1.0, ls="--", label=f"τ_h{i}")
        ax_t.plot(t, run[f"tau_r{i}"], color=c, lw=1.2, label=f"τ̂_r{i} (eq. 9)")
    ax_q.plot(t, run["Q_ref_model"], color="0.3", lw=1.0, ls=":", label="hydraulic setup (model)")
    ax_q.plot(t, run["Q"], color="C2", lw=1.2, label="emulated")
    ax_w.set_ylabel("speed [rad/s]")
    ax_t.set_ylabel("torque [N·m]")
    ax_q.set_ylabel("flow rate Q [m³/s]")
    ax_q.set_xlabel("time [s]")
    for ax in axes:
        _release(ax, run)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", ncol=2, loc="best")
    fault = run.first_fault()
    if fault is not None:
        for ax in axes:
            ax.axvline(fault[0], color="C3", lw=1.0)
        ax_w.annotate(f"fault {fault[1]}", (fault[0], ax_w.get_ylim()[1]), color="C3",
                      fontsize="small", va="top")
    return fig


def plot_dtc_check(run, *, measured_offset: Mapping[str, np.ndarray] | None = None,
                   delivered: Mapping[str, np.ndarray] | None = None,
                   axes: Sequence[Axes] | None = None, title: str | None = None) -> Figure:
    """The DTC calibration over the constant-speed segments of a run (paper Fig. 10).

    Per segment and runner: the runner torque setpoint τ̂_r (the desired torque), the calibrated
    setpoint τ̂*_r and the torque delivered, means over the segment's settled window.

    Parameters
    ----------
    run : rptcal.runtime.run.Run
        The run.
    measured_offset : mapping, optional
        ``{"runner1": array, "runner2": array}`` per sample, added to the run's sensor torques
        ``tau1``, ``tau2`` when ``delivered`` is not given (the IM friction when τ̂_r is an
        air-gap torque) [N·m].
    delivered : mapping, optional
        ``{"runner1": array, "runner2": array}``, the delivered torque per sample in the terms
        of τ̂_r, e.g. :func:`rptcal.commands.emulate.delivered_torque` [N·m].
    axes : four Axes, optional
        Values and deviations for runner 1, then for runner 2.
    title : str, optional
        Title.

    Returns
    -------
    Figure
    """
    if axes is None:
        fig = Figure(figsize=(9, 8), layout="constrained")
        axes = fig.subplots(4, 1, height_ratios=(3, 2, 3, 2))
        if title:
            fig.suptitle(title)
    else:
        fig = axes[0].figure
    t = run["t"]
    windows = [(s["t_start"], s["t_end"]) for s in run.steady()]
    for i in (1, 2):
        if delivered is not None:
            sensor = np.asarray(delivered[f"runner{i}"], dtype=float)
        else:
            sensor = run[f"tau{i}"] if f"tau{i}" in run.data else np.full(t.shape, np.nan)
            if measured_offset is not None:
                sensor = sensor + measured_offset[f"runner{i}"]
        d, c, m, w = [], [], [], []
        for t0, t1 in windows:
            sel = (t >= t0) & (t < t1)
            d.append(np.mean(run[f"tau_r{i}"][sel]))
            c.append(np.mean(run[f"tau_set{i}"][sel]))
            m.append(np.mean(sensor[sel]))
            w.append(np.mean(run[f"omega{i}"][sel]))
        pair = (axes[2 * i - 2], axes[2 * i - 1])
        plot_calibration_check(d, c, m, omega=w, measured_label="delivered torque τ",
                               axes=pair, title=f"runner{i}: DTC check over the constant-speed "
                                                "segments")
    return fig


def plot_emulation(run, *, measured_offset: Mapping[str, np.ndarray] | None = None,
                   delivered: Mapping[str, np.ndarray] | None = None,
                   title: str | None = None) -> Figure:
    """Fig. 9 (left) and Fig. 10 (right) analogues of a run in one figure.

    Parameters
    ----------
    run : rptcal.runtime.run.Run
        The run.
    measured_offset, delivered : mapping, optional
        See :func:`plot_dtc_check`.
    title : str, optional
        Title.

    Returns
    -------
    Figure
    """
    fig = Figure(figsize=(17, 9), layout="constrained")
    left, right = fig.subfigures(1, 2, width_ratios=(1.3, 1))
    ax_l = left.subplots(3, 1, sharex=True, height_ratios=(3, 3, 2))
    ax_r = right.subplots(4, 1, height_ratios=(3, 2, 3, 2))
    plot_emulation_run(run, axes=ax_l)
    plot_dtc_check(run, measured_offset=measured_offset, delivered=delivered, axes=ax_r)
    if title:
        fig.suptitle(title)
    return fig


def plot_frequency_response(response: Mapping, J_a: Sequence[float] | None = None, *,
                            title: str | None = None) -> Figure:
    """Apparent inertia and damping against frequency, emulated vs hydraulic setup.

    Parameters
    ----------
    response : mapping
        :func:`rptcal.runtime.fidelity.apparent_inertia`'s result (``frequency`` [Hz],
        ``runner1``/``runner2`` with ``J_app``, ``J_app_ref_model`` [kg·m²], ``damping``,
        ``damping_ref_model`` [N·m·s/rad]).
    J_a : (float, float), optional
        The hydraulic setup's inertia, drawn with a ±5 % band [kg·m²].
    title : str, optional
        Title.

    Returns
    -------
    Figure
    """
    f = np.asarray(response["frequency"], dtype=float)
    fig = Figure(figsize=(11, 6.5), layout="constrained")
    ax = fig.subplots(2, 2, sharex=True)
    for col, r in enumerate(("runner1", "runner2")):
        d = response[r]
        a_j, a_c = ax[0, col], ax[1, col]
        if J_a is not None:
            ja = float(J_a[col])
            a_j.axhspan(0.95 * ja, 1.05 * ja, color="0.9", label="J_a ± 5 %")
            a_j.axhline(ja, color="0.5", lw=0.8)
        a_j.semilogx(f, d["J_app"], "o-", color="C0", label="emulated drivetrain")
        a_c.semilogx(f, d["damping"], "o-", color="C0", label="emulated drivetrain")
        if "J_app_ref_model" in d:
            a_j.semilogx(f, d["J_app_ref_model"], "s--", color="C1", label="hydraulic setup")
            a_c.semilogx(f, d["damping_ref_model"], "s--", color="C1", label="hydraulic setup")
        a_j.set_title(r)
        a_j.set_ylabel("apparent inertia Im Z/ω [kg·m²]")
        a_c.set_ylabel("damping Re Z [N·m·s/rad]")
        a_c.set_xlabel("frequency [Hz]")
        a_j.legend(fontsize=8)
        for a in (a_j, a_c):
            a.grid(True, which="both", alpha=0.3)
    fig.suptitle(title or "Apparent inertia and damping against frequency, Z = (τ_h − τ_m)/ω")
    return fig
