"""Figures of a bundle and of emulation runs, built from the bundle's groups alone.

Each function takes a :class:`rptcal.bundle.Bundle` (or a run) and returns a matplotlib
:class:`~matplotlib.figure.Figure`, or ``None`` when the bundle lacks the groups it needs. The
drawing itself lives in the concept modules (``tables_plot``, ``friction_plot``, ``dtc_plot``,
``emulate_plot``); this module only maps bundle groups onto their arguments.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from rptcal.bundle.layout import FRICTION_TABLES, has_tables
from rptcal.friction import FrictionTable


def tables_figure(bundle) -> Figure | None:
    """Fig. 4 analogue: C_h and η against λ, one line per ζ, both modes."""
    from rptcal.report.tables_plot import plot_tables

    if not has_tables(bundle.tree):
        return None
    return plot_tables(bundle.tables, title="C_h and η tables (Fig. 4 analogue)", points=True,
                       limits=True)


def four_quadrant_figures(bundle) -> dict[str, tuple[Figure, tuple[str, ...]]]:
    """Per mode with four-quadrant tables: their figure and the zones they extend (issue #16)."""
    from rptcal.report.four_quadrant_plot import plot_four_quadrant

    out: dict[str, tuple[Figure, tuple[str, ...]]] = {}
    if not has_tables(bundle.tree):
        return out
    for mode in bundle.tables:
        fq = bundle.tables[mode].four_quadrant
        if fq is not None:
            out[mode] = (plot_four_quadrant(None, fq, mode), tuple(fq.extrapolated_zones))
    return out


def friction_figure(bundle) -> Figure | None:
    """Fig. 6 analogue: plateau means with error bars and the friction models of both setups."""
    from rptcal.report.friction_plot import FrictionSeries
    from rptcal.report.friction_plot import friction_figure as draw

    series = []
    for r in (1, 2):
        g = bundle.friction["hydraulic"].get(r)
        if g is not None and "alpha" in g.attrs:
            d = g.datasets
            series.append(FrictionSeries(
                f"hydraulic (α={g.attrs['alpha']:.3g}, β={g.attrs['beta']:.3g})",
                d.get("plateau_omega"), d.get("plateau_tau"), d.get("plateau_std"),
                g.linear, setup="hydraulic", panel=f"runner{r}"))
        g = bundle.friction["emulator"].get(r)
        if g is not None:
            d = g.datasets
            for c in ("im", "pmsm"):
                if f"omega_{c}" in d:
                    series.append(FrictionSeries(
                        f"emulator {c.upper()}", d.get(f"plateau_omega_{c}"),
                        d.get(f"plateau_tau_{c}"), d.get(f"plateau_std_{c}"),
                        g.table(c), setup="emulator",
                        panel=f"runner{r}"))
            if "omega" in d:
                w = np.asarray(d["omega"], dtype=float)
                lo, hi = float(w.min()), float(w.max())
                if "omega_im" in d and "omega_pmsm" in d:  # where both machines were measured
                    wi, wp = (np.asarray(d[f"omega_{c}"], dtype=float) for c in ("im", "pmsm"))
                    lo, hi = max(wi.min(), wp.min(), lo), min(wi.max(), wp.max(), hi)
                series.append(FrictionSeries("emulator drivetrain (IM + PMSM)", model=FrictionTable(
                    w, d["tau"]), setup="emulator", omega_range=(float(lo), float(hi)),
                    panel=f"runner{r}"))
    if not series:
        return None
    return draw(series, title="Friction characterisation (Fig. 6 analogue)")


def coastdown_figures(bundle) -> dict[str, Figure]:
    """Coast-down fits per setup: measured ω(t) (decimated) with the eq. (11) and J_fit models."""
    from rptcal.report.friction_plot import CoastdownSeries, coastdown_figure

    out = {}
    for setup in ("hydraulic", "emulator"):
        tests = []
        for r in (1, 2):
            g = bundle.inertia[setup].get(r)
            if g is None or "trace_t" not in g.datasets:
                continue
            d = g.datasets
            for k in range(np.asarray(d["trace_t"]).shape[0]):
                def row(name, k=k, d=d):
                    v = np.asarray(d[name][k], dtype=float)
                    return v[np.isfinite(v)]
                tests.append(CoastdownSeries(
                    f"runner{r} test {k + 1}", row("trace_t"), row("trace_omega"), row("model_t"),
                    row("model_omega"), row("model_omega_fit"), float(d["T0"][k]),
                    float(d["T"][k]), float(d["J_tests"][k]), float(d["J_fit_tests"][k])))
        if tests:
            out[setup] = coastdown_figure(tests, title=f"Coast-downs, {setup} setup (eq. 11)")
    return out


def dtc_figure(bundle) -> Figure | None:
    """Fig. 8 analogue: the measured torque error ε = τ − τ̂ of each drive."""
    from rptcal.report.dtc_plot import plot_torque_error

    groups = [(r, bundle.dtc.get(r)) for r in (1, 2)]
    groups = [(r, g) for r, g in groups if g is not None and "error" in g.datasets]
    if not groups:
        return None
    fig = Figure(figsize=(11, 4.0 * len(groups)), layout="constrained")
    axes = fig.subplots(len(groups), 2, sharey="row", squeeze=False)
    for (r, g), ax in zip(groups, axes, strict=True):
        d = g.datasets
        fe = bundle.friction["emulator"].get(r)
        im = fe.table_arrays("im") if fe is not None and fe.has_table("im") else None
        plot_torque_error(d["omega_meas"], d["tau_set_meas"], d["error"], axes=list(ax),
                          im_friction=im, runner=f"runner{r}")
    fig.suptitle("DTC torque error ε = τ − τ̂ (Fig. 8 analogue): turbine mode (IM motoring) and "
                 "pump mode (IM generating)")
    return fig


def eq9_friction_offset(bundle, run) -> dict[str, np.ndarray] | None:
    """The friction term τ_fb − τ_fa of eq. (9) per sample of a run, from the bundle.

    τ_fb is the bundle's resolved eq. (9) friction table (``omega_fb``, ``tau_fb``; else the
    drivetrain table), τ_fa the hydraulic setup's eq. (10).

    Returns
    -------
    dict or None
        ``{"runner1": array, "runner2": array}`` [N·m], or None when a group is missing.
    """
    out = {}
    for r in (1, 2):
        ga = bundle.friction["hydraulic"].get(r)
        gb = bundle.friction["emulator"].get(r)
        if ga is None or gb is None or "alpha" not in ga.attrs:
            return None
        component = "fb" if "omega_fb" in gb.datasets else ""
        if FRICTION_TABLES[component][0] not in gb.datasets:
            return None
        w = np.asarray(run[f"omega{r}"], dtype=float)
        fb = gb.table(component)(w)
        fa = ga.linear(w)
        out[f"runner{r}"] = np.asarray(fb, dtype=float) - np.asarray(fa, dtype=float)
    return out


def run_figures(bundle, run, name: str) -> dict[str, Figure]:
    """Fig. 9 and Fig. 10 analogues of one emulation run.

    For Fig. 10 the delivered torque is the run's sensor torque when the run holds it, else the
    drive's steady response to the logged setpoints through the bundle's measured DTC error map
    (:func:`rptcal.commands.emulate.delivered_torque`).
    """
    from rptcal.commands.emulate import delivered_torque
    from rptcal.report.emulate_plot import plot_dtc_check, plot_emulation_run

    figs = {"fig9": plot_emulation_run(run, title=f"{name}: emulated vs hydraulic setup "
                                                  "(Fig. 9 analogue)",
                                       friction_offset=eq9_friction_offset(bundle, run))}
    delivered = delivered_torque(bundle, run) if 1 in bundle.dtc else None
    plant = run.meta.get("plant", "bundle")
    check = ("the drive's true response (independent plant)" if plant != "bundle" else
             "the bundle's own error map — circular, it cannot show a calibration error")
    figs["fig10"] = plot_dtc_check(run, delivered=delivered,
                                   title=f"{name}: DTC calibration check (Fig. 10 analogue), "
                                         f"delivered torque from {check}")
    fid = run.fidelity()
    if fid["frequency_response"]:
        from rptcal.report.emulate_plot import plot_frequency_response

        figs["frequency"] = plot_frequency_response(
            fid["frequency_response"], run.J_a,
            title=f"{name}: apparent inertia and damping against frequency")
    return figs


def four_quadrant_of(bundle, mode: str | None):
    """The bundle's four-quadrant tables of ``mode`` (:class:`rptcal.tables.four_quadrant.
    FourQuadrant`), or None (no mode, no tables, or a bundle of schema 1.0 without them)."""
    if mode is None or not has_tables(bundle.tree):
        return None
    mode_tables = bundle.tables.get(mode)
    return getattr(mode_tables, "four_quadrant", None) if mode_tables is not None else None


def transient_figures(bundle, run, name: str) -> dict[str, Figure]:
    """The figures of a run through zero speed or flow (issue #16): ``transient`` (speeds, flow,
    torques, heads over time, with the rig's drive limit) and ``path`` (the operating point over
    the four-quadrant characteristic, over WH of runner 1 when the bundle holds the tables).
    """
    from rptcal.report.transient_plot import plot_operating_path, plot_transient, run_mode

    rig = bundle.rig
    mode = run_mode(run)
    return {"transient": plot_transient(run, rig=rig, title=f"{name}: speeds, flow, torques and "
                                                              "heads through zero"),
            "path": plot_operating_path(run, rig, four_quadrant=four_quadrant_of(bundle, mode),
                                        mode=mode, title=f"{name}: operating point over the "
                                        "four-quadrant characteristic"
                                        + (f" ({mode} frame)" if mode else ""))}
