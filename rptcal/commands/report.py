"""``rptcal report``: one self-contained HTML file reporting a bundle and its emulation runs."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rptcal.commands.outputs import check_output_folder, write_marker
from rptcal.console import Progress, info
from rptcal.errors import InputError, OutputExistsError
from rptcal.io.atomic import atomic_dir
from rptcal.provenance import file_sha256
from rptcal.report import html as H


def _legacy_report(folder: Path) -> set[str] | None:
    """The files of a report written by an rptcal without the output marker, or None.

    Such a report is ``index.html`` (titled "rptcal report") and PNG figures in ``figures/``.
    """
    files = {p.relative_to(folder).as_posix() for p in folder.rglob("*")
             if p.is_file() or p.is_symlink()}
    if "index.html" not in files or any(f != "index.html" and not (
            f.startswith("figures/") and f.endswith(".png") and f.count("/") == 1)
            for f in files):
        return None
    try:
        head = (folder / "index.html").read_text(encoding="utf-8", errors="replace")[:4096]
    except OSError:
        return None
    return files if "<title>rptcal report" in head else None


class _Figures:
    """The report's figures: rendered to PNG in memory, embedded in the page, named uniquely."""

    def __init__(self) -> None:
        self.names: list[str] = []

    def add(self, fig, name: str, caption: str, note: str = "") -> str:
        base, k = name, 2
        while name in self.names:
            name, k = f"{base}_{k}", k + 1
        self.names.append(name)
        png = H.png_bytes(fig)
        fig.clear()
        return H.embedded_figure(png, caption, name, note)


def display_path(path: str | os.PathLike, bases: Sequence[str | os.PathLike] = ()) -> str:
    """A path as the report shows it: relative to a base folder, never an absolute local path.

    Parameters
    ----------
    path : path
        The path (as recorded, e.g. in the provenance).
    bases : sequence of path
        Folders to show it relative to, first match wins (the project folder, the current
        folder).

    Returns
    -------
    str
        The relative path (POSIX separators) when ``path`` lies under a base (or is relative
        already), else ``…/`` and its last two parts.
    """
    p = Path(str(path))
    if not p.is_absolute():
        return p.as_posix()
    real = Path(os.path.realpath(p))
    for b in bases:
        root = Path(os.path.realpath(b))
        if real == root or root in real.parents:
            return real.relative_to(root).as_posix() or "."
    return "…/" + "/".join(p.parts[-2:])


def display_command(command: str, bases: Sequence[str | os.PathLike] = ()) -> str:
    """A recorded command line with its absolute paths shown as :func:`display_path` does."""
    out = []
    for tok in str(command).split(" "):
        key, sep, val = tok.partition("=")
        if tok.startswith("/"):
            tok = display_path(tok, bases)
        elif sep and val.startswith("/"):
            tok = f"{key}={display_path(val, bases)}"
        out.append(tok)
    return " ".join(out)


def _truth_value(truth: dict | None, *keys: str) -> float | None:
    node: Any = truth
    for k in keys:
        if not isinstance(node, dict) or k not in node:
            return None
        node = node[k]
    return float(node) if isinstance(node, (int, float)) else None


def _truth_keys(bundle) -> list[tuple[str, ...]]:
    """The keys of ``truth.json`` the parameter table compares the bundle's groups with."""
    keys: list[tuple[str, ...]] = []
    for setup in ("hydraulic", "emulator"):
        for r in (1, 2):
            g = bundle.tree.get(f"/friction/{setup}/runner{r}")
            if g is not None and "alpha" in g.attrs:
                keys += [("friction", setup, f"runner{r}", q) for q in ("alpha", "beta")]
    for setup in ("hydraulic", "emulator"):
        for r in (1, 2):
            g = bundle.tree.get(f"/inertia/{setup}/runner{r}")
            if g is not None and "J" in g.attrs:
                keys.append(("inertia", setup, f"runner{r}"))
    return keys


def check_truth(truth: Any, bundle, source: str | os.PathLike) -> None:
    """Check that a ``--truth`` document holds every value the report compares (issue #14).

    Parameters
    ----------
    truth : object
        The parsed JSON.
    bundle : rptcal.bundle.Bundle
        The bundle whose friction and inertia groups are compared.
    source : path
        The file, for the message.

    Raises
    ------
    InputError
        Not a JSON object, or a key missing or not a number, naming the key.
    """
    if not isinstance(truth, dict):
        raise InputError(f"{source}: not a truth.json of rptcal synth (a JSON object with "
                         f"'friction' and 'inertia'), got a {type(truth).__name__}")
    for keys in _truth_keys(bundle):
        node: Any = truth
        for depth, k in enumerate(keys):
            if not isinstance(node, dict) or k not in node:
                missing = ".".join(keys[: depth + 1])
                raise InputError(f"{source}: missing key '{missing}' (the report compares the "
                                 f"bundle's {'/'.join(keys[:3])} with it)")
            node = node[k]
        if isinstance(node, bool) or not isinstance(node, (int, float)):
            raise InputError(f"{source}: '{'.'.join(keys)}' must be a number, got {node!r}")


def _param_rows(bundle, truth: dict | None) -> tuple[list[list[Any]], list[str]]:
    rows: list[list[Any]] = []
    header = ["quantity", "runner", "identified", "std. error / spread"]
    if truth is not None:
        header += ["truth", "error", "within target"]

    def add(label: str, runner: int, value, std, tval, tol, unit: str) -> None:
        row: list[Any] = [f"{label} [{unit}]", f"runner{runner}", value, std]
        if truth is not None:
            if tval is None or value is None:
                row += [tval, None, H.Raw("–")]
            else:
                rel = float(value) / tval - 1.0
                row += [tval, H.Raw(f"{100 * rel:+.2f} %"),
                        H.verdict(abs(rel) <= tol, f"(±{100 * tol:g} %)")]
        rows.append(row)

    for r in (1, 2):
        g = bundle.tree.get(f"/friction/hydraulic/runner{r}")
        if g is not None and "alpha" in g.attrs:
            add("α_a, hydraulic viscous friction", r, g.attrs["alpha"], g.attrs.get("alpha_std"),
                _truth_value(truth, "friction", "hydraulic", f"runner{r}", "alpha"), 0.02, "N·m·s")
            add("β_a, hydraulic static friction", r, g.attrs["beta"], g.attrs.get("beta_std"),
                _truth_value(truth, "friction", "hydraulic", f"runner{r}", "beta"), 0.02, "N·m")
    for r in (1, 2):
        g = bundle.tree.get(f"/friction/emulator/runner{r}")
        if g is not None and "alpha" in g.attrs:
            add("α_b, emulator drivetrain (information)", r, g.attrs["alpha"], None,
                _truth_value(truth, "friction", "emulator", f"runner{r}", "alpha"), 0.05, "N·m·s")
            add("β_b, emulator drivetrain (information)", r, g.attrs["beta"], None,
                _truth_value(truth, "friction", "emulator", f"runner{r}", "beta"), 0.05, "N·m")
    for setup, sym in (("hydraulic", "J_a"), ("emulator", "J_b")):
        for r in (1, 2):
            g = bundle.tree.get(f"/inertia/{setup}/runner{r}")
            if g is not None and "J" in g.attrs:
                add(f"{sym}, {setup} inertia (eq. 11, {g.attrs.get('n_tests', '?')} tests)", r,
                    g.attrs["J"], g.attrs.get("J_std"),
                    _truth_value(truth, "inertia", setup, f"runner{r}"), 0.02, "kg·m²")
                if "J_fit" in g.attrs:
                    add(f"{sym}, trajectory fit J_fit", r, g.attrs["J_fit"], None,
                        _truth_value(truth, "inertia", setup, f"runner{r}"), 0.02, "kg·m²")
    return rows, header


def _tables_rows(bundle) -> list[list[Any]]:
    """Per mode and runner: the sizes, ranges and stability range of the C_h, η tables."""
    import numpy as np

    from rptcal.report.tables_plot import line_points

    rows = []
    for mode in ("pump", "turbine"):
        for r in (1, 2):
            g = bundle.tree.get(f"/tables/{mode}/runner{r}")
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
    import numpy as np

    rows = []
    for r in (1, 2):
        g = bundle.tree.get(f"/dtc/runner{r}")
        if g is None:
            continue
        w = np.asarray(g.datasets["omega"])
        tt = np.asarray(g.datasets["tau_target"])
        raw, cal = g.attrs.get("raw_rmse"), g.attrs.get("calibrated_rmse")
        rows.append([f"runner{r}", g.attrs.get("reference", "?"),
                     H.Raw(f"{w.min():.4g} – {w.max():.4g}"), H.Raw(f"{tt.min():.4g} – {tt.max():.4g}"),
                     raw, cal, H.verdict(None if cal is None else float(cal) < 0.1, "(< 0.1 N·m)")])
    return rows


def _run_section(bundle, path: Path, figs_out: _Figures, bases: Sequence[Path]) -> str:
    from rptcal.friction import LinearFriction
    from rptcal.report.figures import run_figures
    from rptcal.runtime.run import Run

    J_a = friction_a = None
    ga = [bundle.tree.get(f"/inertia/hydraulic/runner{r}") for r in (1, 2)]
    fa = [bundle.tree.get(f"/friction/hydraulic/runner{r}") for r in (1, 2)]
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
    from rptcal.report.emulate_plot import FILTER_WINDOW, flow_floor_note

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
    return "".join(parts)


def report(bundle: str | os.PathLike, runs: Sequence[str | os.PathLike] = (), *,
           output: str | os.PathLike, truth: str | os.PathLike | None = None,
           force: bool = False, base: str | os.PathLike | None = None) -> dict[str, Any]:
    """Write the HTML report of a bundle and its runs (``rptcal report``).

    Parameters
    ----------
    bundle : path
        A bundle (verified on load).
    runs : sequence of path
        Run files written by ``rptcal emulate`` (CSV, Parquet or HDF5).
    output : path
        The report folder; it receives one self-contained ``index.html`` (every figure embedded
        as a PNG) and the output marker. The folder is assembled beside it and renamed into
        place, so a failed run leaves nothing behind.
    truth : path, optional
        ``truth.json`` of synthetic data: the identified parameters are compared with it.
    force : bool
        Replace an existing report folder (an earlier report only).
    base : path, optional
        Folder the report shows paths relative to (the project folder); default the current
        folder. Paths outside it are shown by their last two parts, with their SHA-256.

    Returns
    -------
    dict
        ``index`` and ``output`` (path of index.html), ``figures`` (the names of the embedded
        figures, e.g. ``pump_fig9``) and ``bytes`` (size of index.html).
    """
    import matplotlib

    matplotlib.use("Agg")
    from rptcal.bundle import load
    from rptcal.provenance import creator_version
    from rptcal.report import figures as F

    out = Path(output)
    if out.exists() and not force:
        raise OutputExistsError(f"{out}: output exists (use --force to overwrite)")
    check_output_folder(out, "report", force=force, replace=True, legacy=_legacy_report,
                        inputs=[bundle, *runs, *([truth] if truth is not None else [])])
    b = load(bundle)
    run_paths = [Path(p) for p in runs]
    for p in run_paths:
        if not p.exists():
            raise InputError(f"{p}: file not found")
    truth_doc = None
    if truth is not None:
        try:
            truth_doc = json.loads(Path(truth).read_text())
        except FileNotFoundError:
            raise InputError(f"{truth}: file not found") from None
        except json.JSONDecodeError as exc:
            raise InputError(f"{truth}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"{truth}: cannot read ({exc})") from None
        check_truth(truth_doc, b, truth)
    bases = [Path(base)] if base is not None else []
    bases.append(Path.cwd())
    version = creator_version()

    figs = _Figures()
    progress = Progress("report", 5 + len(run_paths))
    with progress, atomic_dir(out, force=force) as tmp:
        a = b.attrs
        sections: list[tuple[str, str, str]] = []
        intro = ""
        if truth_doc is not None:
            intro = ('<p class="synthetic">These inputs are <b>synthetic</b> (the reference rig of '
                     "<code>rptcal synth</code>): every identified value is compared with its ground "
                     "truth.</p>")
        rows, header = _param_rows(b, truth_doc)
        sections.append(("parameters", "Identified parameters",
                         intro + (H.table(header, rows) if rows else "<p>No friction or inertia "
                                  "groups in this bundle.</p>")))
        progress.advance()

        body = ""
        if (fig := F.tables_figure(b)) is not None:
            body += H.table(_TABLES_HEADER, _tables_rows(b), left=2)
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
        sections.append(("tables", "C_h / η tables (Fig. 4)", body or "<p>No tables.</p>"))
        progress.advance()

        body = ""
        if (fig := F.friction_figure(b)) is not None:
            body += figs.add(fig, "fig6_friction",
                             "Friction torque against speed: plateau means, with error bars of "
                             "±1 standard deviation of the torque samples on each plateau (the "
                             "plateau's scatter, not the standard error of its mean, which is "
                             "smaller by √n); eq. (10) fits (hydraulic) and 1D tables (emulator).")
        for setup, fig in F.coastdown_figures(b).items():
            body += figs.add(fig, f"coastdown_{setup}",
                             f"Coast-downs of the {setup} setup: measured speed and the model "
                             "trajectories with J of eq. (11) and J_fit.")
        sections.append(("friction", "Friction and inertia (Fig. 6, eq. 11)",
                         body or "<p>No friction or inertia groups.</p>"))
        progress.advance()

        body = ""
        dtc_rows = _dtc_rows(b)
        if dtc_rows:
            body += H.table(["drive", "reference", "ω range [rad/s]", "τ target range [N·m]",
                             "raw RMS error [N·m]", "calibrated RMS error (CV) [N·m]", "target"],
                            dtc_rows)
        if (fig := F.dtc_figure(b)) is not None:
            body += figs.add(fig, "fig8_dtc_error",
                             "Measured DTC torque error ε = τ − τ̂ against speed, one line per "
                             "setpoint, per runner; turbine mode (IM motoring, τ̂·ω ≥ 0) and pump "
                             "mode (IM generating, τ̂·ω < 0) as in the paper; the orange line is "
                             "−τ_f,IM(ω), the error of an ideal drive (the sensor reads the "
                             "air-gap torque minus the IM friction of Fig. 6).")
        sections.append(("dtc", "DTC calibration (Fig. 8)", body or "<p>No DTC group.</p>"))
        progress.advance()

        if run_paths:
            parts = []
            for p in run_paths:
                parts.append(_run_section(b, p, figs, bases))
                progress.advance()
            sections.append(("emulation", "Emulation runs (Fig. 9, 10)", "".join(parts)))

        prov = b.provenance
        sections.append(("provenance", "Provenance", H.table(
            ["input", "SHA-256", "fragment", "command", "rptcal"],
            [[display_path(r.path, bases), r.sha256[:16] + "…", display_path(r.fragment, bases),
              display_command(r.command, bases), r.creator_version] for r in prov],
            left=5) + "<p class=\"meta\">Paths relative to the project folder (or the folder "
            "the report was made in); the SHA-256 identifies each input.</p>"))
        meta = (f"bundle <code>{H.esc(b.path.name)}</code> · version {H.esc(a.get('version'))} · "
                f"content SHA-256 <code>{H.esc(str(a.get('content_sha256', ''))[:16])}…</code> · "
                f"created {H.esc(a.get('created', ''))} · by rptcal {H.esc(a.get('creator_version', ''))}"
                f" · report by rptcal {H.esc(version)}")
        title = f"rptcal report — {a.get('name', b.path.stem)} v{a.get('version', '?')}"
        page = H.page(title, meta, sections)
        (tmp / "index.html").write_text(page, encoding="utf-8")
        write_marker(tmp, "report", ["index.html"], merge=False)
        progress.advance()
    index = out / "index.html"
    info(f"report: {index} (one self-contained HTML file, {len(figs.names)} figures embedded, "
         f"{len(page.encode()) / 1e6:.1f} MB)")
    return {"index": str(index), "output": str(index), "figures": list(figs.names),
            "bytes": len(page.encode())}

