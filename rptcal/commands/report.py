"""``rptcal report``: one self-contained HTML file reporting a bundle and its emulation runs.

Reads and checks the inputs (the bundle, the runs, ``--truth``) and the output folder, builds the
page (:func:`rptcal.report.page.report_page`) and writes it, with the output marker, into a
folder assembled beside the output and renamed into place.
"""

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
from rptcal.options import Report as ReportOptions
from rptcal.report.parameters import check_truth
from rptcal.report.paths import display_command, display_path

__all__ = ["report", "check_truth", "display_path", "display_command"]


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


def _read_truth(path: str | os.PathLike) -> Any:
    """The parsed JSON of ``--truth`` (InputError naming the file when missing or not JSON)."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read ({exc})") from None


def report(bundle: str | os.PathLike, runs: Sequence[str | os.PathLike] = (), *,
           output: str | os.PathLike, truth: str | os.PathLike | None = ReportOptions.truth,
           force: bool = False, base: str | os.PathLike | None = ReportOptions.base
           ) -> dict[str, Any]:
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
    from rptcal.report.page import report_page

    ReportOptions(truth=truth, base=base)                    # checks the options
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
        truth_doc = _read_truth(truth)
        check_truth(truth_doc, b, truth)
    bases = [Path(base)] if base is not None else []
    bases.append(Path.cwd())
    version = creator_version()

    progress = Progress("report", 5 + len(run_paths))
    with progress, atomic_dir(out, force=force) as tmp:
        page = report_page(b, run_paths, truth=truth_doc, bases=bases, version=version,
                           advance=progress.advance)
        (tmp / "index.html").write_text(page.html, encoding="utf-8")
        write_marker(tmp, "report", ["index.html"], merge=False)
        progress.advance()
    index = out / "index.html"
    size = len(page.html.encode())
    info(f"report: {index} (one self-contained HTML file, {len(page.figures)} figures embedded, "
         f"{size / 1e6:.1f} MB)")
    return {"index": str(index), "output": str(index), "figures": list(page.figures),
            "bytes": size}
