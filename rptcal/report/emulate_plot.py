"""Figures of an emulation run: the paper's Fig. 9 and Fig. 10 analogues.

* :func:`plot_emulation_run` (Fig. 9): the runner speeds (emulated, hydraulic-setup reference
  model, speed reference); the emulated hydraulic torques τ_h drawn on top of the runner torque
  setpoints τ̂_r (eq. 9), which are drawn as their raw 1 kHz band and a 50 ms moving mean; the
  difference τ̂_r − τ_h (the inertia torque in transients, the friction correction τ_fb − τ_fa in
  steady state); and the flow rate (emulated and reference), with an explanation where the
  emulated flow sits at its floor.
* :func:`plot_dtc_check` (Fig. 10): for every constant-speed segment (one category per speed
  setpoint), the runner torque setpoint τ̂_r, the DTC-calibrated setpoint τ̂*_r sent to the drive
  and the torque the drive delivered, grouped side by side, and their deviations from τ̂_r.
* :func:`plot_emulation`: both in one figure (``rptcal emulate --plot``).

Functions take a :class:`rptcal.runtime.run.Run` and return a matplotlib
:class:`~matplotlib.figure.Figure` built without pyplot; they can also draw into given axes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from rptcal.report.axes import figure_and_axes

__all__ = ["plot_emulation_run", "plot_dtc_check", "plot_emulation", "plot_frequency_response",
           "moving_mean", "flow_floor_note", "FILTER_WINDOW"]

#: Window of the moving mean drawn over the raw runner torque setpoints [s].
FILTER_WINDOW = 0.05


def moving_mean(t, y, window: float = FILTER_WINDOW) -> np.ndarray:
    """The centred moving mean of a sampled signal (NaN samples are skipped).

    Parameters
    ----------
    t : array_like
        Sample times, increasing [s].
    y : array_like
        The signal.
    window : float
        Width of the window [s]; a window of one sample or less returns ``y``.

    Returns
    -------
    numpy.ndarray
        The filtered signal, same length as ``y``.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.size < 3:
        return y.copy()
    dt = float(np.median(np.diff(t))) if t.size > 1 else window
    n = int(round(window / dt)) if dt > 0 else 1
    if n <= 1:
        return y.copy()
    ok = np.isfinite(y)
    v = np.where(ok, y, 0.0)
    kernel = np.ones(n)
    s = np.convolve(v, kernel, mode="same")
    c = np.convolve(ok.astype(float), kernel, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(c > 0, s / np.maximum(c, 1.0), np.nan)


def flow_floor_note(run) -> dict | None:
    """Where the emulated flow sits at the emulator's floor, and why, or ``None``.

    The emulator's flow model holds Q at a tiny positive floor
    (:data:`rptcal.runtime.rpt.Q_FLOOR`) instead of reversing it; there λ = R·ω/(Q/A) reads
    10⁵ or more, far outside every table. A run whose emulated flow does reverse (the
    four-quadrant emulator of issue #16) has no such floor: None.

    Parameters
    ----------
    run : rptcal.runtime.run.Run
        The run.

    Returns
    -------
    dict or None
        ``t_start`` [s] (first sample at the floor), ``duration`` [s], ``floor`` [m³/s],
        ``lambda_max`` (largest λ1, λ2 there) [-], ``fault`` (whether the fault flag is set
        there), ``after_release`` (bool), ``reference_reverses`` (the hydraulic-setup model's
        flow turns negative) and ``text``, a sentence for a caption.
    """
    from rptcal.runtime.rpt import Q_FLOOR

    q = np.asarray(run["Q"], dtype=float)
    t = np.asarray(run["t"], dtype=float)
    if np.any(q < -2.0 * Q_FLOOR):
        return None     # the emulated flow reverses (issue #16): no floor holds it
    at = q <= 2.0 * Q_FLOOR
    if not np.any(at):
        return None
    k = int(np.flatnonzero(at)[0])
    lams = np.abs(np.concatenate([np.asarray(run["lambda1"], dtype=float)[at],
                                  np.asarray(run["lambda2"], dtype=float)[at]]))
    lams = lams[np.isfinite(lams)]
    lam = float(lams.max()) if lams.size else math.nan    # NaN: λ undefined there
    fault = bool(np.any(np.asarray(run["fault"])[at] != 0))
    released = run.release_at is not None and t[k] >= run.release_at
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    ref_rev = "Q_ref_model" in run.data and bool(np.any(np.asarray(run["Q_ref_model"])[at] < 0))
    text = (f"From t = {t[k]:.2f} s the emulated flow is held at its floor Q = {Q_FLOOR:g} m³/s "
            "(the emulator's flow model does not reverse the flow"
            + ("; the hydraulic-setup model's flow does reverse" if ref_rev else "") + "), so "
            f"λ = R·ω/(Q/A) reads up to {lam:.2g} there, far outside the tables. ")
    if released:
        text += (f"This is after the release at {run.release_at:g} s: τ_h is zero by then and "
                 "the stability-limit check is off, so no fault is raised (fault = "
                 f"{'set' if fault else '0'}); the values of λ, C_h and η there mean nothing.")
    else:
        text += ("The fault flag is " + ("set" if fault else "not set") + " there.")
    return {"t_start": float(t[k]), "duration": float(np.count_nonzero(at) * dt),
            "floor": float(Q_FLOOR), "lambda_max": lam, "fault": fault,
            "after_release": bool(released), "reference_reverses": ref_rev, "text": text}


def _release(ax: Axes, run) -> None:
    if run.release_at is not None:
        ax.axvline(run.release_at, color="0.5", lw=0.8, ls=":")


def plot_emulation_run(run, *, axes: Sequence[Axes] | None = None,
                       title: str | None = None,
                       friction_offset: Mapping[str, np.ndarray] | None = None,
                       window: float = FILTER_WINDOW) -> Figure:
    """Speeds, torques, their difference and flow of a run against time (paper Fig. 9).

    Parameters
    ----------
    run : rptcal.runtime.run.Run
        The run.
    axes : four Axes, optional
        Draw into these (speeds, torques, τ̂_r − τ_h, flow).
    title : str, optional
        Title.
    friction_offset : mapping, optional
        ``{"runner1": array, "runner2": array}``, the friction term τ_fb − τ_fa of eq. (9) per
        sample [N·m], drawn in the difference panel (the steady-state value of τ̂_r − τ_h).
    window : float
        Width of the moving mean drawn over τ̂_r [s].

    Returns
    -------
    Figure
    """
    fig, axes = figure_and_axes(axes, (10, 10.5), 4, 1, title=title, sharex=True,
                                height_ratios=(3, 3, 2, 2))
    ax_w, ax_t, ax_d, ax_q = axes
    t = run["t"]
    ms = f"{window * 1e3:g} ms"
    for i, c, dark in ((1, "C0", "#0b3d6b"), (2, "C1", "#8a3b00")):
        ax_w.plot(t, run[f"omega_ref{i}"], color=c, lw=0.8, ls="--", alpha=0.7,
                  label=f"ω{i} reference")
        ax_w.plot(t, run[f"omega{i}_ref_model"], color="0.3", lw=1.0, ls=":",
                  label=f"ω{i} hydraulic setup (model)")
        ax_w.plot(t, run[f"omega{i}"], color=c, lw=1.2, label=f"ω{i} emulated")
        tr = np.asarray(run[f"tau_r{i}"], dtype=float)
        th = np.asarray(run[f"tau_h{i}"], dtype=float)
        tr_f = moving_mean(t, tr, window)
        ax_t.plot(t, tr, color=c, lw=0.5, alpha=0.22, zorder=1, label=f"τ̂_r{i} raw (1 kHz)")
        ax_t.plot(t, tr_f, color=c, lw=1.3, zorder=2, label=f"τ̂_r{i} (eq. 9), {ms} mean")
        ax_t.plot(t, th, color=dark, lw=1.1, ls="--", zorder=3, label=f"τ_h{i}")
        ax_d.plot(t, moving_mean(t, tr - th, window), color=c, lw=1.2,
                  label=f"τ̂_r{i} − τ_h{i} ({ms} mean)")
        if friction_offset is not None and f"runner{i}" in friction_offset:
            ax_d.plot(t, friction_offset[f"runner{i}"], color=dark, lw=1.0, ls=":",
                      label=f"τ_fb{i} − τ_fa{i} (eq. 9 friction term)")
    ax_q.plot(t, run["Q_ref_model"], color="0.3", lw=1.0, ls=":", label="hydraulic setup (model)")
    ax_q.plot(t, run["Q"], color="C2", lw=1.2, label="emulated")
    note = flow_floor_note(run)
    if note is not None:
        ax_q.axvspan(note["t_start"], float(t[-1]), color="C3", alpha=0.08, lw=0)
        ax_q.annotate(f"Q at its floor ({note['floor']:g} m³/s) from {note['t_start']:.2f} s:\n"
                      f"λ up to {note['lambda_max']:.1g}, outside the tables"
                      + (";\nafter the release, no fault" if note["after_release"] else ""),
                      (note["t_start"], 0.0), xytext=(-8, 14), textcoords="offset points",
                      ha="right", fontsize="x-small", color="C3",
                      arrowprops={"arrowstyle": "->", "color": "C3", "lw": 0.8})
    ax_w.set_ylabel("speed [rad/s]")
    ax_t.set_ylabel("torque [N·m]")
    ax_d.set_ylabel("τ̂_r − τ_h [N·m]\n(linear within ±10)")
    # symlog: the friction offset of a few N·m in steady state and the inertia torque of
    # hundreds in the transients are both readable
    ax_d.set_yscale("symlog", linthresh=10.0, linscale=1.5)
    ax_q.set_ylabel("flow rate Q [m³/s]")
    ax_q.set_xlabel("time [s]")
    for ax in axes:
        _release(ax, run)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", ncol=2 if ax is not ax_t else 3, loc="best")
    if run.release_at is not None:
        ax_w.annotate("release (τ_m, τ_h → 0)", (run.release_at, 0.02), xycoords=("data", "axes "
                      "fraction"), xytext=(3, 0), textcoords="offset points", fontsize="x-small",
                      color="0.4")
    fault = run.first_fault()
    if fault is not None:
        for ax in axes:
            ax.axvline(fault[0], color="C3", lw=1.0)
        ax_w.annotate(f"fault {fault[1]}", (fault[0], ax_w.get_ylim()[1]), color="C3",
                      fontsize="small", va="top")
    return fig


def _segment_means(run, sensor_of, windows):
    """Per steady window and runner: means of τ̂_r, τ̂*_r, the delivered torque and ω."""
    t = run["t"]
    rows = []
    for t0, t1 in windows:
        sel = (t >= t0 - 1e-12) & (t < t1 - 1e-12)
        if not np.any(sel):
            continue
        row = {"t_start": t0, "t_end": t1}
        for i in (1, 2):
            row[i] = (float(np.mean(run[f"tau_r{i}"][sel])), float(np.mean(run[f"tau_set{i}"][sel])),
                      float(np.mean(sensor_of(i)[sel])), float(np.mean(run[f"omega{i}"][sel])))
        rows.append(row)
    return rows


def plot_dtc_check(run, *, measured_offset: Mapping[str, np.ndarray] | None = None,
                   delivered: Mapping[str, np.ndarray] | None = None,
                   axes: Sequence[Axes] | None = None, title: str | None = None) -> Figure:
    """The DTC calibration over the constant-speed segments of a run (paper Fig. 10).

    One category per constant-speed segment (speed setpoint), in the order of the run; per
    category and runner, side by side: the runner torque setpoint τ̂_r (the desired torque), the
    calibrated setpoint τ̂*_r and the torque delivered, means over the segment's settled window.
    Below each, their deviations from τ̂_r, so that errors of a few N·m stay visible beside
    setpoints of hundreds.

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
    fig, axes = figure_and_axes(axes, (10, 8.5), 4, 1, title=title, title_on_axes=False,
                                height_ratios=(3, 2, 3, 2))
    t = run["t"]

    def sensor_of(i: int) -> np.ndarray:
        if delivered is not None:
            return np.asarray(delivered[f"runner{i}"], dtype=float)
        s = run[f"tau{i}"] if f"tau{i}" in run.data else np.full(t.shape, np.nan)
        if measured_offset is not None:
            s = s + measured_offset[f"runner{i}"]
        return s

    rows = _segment_means(run, sensor_of, [(s["t_start"], s["t_end"]) for s in run.steady()])
    x = np.arange(len(rows), dtype=float)
    off = 0.22
    for i in (1, 2):
        top, bottom = axes[2 * i - 2], axes[2 * i - 1]
        d, c, m, w = (np.array([r[i][k] for r in rows]) for k in range(4))
        top.plot(x - off, d, "o", ms=6, mfc="none", mew=1.4, color="C0", clip_on=False,
                 label="setpoint τ̂_r (desired)", zorder=3)
        top.plot(x, c, "x", ms=6, mew=1.4, color="C1", clip_on=False,
                 label="calibrated setpoint τ̂*_r", zorder=3)
        top.plot(x + off, m, "s", ms=4.5, color="C2", clip_on=False,
                 label="delivered torque τ", zorder=3)
        bottom.axhline(0.0, color="0.6", lw=0.8)
        bottom.plot(x - off / 2, c - d, "x", ms=6, mew=1.4, color="C1", clip_on=False,
                    label="τ̂*_r − τ̂_r")
        bottom.plot(x + off / 2, m - d, "s", ms=4.5, color="C2", clip_on=False,
                    label="τ − τ̂_r")
        labels = [f"ω{i} ≈ {wk:.1f} rad/s\n{r['t_start']:.1f}–{r['t_end']:.1f} s"
                  for wk, r in zip(w, rows, strict=True)]
        for ax in (top, bottom):
            ax.set_xticks(x, labels if ax is bottom else [""] * len(x))
            ax.set_xlim(-0.6, max(len(rows) - 0.4, 0.6))
            ax.margins(y=0.18)
            ax.grid(True, axis="y", alpha=0.3)
            for k in x[:-1]:
                ax.axvline(k + 0.5, color="0.85", lw=0.6, zorder=0)
            ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.005, 1.0),
                      borderaxespad=0.0)
        top.set_ylabel("torque [N·m]")
        bottom.set_ylabel("deviation [N·m]")
        top.set_title(f"runner{i}: per speed setpoint (constant-speed segment)", loc="left",
                      fontsize="medium")
        if not rows:
            top.text(0.5, 0.5, "no constant-speed segment", transform=top.transAxes,
                     ha="center", va="center", color="0.4")
    return fig


def plot_emulation(run, *, measured_offset: Mapping[str, np.ndarray] | None = None,
                   delivered: Mapping[str, np.ndarray] | None = None,
                   title: str | None = None,
                   friction_offset: Mapping[str, np.ndarray] | None = None) -> Figure:
    """Fig. 9 (left) and Fig. 10 (right) analogues of a run in one figure.

    Parameters
    ----------
    run : rptcal.runtime.run.Run
        The run.
    measured_offset, delivered : mapping, optional
        See :func:`plot_dtc_check`.
    friction_offset : mapping, optional
        See :func:`plot_emulation_run`.
    title : str, optional
        Title.

    Returns
    -------
    Figure
    """
    fig = Figure(figsize=(18, 10.5), layout="constrained")
    left, right = fig.subfigures(1, 2, width_ratios=(1.3, 1))
    ax_l = left.subplots(4, 1, sharex=True, height_ratios=(3, 3, 2, 2))
    ax_r = right.subplots(4, 1, height_ratios=(3, 2, 3, 2))
    plot_emulation_run(run, axes=ax_l, friction_offset=friction_offset)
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
        ``damping_ref_model`` [N·m·s/rad]; optionally ``J_pmsm_seen`` (+ ``_ref_model``), what
        the AF-PMSM sees, water column included, drawn thin).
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
        if "J_pmsm_seen" in d:
            a_j.semilogx(f, d["J_pmsm_seen"], "-", color="C0", lw=0.8, alpha=0.6,
                         label="seen by the AF-PMSM, emulated (water included)")
            if "J_pmsm_seen_ref_model" in d:
                a_j.semilogx(f, d["J_pmsm_seen_ref_model"], "--", color="C1", lw=0.8, alpha=0.6,
                             label="seen by the AF-PMSM, hydraulic setup")
        a_j.set_title(r)
        a_j.set_ylabel("apparent inertia Im Z/ω [kg·m²]")
        a_c.set_ylabel("damping Re Z [N·m·s/rad]")
        a_c.set_xlabel("frequency [Hz]")
        a_j.legend(fontsize=8)
        for a in (a_j, a_c):
            a.grid(True, which="both", alpha=0.3)
    fig.suptitle(title or "Apparent inertia and damping against frequency: hydraulic setup "
                 "Z = (τ_h − τ_m)/ω, emulated Z + Δ(−τ_m/ω)")
    return fig
