"""Figures of a run through zero speed and zero flow (issue #16): pump trip with reverse flow and
rotation, load rejection to runaway, start-up from standstill.

* :func:`plot_transient`: stacked panels over time — (a) the runner speeds, emulated and
  hydraulic-setup reference model, (b) the flow rate, (c) the torques τ_h, the drive setpoints
  τ̂*_r and the AF-PMSM torques τ_m with the drive limit, (d) the heads h1, h2 and their sum;
  zero lines, the trip and the release marked, the spans where the four-quadrant lookup used
  nodes beyond every CFD run (``extrapolated`` = 1, a warning state) shaded, faults marked.
* :func:`plot_operating_path`: the operating point's path over the four-quadrant characteristic
  in the direction coordinates of :mod:`rptcal.four_quadrant` (x the flow angle, ψ the
  speed-ratio angle, in degrees), coloured by time, with the zone boundaries and, given the
  four-quadrant tables, WH of runner 1 as background.
* :func:`transient_reasons`, :func:`transient_summary`, :func:`transient_caption`: whether a run
  is such a transient, its ranges and how much of it lay outside the CFD data.

Outside the stability region λ, ζ, C_h and η are undefined at Q = 0 or ω1 = 0 (NaN in the run);
these figures use only Q, ω, h and τ, which are always finite and signed (SPEC §1, §7.1).
Functions return a matplotlib :class:`~matplotlib.figure.Figure` built without pyplot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap, TwoSlopeNorm
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from rptcal.errors import InputError
from rptcal.four_quadrant import direction, zone_of
from rptcal.report.axes import figure_and_axes

__all__ = ["plot_transient", "plot_operating_path", "operating_path", "transient_reasons",
           "transient_summary", "transient_caption", "run_mode", "STANDSTILL", "PATH_POINTS"]

#: A run starting with |ω1| or |ω2| below this starts from standstill [rad/s]; a speed changes
#: sign when it goes beyond ±this on both sides (encoder jitter around zero does not count).
STANDSTILL = 1.0
#: The flow changes sign when it goes beyond ±max(this share of the run's largest |Q|,
#: :data:`_FLOW_ABS`) on both sides [-].
_FLOW_REL = 0.01
#: Absolute floor of the flow-sign tolerance [m³/s] (far above the old emulator's flow floor of
#: 1e-6 m³/s, far below any operating flow).
_FLOW_ABS = 1e-4
#: Most samples drawn on the operating path (a 60 s run at 1 kHz is thinned evenly) [-].
PATH_POINTS = 4000
_EXTRAP = {"color": "#e6a700", "alpha": 0.16, "lw": 0}
_FAULT = "C3"
_TRIP = "C4"
_LEGEND = {"fontsize": "x-small", "loc": "upper left", "bbox_to_anchor": (1.01, 1.0),
           "borderaxespad": 0.0}


# -- what the run is -------------------------------------------------------------------------


def _col(run, name: str) -> np.ndarray | None:
    return np.asarray(run[name], dtype=float) if name in run.data else None


def _finite_range(*arrays) -> tuple[float, float]:
    v = np.concatenate([np.ravel(a) for a in arrays if a is not None])
    v = v[np.isfinite(v)]
    return (float(v.min()), float(v.max())) if v.size else (math.nan, math.nan)


def _changes_sign(tol: float, *arrays) -> bool:
    """Whether any of the arrays goes beyond +tol and below −tol."""
    for a in arrays:
        if a is None:
            continue
        a = a[np.isfinite(a)]
        if a.size and a.max() > tol and a.min() < -tol:
            return True
    return False


def run_mode(run) -> str | None:
    """The run's mode (``pump``/``turbine``) from its scenario metadata, or None."""
    scen = run.meta.get("scenario")
    mode = scen.get("mode") if isinstance(scen, dict) else None
    return str(mode) if mode is not None else None


def _trip_at(run) -> float | None:
    v = run.meta.get("trip_at")
    return float(v) if v is not None else None


def _flow_tol(run) -> float:
    lo, hi = _finite_range(_col(run, "Q"), _col(run, "Q_ref_model"))
    big = max(abs(lo), abs(hi)) if math.isfinite(lo) else 0.0
    return max(_FLOW_REL * big, _FLOW_ABS)


def transient_reasons(run) -> list[str]:
    """Why a run is a transient through zero, or ``[]`` for an ordinary run.

    A run counts when its metadata holds a ``trip_at`` time (SPEC §7.1), when a speed or the
    flow changes sign before the release, if any (emulated or in the hydraulic-setup reference
    model; beyond ±:data:`STANDSTILL` for speeds and ±1 % of the largest |Q| for the flow), or
    when it starts from |ω| < :data:`STANDSTILL`. After a release τ_h and τ_m are zero, so a
    flow that then reverses (the coast-down of Fig. 9) does not make a run a transient.

    Parameters
    ----------
    run : rptcal.runtime.run.Run
        The run.

    Returns
    -------
    list of str
        Short phrases (``"trip at 2 s"``, ``"Q changes sign"``, ``"ω1 changes sign"``,
        ``"starts from standstill"``).
    """
    out = []
    trip = _trip_at(run)
    if trip is not None:
        out.append(f"trip at {trip:g} s")
    t = np.asarray(run["t"], dtype=float)
    # after a release τ_h and τ_m are zero: what the water does then is not emulated
    live = t < run.release_at if run.release_at is not None else np.ones(t.size, dtype=bool)

    def cols(*names):
        arrays = (_col(run, n) for n in names)
        return [a[live] for a in arrays if a is not None]

    if _changes_sign(_flow_tol(run), *cols("Q", "Q_ref_model")):
        out.append("Q changes sign")
    for i in (1, 2):
        if _changes_sign(STANDSTILL, *cols(f"omega{i}", f"omega{i}_ref_model")):
            out.append(f"ω{i} changes sign")
    if len(run) and any(abs(float(run[c][0])) < STANDSTILL for c in ("omega1", "omega2")):
        out.append("starts from standstill")
    return out


def _spans(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Contiguous spans where ``mask`` holds: (first sample, the sample after the last) [s]."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [(float(t[a]), float(t[min(b, t.size - 1)])) for a, b in zip(starts, stops, strict=True)]


def _extrapolated(run) -> np.ndarray:
    if "extrapolated" not in run.data:
        return np.zeros(len(run), dtype=bool)
    return np.asarray(run["extrapolated"]) != 0


def transient_summary(run) -> dict[str, Any]:
    """The numbers of a transient: ranges, time outside the CFD data, faults.

    Parameters
    ----------
    run : rptcal.runtime.run.Run
        The run.

    Returns
    -------
    dict
        ``reasons`` (:func:`transient_reasons`); ``Q_min``, ``Q_max`` [m³/s], ``omega1_min`` …
        ``omega2_max`` [rad/s] (emulated); ``extrapolated_share`` (share of samples with
        ``extrapolated`` = 1) [-], ``extrapolated_spans`` [(s, s)]; ``has_extrapolated``
        (whether the run holds the column); ``fault`` ((t [s], code) of the first fault, or
        None); ``trip_at``, ``release_at`` [s] or None; ``description`` (the scenario's, or "").
    """
    t = np.asarray(run["t"], dtype=float)
    ext = _extrapolated(run)
    out: dict[str, Any] = {"reasons": transient_reasons(run)}
    for name in ("Q", "omega1", "omega2"):
        out[f"{name}_min"], out[f"{name}_max"] = _finite_range(_col(run, name))
    out["extrapolated_share"] = float(np.mean(ext)) if ext.size else 0.0
    out["extrapolated_spans"] = _spans(t, ext)
    out["has_extrapolated"] = "extrapolated" in run.data
    out["fault"] = run.first_fault()
    out["trip_at"] = _trip_at(run)
    out["release_at"] = run.release_at
    scen = run.meta.get("scenario")
    out["description"] = str(scen.get("description", "")) if isinstance(scen, dict) else ""
    return out


def transient_caption(summary: dict[str, Any]) -> str:
    """One paragraph (plain text) on a transient: what it is, its ranges, whether it stayed in
    the CFD data and whether it faulted (from :func:`transient_summary`)."""
    s = summary
    what = s["description"] or "transient run"
    text = (f"{what[0].upper()}{what[1:]} ({'; '.join(s['reasons']) or 'no zero crossing'}). "
            f"Q from {s['Q_min']:.4g} to {s['Q_max']:.4g} m³/s, ω1 from {s['omega1_min']:.4g} to "
            f"{s['omega1_max']:.4g} rad/s, ω2 from {s['omega2_min']:.4g} to "
            f"{s['omega2_max']:.4g} rad/s. ")
    if not s["has_extrapolated"]:
        text += "The run file does not say whether the lookup left the CFD data (no "
        text += "'extrapolated' column). "
    elif s["extrapolated_share"] == 0.0:
        text += "The operating point stayed within the CFD data throughout. "
    else:
        spans = s["extrapolated_spans"]
        shown = ", ".join(f"{a:.2f}–{b:.2f} s" for a, b in spans[:3])
        more = f" and {len(spans) - 3} more" if len(spans) > 3 else ""
        text += (f"The operating point left the CFD data for {100 * s['extrapolated_share']:.1f} % "
                 f"of the samples ({shown}{more}, shaded): there the four-quadrant tables are "
                 "the documented extension (a warning state, not a fault). ")
    if s["fault"] is None:
        text += "No fault."
    else:
        text += f"Fault code {s['fault'][1]} from t = {s['fault'][0]:.3f} s (red)."
    return text


# -- the time series -------------------------------------------------------------------------


def _events(ax: Axes, run, spans, fault_spans, *, label: bool) -> None:
    """Zero line, trip, release, fault lines and the shaded spans on one time axis."""
    ax.axhline(0.0, color="0.35", lw=0.8, zorder=1)
    for k, (a, b) in enumerate(spans):
        ax.axvspan(a, b, **_EXTRAP, zorder=0,
                   label="extrapolated (beyond every CFD run)" if label and k == 0 else None)
    for k, (a, b) in enumerate(fault_spans):
        ax.axvspan(a, b, color=_FAULT, alpha=0.07, lw=0, zorder=0,
                   label="fault" if label and k == 0 else None)
    trip = _trip_at(run)
    if trip is not None:
        ax.axvline(trip, color=_TRIP, lw=1.1, ls="-.", label="trip (τ_m → 0)" if label else None)
    if run.release_at is not None:
        ax.axvline(run.release_at, color="0.45", lw=1.0, ls=":",
                   label="release (τ_m, τ_h → 0)" if label else None)
    fault = run.first_fault()
    if fault is not None:
        ax.axvline(fault[0], color=_FAULT, lw=1.0)


def plot_transient(run, *, rig=None, axes: Sequence[Axes] | None = None,
                   title: str | None = None) -> Figure:
    """Speeds, flow, torques and heads of a run through zero against time.

    Parameters
    ----------
    run : rptcal.runtime.run.Run
        The run (SPEC §6 columns; ``extrapolated`` and the ``*_ref_model`` columns where present).
    rig : rptcal.rig.Rig, optional
        The rig, for the drive limit ±``limits.torque_max`` drawn in the torque panel [N·m].
    axes : four Axes, optional
        Draw into these (speeds, flow, torques, heads).
    title : str, optional
        Title.

    Returns
    -------
    Figure
    """
    fig, axes = figure_and_axes(axes, (11, 11), 4, 1, title=title, sharex=True,
                                height_ratios=(3, 2, 3, 2))
    ax_w, ax_q, ax_t, ax_h = axes
    t = np.asarray(run["t"], dtype=float)
    spans = _spans(t, _extrapolated(run))
    fault_spans = _spans(t, np.asarray(run["fault"]) != 0)
    for i, c, dark in ((1, "C0", "#0b3d6b"), (2, "C1", "#8a3b00")):
        ax_w.plot(t, run[f"omega_ref{i}"], color=c, lw=0.8, ls="--", alpha=0.6,
                  label=f"ω{i} reference")
        ax_w.plot(t, run[f"omega{i}_ref_model"], color=dark, lw=1.0, ls=":",
                  label=f"ω{i} hydraulic setup (model)")
        ax_w.plot(t, run[f"omega{i}"], color=c, lw=1.3, label=f"ω{i} emulated")
        ax_t.plot(t, run[f"tau_h{i}"], color=dark, lw=1.3, label=f"τ_h{i} (hydraulic, emulated)")
        ax_t.plot(t, run[f"tau_set{i}"], color=c, lw=0.9, ls="--", alpha=0.85,
                  label=f"τ̂*_r{i} (drive setpoint)")
        ax_t.plot(t, run[f"tau_m{i}"], color=c, lw=1.0, ls=":", label=f"τ_m{i} (AF-PMSM, braking +)")
        ax_h.plot(t, run[f"h{i}"], color=c, lw=1.2, label=f"h{i}")
    ax_q.plot(t, run["Q_ref_model"], color="0.25", lw=1.0, ls=":", label="Q hydraulic setup (model)")
    ax_q.plot(t, run["Q"], color="C2", lw=1.3, label="Q emulated")
    ax_h.plot(t, np.asarray(run["h1"], dtype=float) + np.asarray(run["h2"], dtype=float),
              color="k", lw=1.0, label="h1 + h2")
    scen = run.meta.get("scenario")
    if isinstance(scen, dict) and scen.get("fallhead") is not None:
        ax_h.axhline(float(scen["fallhead"]), color="0.5", lw=0.9, ls="--",
                     label=f"fallhead Δh = {float(scen['fallhead']):g} m")
    if rig is not None:
        lim = float(rig.limits.torque_max)
        for sign in (1.0, -1.0):
            ax_t.axhline(sign * lim, color=_FAULT, lw=0.9, ls=(0, (6, 3)), alpha=0.7,
                         label=f"drive limit ±{lim:g} N·m" if sign > 0 else None)
    for ax in axes:
        _events(ax, run, spans, fault_spans, label=ax is ax_w)
        ax.grid(True, alpha=0.3)
        ax.legend(**_LEGEND)
    fault = run.first_fault()
    if fault is not None:
        ax_w.annotate(f"fault {fault[1]}", (fault[0], 1.0), xycoords=("data", "axes fraction"),
                      xytext=(3, -3), textcoords="offset points", color=_FAULT,
                      fontsize="small", va="top")
    ax_w.set_ylabel("speed ω [rad/s]")
    ax_q.set_ylabel("flow rate Q [m³/s]")
    ax_t.set_ylabel("torque [N·m]")
    ax_h.set_ylabel("head [m]")
    ax_h.set_xlabel("time t [s]")
    for ax, tag in zip(axes, "abcd", strict=True):
        ax.text(0.005, 0.97, f"({tag})", transform=ax.transAxes, va="top", fontsize="small",
                fontweight="bold")
    return fig


# -- the path over the characteristic --------------------------------------------------------


def operating_path(run, rig, *, reference: bool = False):
    """The operating point's direction (x, ψ) over time, in degrees (:func:`rptcal.four_quadrant.
    direction`).

    Parameters
    ----------
    run : rptcal.runtime.run.Run
        The run.
    rig : rptcal.rig.Rig
        R = ``machine.runner_radius`` [m] and A = ``machine.runner_area`` [m²].
    reference : bool
        The hydraulic-setup reference model's path (``Q_ref_model``, ``omega*_ref_model``).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, numpy.ndarray)
        t [s], x [deg] ∈ [−90, 90], ψ [deg] ∈ [−180, 180]; NaN where nothing moves (N² = 0:
        no direction).
    """
    sfx = "_ref_model" if reference else ""
    q = np.asarray(run["Q" + sfx], dtype=float)
    w1 = np.asarray(run["omega1" + sfx], dtype=float)
    w2 = np.asarray(run["omega2" + sfx], dtype=float)
    R, A = float(rig.machine.runner_radius), float(rig.machine.runner_area)
    x, psi = direction(q, w1, w2, R, A)
    still = (q == 0.0) & (w1 == 0.0) & (w2 == 0.0)
    x = np.where(still, np.nan, np.degrees(x))
    psi = np.where(still, np.nan, np.degrees(psi))
    return np.asarray(run["t"], dtype=float), x, psi


def _segments(x: np.ndarray, psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Line segments of a path with the ψ wrap (±180°) and missing points cut out, and the
    index of each segment's first point."""
    pts = np.column_stack([x, psi])
    seg = np.stack([pts[:-1], pts[1:]], axis=1)
    ok = np.all(np.isfinite(seg), axis=(1, 2)) & (np.abs(np.diff(psi)) < 180.0)
    return seg[ok], np.flatnonzero(ok)


def _thin(n: int, keep: Sequence[int]) -> np.ndarray:
    """At most :data:`PATH_POINTS` evenly spaced sample indices, plus ``keep``."""
    step = max(1, int(math.ceil(n / PATH_POINTS)))
    idx = np.arange(0, n, step)
    return np.unique(np.concatenate([idx, [n - 1], np.asarray(keep, dtype=int)]))


def _background(ax: Axes, fig: Figure, table) -> None:
    """WH of one runner's four-quadrant table over (x, ψ) [deg], extension nodes hatched."""
    X, P = np.meshgrid(np.degrees(table.x), np.degrees(table.psi))
    wh = np.asarray(table.WH, dtype=float)
    lim = float(np.max(np.abs(wh))) or 1.0
    lo, hi = float(np.min(wh)), float(np.max(wh))
    norm = TwoSlopeNorm(0.0, min(lo, -1e-3 * lim), max(hi, 1e-3 * lim))
    # a pale diverging map (opaque: a translucent Gouraud mesh shows its triangles' seams)
    pale = ListedColormap(0.55 * colormaps["RdBu_r"](np.linspace(0.0, 1.0, 256)) + 0.45)
    mesh = ax.pcolormesh(X, P, wh, shading="gouraud", cmap=pale, norm=norm, zorder=0,
                         rasterized=True)
    cs = ax.contour(X, P, wh, levels=9, colors="0.45", linewidths=0.5, zorder=1)
    ax.clabel(cs, fontsize=6, fmt="%.2g")
    src = np.asarray(table.source, dtype=float)
    if np.any(src > 0) and np.any(src == 0):
        hatch = ax.contourf(X, P, src, levels=[0.5, 1.5], colors="none", hatches=["//"],
                            zorder=1)
        hatch.set_edgecolor("0.6")
        hatch.set_linewidth(0.0)
    fig.colorbar(mesh, ax=ax, label="WH runner 1 [-] (h = N²·WH/(2g))", shrink=0.8, pad=0.01)


def _zones(ax: Axes) -> None:
    """Zone boundaries (x = 0; ω1 = 0 at ψ = ±90°; ω2 = 0 at ψ = 0, ±180°) and zone names."""
    ax.axvline(0.0, color="k", lw=1.0, zorder=2)
    for p in (-90.0, 90.0):
        ax.axhline(p, color="k", lw=1.0, ls="--", zorder=2)
    for p in (-180.0, 0.0, 180.0):
        ax.axhline(p, color="k", lw=1.0, ls=":", zorder=2)
    ax.text(0.0, 0.005, " Q = 0", transform=ax.get_xaxis_transform(), fontsize="x-small",
            va="bottom", ha="left", zorder=2)
    for p, name in ((90.0, "ω1 = 0"), (-90.0, "ω1 = 0"), (0.0, "ω2 = 0"), (180.0, "ω2 = 0"),
                    (-180.0, "ω2 = 0")):
        ax.text(0.995, p, name, transform=ax.get_yaxis_transform(), fontsize="x-small",
                va="bottom" if p < 180.0 else "top", ha="right", zorder=2)
    short = {"normal": "normal", "reverse_flow": "reverse flow", "reverse_both":
             "reverse flow and rotation", "reverse_rotation": "reverse rotation",
             "counter_rotation": "counter-rotation"}
    for xc in (-45.0, 45.0):
        for pc in (-135.0, -45.0, 45.0, 135.0):
            z = str(zone_of(math.radians(xc), math.radians(pc)))
            ax.text(xc, pc, short[z], fontsize="x-small", color="0.25", ha="center",
                    va="center", alpha=0.8, zorder=2,
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.6})


def plot_operating_path(run, rig, *, four_quadrant=None, mode: str | None = None,
                        ax: Axes | None = None, title: str | None = None) -> Figure:
    """The operating point's path over the four-quadrant characteristic, coloured by time.

    The direction of the velocity vector (c_m, U1, U2) = (Q/A, R·ω1, R·ω2) in the mode's frame
    (:mod:`rptcal.four_quadrant`): x = atan2(c_m, √(U1² + U2²)) horizontally, ψ = atan2(ω2, ω1)
    vertically, both in degrees. The normal zone (the stability region of the C_h/η tables) is
    x > 0, 0° < ψ < 90°. The hydraulic-setup reference model's path is drawn thin and grey;
    start, trip, release and end are marked.

    Parameters
    ----------
    run : rptcal.runtime.run.Run
        The run.
    rig : rptcal.rig.Rig
        The rig (runner radius and area).
    four_quadrant : rptcal.tables.four_quadrant.FourQuadrant, optional
        The run's mode's four-quadrant tables: WH of runner 1 drawn as background, the extension
        nodes hatched.
    mode : {"pump", "turbine"}, optional
        The frame (the run's scenario mode when omitted); must match ``four_quadrant.mode``.
    ax : Axes, optional
        Draw into this.
    title : str, optional
        Title.

    Returns
    -------
    Figure

    Raises
    ------
    InputError
        If the tables are of another mode than the run.
    """
    mode = mode or run_mode(run) or (four_quadrant.mode if four_quadrant is not None else None)
    if four_quadrant is not None and four_quadrant.mode != mode:
        raise InputError(f"operating path: the four-quadrant tables are of {four_quadrant.mode} "
                         f"mode, the run is in the {mode} frame")
    own = ax is None
    fig, ax = figure_and_axes(ax, (9.5, 7.5), title=title)
    if four_quadrant is not None:
        _background(ax, fig, four_quadrant.runner1)
    _zones(ax)
    t, x, psi = operating_path(run, rig)
    events = {"start": 0, "end": t.size - 1}
    trip = _trip_at(run)
    for key, at in (("trip", trip), ("release", run.release_at)):
        if at is not None:
            events[key] = int(min(np.searchsorted(t, at - 1e-12), t.size - 1))
    idx = _thin(t.size, list(events.values()))
    _, xr, pr = operating_path(run, rig, reference=True)
    seg_r, _ = _segments(xr[idx], pr[idx])
    if len(seg_r):
        ax.add_collection(LineCollection(seg_r, colors="0.35", linewidths=1.0, alpha=0.8,
                                         zorder=3, label="hydraulic setup (model)"))
    seg, first = _segments(x[idx], psi[idx])
    lc = LineCollection(seg, cmap="viridis", linewidths=2.0, zorder=4, label="emulated")
    lc.set_array(t[idx][first] if len(first) else np.zeros(0))
    lc.set_clim(float(t[0]), float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1.0)
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, label="time t [s]", pad=0.01)
    # the start drawn large and hollow: a trip or release often sits on the same point
    marks = {"start": ("o", "none", 13), "trip": ("D", _TRIP, 7), "release": ("s", "0.55", 7),
             "end": ("X", _FAULT, 9)}
    for key, k in events.items():
        if np.isfinite(x[k]) and np.isfinite(psi[k]):
            m, c, size = marks[key]
            ax.plot(x[k], psi[k], m, mfc=c, ms=size, mec="k", mew=1.0, zorder=5,
                    label=f"{key} (t = {t[k]:.2f} s)")
    ext = _extrapolated(run)[idx]
    seg_e, _ = _segments(np.where(ext, x[idx], np.nan), psi[idx])
    if len(seg_e):
        ax.add_collection(LineCollection(seg_e, colors=_EXTRAP["color"], linewidths=7.0,
                                         alpha=0.5, zorder=3.5, capstyle="round",
                                         label="extrapolated (beyond every CFD run)"))
    extra = []
    if four_quadrant is not None and np.any(np.asarray(four_quadrant.runner1.source) > 0):
        extra.append(Patch(fc="none", hatch="//", ec="0.6", label="table extension (no CFD data)"))
    ax.set_xlim(-90.0, 90.0)
    ax.set_ylim(-180.0, 180.0)
    ax.set_xticks(np.arange(-90, 91, 30))
    ax.set_yticks(np.arange(-180, 181, 45))
    ax.set_xlabel("flow angle x = atan2(Q/A, R·√(ω1² + ω2²)) [deg]")
    ax.set_ylabel("speed-ratio angle ψ = atan2(ω2, ω1) [deg]")
    ax.grid(True, alpha=0.2)
    ax.legend(handles=ax.get_legend_handles_labels()[0] + extra, fontsize="x-small", loc="upper left",
              bbox_to_anchor=(0.0, -0.09), ncol=3, borderaxespad=0.0)
    if title is None and own:
        fig.suptitle(f"Operating point over the four-quadrant characteristic"
                     f"{f' ({mode} frame)' if mode else ''}")
    return fig
