"""The report's section of one emulation run (paper §5, Fig. 9, 10): how closely the emulator
followed the hydraulic setup, the inertia it showed, and the run's figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from rptcal.bundle.layout import friction_group, inertia_group
from rptcal.provenance import file_sha256
from rptcal.report import html as H
from rptcal.report.embed import EmbeddedFigures
from rptcal.report.paths import display_path

__all__ = ["run_section"]


def run_section(bundle, path: Path, figs_out: EmbeddedFigures, bases: Sequence[Path]) -> str:
    """The HTML of one emulation run: tracking, inertia, steady segments, fidelity, figures.

    Parameters
    ----------
    bundle : rptcal.bundle.Bundle
        The run's bundle (J_a and τ_fa of the hydraulic setup, the DTC error map).
    path : path
        The run file of ``rptcal emulate``.
    figs_out : EmbeddedFigures
        The page's figures; the run's Fig. 9, Fig. 10 and frequency-response analogues are
        added as ``NAME_fig9``…
    bases : sequence of path
        Folders the paths are shown relative to (:func:`rptcal.report.paths.display_path`).

    Returns
    -------
    str
        The HTML (a heading and its tables and figures).
    """
    from rptcal.friction import LinearFriction
    from rptcal.report.emulate_plot import FILTER_WINDOW, flow_floor_note
    from rptcal.report.figures import run_figures
    from rptcal.report.transient_plot import transient_reasons
    from rptcal.runtime.run import Run

    J_a = friction_a = None
    ga = [bundle.tree.get(inertia_group("hydraulic", r)) for r in (1, 2)]
    fa = [bundle.tree.get(friction_group("hydraulic", r)) for r in (1, 2)]
    if all(g is not None for g in ga) and all(g is not None for g in fa):
        J_a = tuple(float(g.attrs["J"]) for g in ga)
        friction_a = tuple(LinearFriction(float(g.attrs["alpha"]), float(g.attrs["beta"]))
                           for g in fa)
    run = Run.read(path, J_a=J_a, friction_a=friction_a)
    name = path.stem
    parts = [f"<h3>{H.esc(name)}</h3><p class=\"meta\">{H.esc(display_path(path, bases))} — "
             f"{len(run)} steps, SHA-256 <code>{file_sha256(path)[:16]}…</code></p>"]
    tr = run.tracking()
    sel = tr.get("before_release", tr)
    parts.append(H.table(
        ["emulated − hydraulic-setup reference", "RMS", "max", "target"],
        [["ω1 through the speed steps [rad/s]", sel["omega1"]["rms"], sel["omega1"]["max"],
          H.verdict(sel["omega1"]["rms"] < 1.0, "(RMS < 1 rad/s)")],
         ["ω2 through the speed steps [rad/s]", sel["omega2"]["rms"], sel["omega2"]["max"],
          H.verdict(sel["omega2"]["rms"] < 1.0, "(RMS < 1 rad/s)")],
         ["Q [m³/s]", sel["Q"]["rms"], sel["Q"]["max"], H.Raw("–")]]))
    inert = run.inertia()
    if inert:
        rows = []
        for r in (1, 2):
            d = inert[f"runner{r}"]
            rows.append([f"runner{r}", d["J_a"], d["J_seen"], H.Raw(f"{100 * d['rel_error']:+.1f} %"),
                         d["J_seen_settled"], H.verdict(abs(d["rel_error"]) <= 0.05, "(±5 %)")])
        parts.append("<p>Inertia seen in the release (eq. 11 on the emulated run, with τ_fa):</p>")
        parts.append(H.table(["runner", "J_a [kg·m²]", "J seen [kg·m²]", "error",
                              "J seen, settled [kg·m²]", "target"], rows))
    steady = run.steady()
    if steady:
        parts.append("<p>Steady segments (means over the settled window):</p>")
        parts.append(H.table(
            ["window [s]", "ω1 [rad/s]", "ω2 [rad/s]", "Q [m³/s]", "Q ref. model [m³/s]",
             "τ_h1 [N·m]", "τ_h2 [N·m]", "τ_r1 [N·m]", "τ_r2 [N·m]"],
            [[f"{s['t_start']:.2f}–{s['t_end']:.2f}", s["omega1"], s["omega2"], s["Q"],
              s["Q_ref_model"], s["tau_h1"], s["tau_h2"], s["tau_r1"], s["tau_r2"]] for s in steady]))
    fid = run.fidelity()
    plant = fid["plant"] if fid["plant"] == "bundle" else display_path(fid["plant"], bases)
    parts.append(f"<p>Plant: <code>{H.esc(plant)}</code>"
                 + (" — built from the bundle itself, so calibration errors cancel and are "
                    "invisible here" if fid["plant"] == "bundle" else " (independent of the bundle)")
                 + f"; estimator: {H.esc(fid['estimator'] or '?')}"
                 + (", with the shaft torque" if fid["shaft_torque_used"] else "") + ".</p>")
    if fid["steps"]:
        parts.append("<p>Speed steps, emulated against the hydraulic setup (fidelity):</p>")
        parts.append(H.table(
            ["runner", "step [rad/s]", "t [s]", "overshoot [%]", "hydraulic [%]", "gap [points]",
             "settling [s]", "hydraulic [s]", "damping", "hydraulic", "target"],
            [[f"runner{st['runner']}", f"{st['from']:g} → {st['to']:g}", st["t"], st["overshoot"],
              st["overshoot_ref_model"], st["overshoot_gap"], st["settling_time"],
              st["settling_time_ref_model"], st["damping"], st["damping_ref_model"],
              H.verdict(abs(st["overshoot_gap"]) <= 5.0, "(±5 points)")]
             for st in fid["steps"]]))
    if fid["noise"]:
        parts.append("<p>Steady windows: speed ripple (std) and setpoint noise:</p>")
        parts.append(H.table(
            ["window [s]", "ω1 std [rad/s]", "hydraulic", "ω2 std [rad/s]", "hydraulic",
             "τ̂*1 std [N·m]", "τ_m1 std [N·m]", "target"],
            [[f"{n['t_start']:.2f}–{n['t_end']:.2f}", n["omega1_std"], n["omega1_std_ref_model"],
              n["omega2_std"], n["omega2_std_ref_model"], n["tau_set1_std"], n["tau_m1_std"],
              H.verdict(max(n["omega1_std"] - n["omega1_std_ref_model"],
                            n["omega2_std"] - n["omega2_std_ref_model"]) <= 0.02,
                        "(+0.02 rad/s)")] for n in fid["noise"]]))
    figs = run_figures(bundle, run, name)
    floor = flow_floor_note(run)
    notes = {"fig9": floor["text"] if floor is not None else ""}
    for key, caption in (("fig9", "Speeds; the hydraulic torques τ_h (dashed, on top) over the "
                                  "runner torque setpoints τ̂_r of eq. (9) (raw 1 kHz band, and "
                                  f"a {FILTER_WINDOW * 1e3:g} ms moving mean); their difference "
                                  "τ̂_r − τ_h, which is the inertia torque (J_b − J_a)·dω/dt in "
                                  "the transients and the friction term τ_fb − τ_fa (dotted) in "
                                  "steady state; the flow rate. Emulated (solid) against the "
                                  "hydraulic-setup reference model (dotted)."),
                         ("fig10", "DTC calibration per speed setpoint (the constant-speed "
                                   "segments, means over each settled window): setpoint τ̂_r, "
                                   "calibrated setpoint τ̂*_r and delivered torque τ side by side, "
                                   "and their deviations from τ̂_r. "
                                   + ("The delivered torque comes from an independent plant."
                                      if run.meta.get("plant", "bundle") != "bundle" else
                                      "The delivered torque comes from the bundle's own DTC error "
                                      "map, so this check is circular: it cannot show a "
                                      "calibration error.")),
                         ("frequency", "Apparent inertia Im Z/ω and damping Re Z of the drivetrain "
                                       "under the multisine, Z = (τ_h − τ_m)/ω: emulated against "
                                       "the hydraulic setup, with J_a ± 5 %")):
        if figs.get(key) is not None:
            parts.append(figs_out.add(figs[key], f"{name}_{key}", caption, notes.get(key, "")))
    if transient_reasons(run):
        parts.append(_transient_part(bundle, run, name, figs_out))
    return "".join(parts)


def _transient_part(bundle, run, name: str, figs_out: EmbeddedFigures) -> str:
    """The two figures of a run through zero speed or flow, with what the run is (issue #16)."""
    from rptcal.report.figures import four_quadrant_of, transient_figures
    from rptcal.report.transient_plot import run_mode, transient_caption, transient_summary

    figs = transient_figures(bundle, run, name)
    summary = transient_caption(transient_summary(run))
    background = ("over the head coefficient WH of runner 1 of the bundle's four-quadrant "
                  "tables (h = N²·WH/(2g); hatched: the tables' extension beyond every CFD run)"
                  if four_quadrant_of(bundle, run_mode(run)) is not None else
                  "(the bundle holds no four-quadrant tables, so no characteristic is drawn "
                  "beneath it)")
    return (figs_out.add(figs["transient"], f"{name}_transient",
                         "Through zero: (a) speeds, emulated (solid), hydraulic-setup reference "
                         "model (dotted) and speed references (dashed); (b) flow rate; (c) "
                         "hydraulic torques τ_h, drive setpoints τ̂*_r and AF-PMSM torques τ_m "
                         "(braking positive) with the drive limit; (d) heads h1, h2 and h1 + h2 "
                         "against the fallhead. Shaded: the four-quadrant lookup used table "
                         "nodes beyond every CFD run (extrapolated, a warning state).", summary)
            + figs_out.add(figs["path"], f"{name}_path",
                           "The operating point's direction over time (colour: time), x = "
                           "atan2(Q/A, R·√(ω1² + ω2²)) against ψ = atan2(ω2, ω1), in the mode's "
                           "frame, " + background + ". Solid line x = 0: zero flow; dashed ψ = "
                           "±90°: ω1 = 0; dotted ψ = 0°, ±180°: ω2 = 0; the normal zone (the "
                           "C_h/η tables' stability region) is x > 0, 0° < ψ < 90°."))

