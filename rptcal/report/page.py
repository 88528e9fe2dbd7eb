"""The report's page: its sections (parameters, tables, friction and inertia, DTC, runs,
provenance) assembled from a bundle and its runs, with every figure embedded.

:func:`report_page` builds the HTML in memory; ``rptcal report``
(:func:`rptcal.commands.report.report`) reads and checks the inputs and writes the page.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rptcal.bundle.layout import dtc_group, tables_group
from rptcal.report import figures as F
from rptcal.report import html as H
from rptcal.report.embed import EmbeddedFigures
from rptcal.report.parameters import parameter_rows
from rptcal.report.paths import display_command, display_path
from rptcal.report.run_section import run_section

__all__ = ["ReportPage", "report_page"]


@dataclass(frozen=True)
class ReportPage:
    """A built page: its HTML and the names of its embedded figures, in page order."""

    html: str
    figures: list[str]


def report_page(bundle, runs: Sequence[Path] = (), *, truth: dict | None = None,
                bases: Sequence[Path] = (), version: str = "",
                advance: Callable[[], None] = lambda: None) -> ReportPage:
    """The report of a bundle and its emulation runs, as one self-contained HTML page.

    Parameters
    ----------
    bundle : rptcal.bundle.Bundle
        The bundle (loaded and verified).
    runs : sequence of path
        Run files of ``rptcal emulate`` (each a section of its own).
    truth : dict, optional
        The ground truth of synthetic data, checked with
        :func:`rptcal.report.parameters.check_truth`: the parameters are compared with it.
    bases : sequence of path
        Folders the paths are shown relative to (:func:`rptcal.report.paths.display_path`).
    version : str
        The rptcal version that makes the report (in the page's header).
    advance : callable
        Called after each section (and each run): the caller's progress.

    Returns
    -------
    ReportPage
        The HTML and the figure names.
    """
    figs = EmbeddedFigures()
    sections: list[tuple[str, str, str]] = []
    sections.append(_parameters_section(bundle, truth))
    advance()
    sections.append(_tables_section(bundle, figs))
    advance()
    sections.append(_friction_section(bundle, figs))
    advance()
    sections.append(_dtc_section(bundle, figs))
    advance()
    if runs:
        parts = []
        for p in runs:
            parts.append(run_section(bundle, p, figs, bases))
            advance()
        sections.append(("emulation", "Emulation runs (Fig. 9, 10)", "".join(parts)))
    sections.append(_provenance_section(bundle, bases))
    a = bundle.attrs
    meta = (f"bundle <code>{H.esc(bundle.path.name)}</code> · version {H.esc(a.get('version'))} · "
            f"content SHA-256 <code>{H.esc(str(a.get('content_sha256', ''))[:16])}…</code> · "
            f"created {H.esc(a.get('created', ''))} · by rptcal {H.esc(a.get('creator_version', ''))}"
            f" · report by rptcal {H.esc(version)}")
    title = f"rptcal report — {a.get('name', bundle.path.stem)} v{a.get('version', '?')}"
    return ReportPage(H.page(title, meta, sections), list(figs.names))


def _parameters_section(bundle, truth: dict | None) -> tuple[str, str, str]:
    intro = ""
    if truth is not None:
        intro = ('<p class="synthetic">These inputs are <b>synthetic</b> (the reference rig of '
                 "<code>rptcal synth</code>): every identified value is compared with its ground "
                 "truth.</p>")
    rows, header = parameter_rows(bundle, truth)
    return ("parameters", "Identified parameters",
            intro + (H.table(header, rows) if rows else "<p>No friction or inertia "
                     "groups in this bundle.</p>"))


def _tables_section(bundle, figs: EmbeddedFigures) -> tuple[str, str, str]:
    body = ""
    if (fig := F.tables_figure(bundle)) is not None:
        body += H.table(_TABLES_HEADER, _tables_rows(bundle), left=2)
        body += ("<p>Size: the λ breakpoints are the union of every ζ line's own points (a "
                 "line is NaN outside its stability limits), not a measured grid. Points per "
                 "line: the ends and bends of each line, i.e. the CFD runs it was built from. "
                 "The bundle holds the tables only, so their agreement with the CFD runs "
                 "(exact at the runs by construction) is not re-checked here.</p>")
        body += figs.add(fig, "fig4_tables",
                         "Head coefficient C_h and efficiency η against λ (each runner on its "
                         "own λ), one line per ζ; markers: each line's own points (its ends "
                         "and bends, the CFD runs it was built from); black triangles joined "
                         "by a dashed line: the stability limits λ_min, λ_max per ζ.")
    for mode, (fig, zones) in F.four_quadrant_figures(bundle).items():
        body += figs.add(
            fig, f"four_quadrant_{mode}",
            f"{mode.capitalize()} mode, four-quadrant characteristics (docs/four-quadrant.md): "
            "WH (head) and WB (torque) of each runner over the flow angle x and the speed-ratio "
            "angle ψ, in the mode's frame; h = N²·WH/(2g), τ_h = ρ·A·R·N²·WB. Hatched: extended "
            f"beyond every CFD run (zones with extension: {', '.join(zones) or 'none'}).")
    return ("tables", "C_h / η tables (Fig. 4)", body or "<p>No tables.</p>")


def _friction_section(bundle, figs: EmbeddedFigures) -> tuple[str, str, str]:
    body = ""
    if (fig := F.friction_figure(bundle)) is not None:
        body += figs.add(fig, "fig6_friction",
                         "Friction torque against speed: plateau means, with error bars of "
                         "±1 standard deviation of the torque samples on each plateau (the "
                         "plateau's scatter, not the standard error of its mean, which is "
                         "smaller by √n); eq. (10) fits (hydraulic) and 1D tables (emulator).")
    for setup, fig in F.coastdown_figures(bundle).items():
        body += figs.add(fig, f"coastdown_{setup}",
                         f"Coast-downs of the {setup} setup: measured speed and the model "
                         "trajectories with J of eq. (11) and J_fit.")
    return ("friction", "Friction and inertia (Fig. 6, eq. 11)",
            body or "<p>No friction or inertia groups.</p>")


def _dtc_section(bundle, figs: EmbeddedFigures) -> tuple[str, str, str]:
    body = ""
    dtc_rows = _dtc_rows(bundle)
    if dtc_rows:
        body += H.table(["drive", "reference", "ω range [rad/s]", "τ target range [N·m]",
                         "raw RMS error [N·m]", "calibrated RMS error (CV) [N·m]", "target"],
                        dtc_rows)
    if (fig := F.dtc_figure(bundle)) is not None:
        body += figs.add(fig, "fig8_dtc_error",
                         "Measured DTC torque error ε = τ − τ̂ against speed, one line per "
                         "setpoint, per runner; turbine mode (IM motoring, τ̂·ω ≥ 0) and pump "
                         "mode (IM generating, τ̂·ω < 0) as in the paper; the orange line is "
                         "−τ_f,IM(ω), the error of an ideal drive (the sensor reads the "
                         "air-gap torque minus the IM friction of Fig. 6).")
    return ("dtc", "DTC calibration (Fig. 8)", body or "<p>No DTC group.</p>")


def _provenance_section(bundle, bases: Sequence[Path]) -> tuple[str, str, str]:
    return ("provenance", "Provenance", H.table(
        ["input", "SHA-256", "fragment", "command", "rptcal"],
        [[display_path(r.path, bases), r.sha256[:16] + "…", display_path(r.fragment, bases),
          display_command(r.command, bases), r.creator_version] for r in bundle.provenance],
        left=5) + "<p class=\"meta\">Paths relative to the project folder (or the folder "
        "the report was made in); the SHA-256 identifies each input.</p>")


def _tables_rows(bundle) -> list[list[Any]]:
    """Per mode and runner: the sizes, ranges and stability range of the C_h, η tables."""
    from rptcal.report.tables_plot import line_points

    rows = []
    for mode in ("pump", "turbine"):
        for r in (1, 2):
            g = bundle.tree.get(tables_group(mode, r))
            if g is None:
                continue
            d = g.datasets
            lam, z = np.asarray(d["lambda"]), np.asarray(d["zeta"])
            ch = np.asarray(d["Ch"], dtype=float)
            per_line = []
            for j in range(z.size):
                ok = np.isfinite(ch[j])
                per_line.append(len(line_points(lam[ok], ch[j][ok])) if ok.any() else 0)
            lmin = np.asarray(d.get("lambda_min", [np.nan]), dtype=float)
            lmax = np.asarray(d.get("lambda_max", [np.nan]), dtype=float)
            width = lmax - lmin
            rows.append([f"{mode} runner{r}",
                         H.Raw(f"{z.size} ζ lines, {lam.size} λ breakpoints (union of the lines)"),
                         H.Raw(f"{lam.min():.3g} – {lam.max():.3g}"),
                         H.Raw(", ".join(f"{v:.3g}" for v in z)),
                         H.Raw(f"{min(per_line)} – {max(per_line)}" if per_line else "–"),
                         H.Raw(f"{np.nanmin(width):.3g} – {np.nanmax(width):.3g}"),
                         g.attrs.get("n_runs"),
                         H.Raw(f"{int(g.attrs.get('n_excluded', 0))} / "
                               f"{int(g.attrs.get('n_duplicates', 0))}"),
                         H.Raw("yes (scattered set)" if g.attrs.get("resampled") else "no")])
    return rows


_TABLES_HEADER = ["table", "size", "λ range", "ζ lines", "points per ζ line",
                  "stable λ span per line (λ_max − λ_min)", "CFD runs",
                  "excluded / duplicates", "resampled"]


def _dtc_rows(bundle) -> list[list[Any]]:
    """Per drive: the reference, the ranges of the map and its RMS errors, raw and calibrated."""
    rows = []
    for r in (1, 2):
        g = bundle.tree.get(dtc_group(r))
        if g is None:
            continue
        w = np.asarray(g.datasets["omega"])
        tt = np.asarray(g.datasets["tau_target"])
        raw, cal = g.attrs.get("raw_rmse"), g.attrs.get("calibrated_rmse")
        rows.append([f"runner{r}", g.attrs.get("reference", "?"),
                     H.Raw(f"{w.min():.4g} – {w.max():.4g}"), H.Raw(f"{tt.min():.4g} – {tt.max():.4g}"),
                     raw, cal, H.verdict(None if cal is None else float(cal) < 0.1, "(< 0.1 N·m)")])
    return rows

