"""The checks of the commands' outputs (fragments, runs, tables, figures, folders).

Every command checks its outputs before any work, so that a refused output costs nothing and a
failed run leaves no file: an output file (and its figure) with :func:`check_outputs`, an
output folder with :func:`check_output_folder`. The rules (SPEC §4, issue #14):

* no command writes over any of its inputs, not even with ``--force``: an output that is an input
  (the same path, or the same file through a symbolic or hard link) is refused;
* a bundle version (``NAME-vNNNN.h5``, or any file holding an ``rptcal.bundle``) is never replaced;
* an output's suffix must match what is written (no HDF5 under ``.csv``);
* ``--force`` on an output *folder* replaces only an earlier output of the same command, which the
  command recognises by the marker file :data:`MARKER` it writes into the folder; a folder that
  holds an input, a file the command did not write, or no marker is refused.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rptcal.errors import InputError, OutputExistsError

__all__ = ["MARKER", "BUNDLE_VERSION_NAME", "same_file", "check_not_input", "check_suffix",
           "is_bundle_version", "FigureRule", "PLOT", "FRICTION_PLOT", "TABLES_PLOT",
           "figure_format", "check_outputs", "check_output_folder", "read_marker", "write_marker",
           "write_fragment_and_figure"]

#: The marker file a command writes into an output folder: ``{"command": …, "files": […]}``.
MARKER = ".rptcal-output.json"

#: File names of bundle versions (SPEC §5): ``NAME-vNNNN.h5``.
BUNDLE_VERSION_NAME = re.compile(r"^.+-v\d{4,}\.h5$")

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """True when ``a`` and ``b`` name the same file (same real path, or the same inode)."""
    pa, pb = Path(a), Path(b)
    try:
        if os.path.realpath(pa) == os.path.realpath(pb):
            return True
        return pa.exists() and pb.exists() and os.path.samefile(pa, pb)
    except OSError:
        return False


def _inside(path: str | os.PathLike, folder: Path) -> bool:
    """True when ``path`` lies (through any link) inside ``folder``."""
    real = Path(os.path.realpath(path))
    root = Path(os.path.realpath(folder))
    return real == root or root in real.parents


def check_not_input(path: str | os.PathLike, inputs: Iterable[str | os.PathLike]) -> None:
    """Refuse an output that is one of the command's inputs (even with ``--force``).

    Raises
    ------
    InputError
        ``<path>: is an input of this command; choose another output``.
    """
    for p in inputs:
        if p is not None and same_file(path, p):
            raise InputError(f"{path}: is an input of this command; choose another output")


def check_suffix(path: str | os.PathLike, suffixes: Sequence[str], written: str) -> None:
    """Refuse an output whose suffix does not match what is written into it.

    Parameters
    ----------
    path : path
        The output.
    suffixes : sequence of str
        The suffixes that match (lower case, with the dot).
    written : str
        What the file will hold, for the message ("an HDF5 fragment").
    """
    suffix = Path(path).suffix.lower()
    if suffix not in suffixes:
        raise InputError(f"{path}: the output is {written}, but its suffix is "
                         f"'{Path(path).suffix}' (use {', '.join(suffixes)})")


def is_bundle_version(path: str | os.PathLike) -> bool:
    """True when an existing ``path`` is a bundle version (by its name or its content)."""
    p = Path(path)
    if not p.is_file():
        return False
    if BUNDLE_VERSION_NAME.match(p.name):
        return True
    try:
        with open(p, "rb") as fh:
            if fh.read(8) != _HDF5_SIGNATURE:
                return False
        import h5py

        with h5py.File(p, "r") as fh:
            return str(fh.attrs.get("schema", "")) == "rptcal.bundle"
    except (OSError, ValueError):
        return False


def _check_parents(path: Path) -> None:
    """Refuse an output below a file (its folder could never be created)."""
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"{path}: cannot create the output folder ({parent} is a file, "
                                 "not a folder)")
            return


@dataclass(frozen=True)
class FigureRule:
    """How a command checks its figure output (``--plot``) and words a refusal.

    The checks are the same for every command; the wording is each command's own (kept as it
    was, since users and scripts match on it).

    Attributes
    ----------
    formats : tuple of str or None
        The suffixes accepted (lower case, with the dot); None: every format matplotlib writes.
    what : str
        How the "is a folder" message names the output.
    unknown : str
        The message for a format not accepted; ``{path}``, ``{suffix}`` (as given), ``{fmt}``
        (lower case, no dot) and ``{choices}`` are filled in.
    same : str
        The message for a figure that names the main output; ``{path}`` is filled in.
    """

    formats: tuple[str, ...] | None = None
    what: str = "--plot"
    unknown: str = "{path}: unsupported figure format '{suffix}' (use one of {choices})"
    same: str = "{path}: --plot and -o name the same file"


#: ``--plot`` of emulate, sweep and calibrate-dtc: any format matplotlib writes.
PLOT = FigureRule()

#: ``--plot`` of fit-friction and identify-inertia.
FRICTION_PLOT = FigureRule(unknown="{path}: unknown figure format '.{fmt}' (use one of {choices})",
                           same="{path}: the figure and the fragment cannot be the same file")

#: ``--plot`` of build-tables: PNG, PDF or SVG.
TABLES_PLOT = FigureRule(formats=(".png", ".pdf", ".svg"), what="figure",
                         unknown="{path}: unknown figure format '{suffix}' (use {choices})")


def figure_format(path: str | os.PathLike, rule: FigureRule = PLOT) -> str:
    """The figure format of ``path`` by its suffix (``png``, ``pdf``, ``svg``…).

    Raises
    ------
    InputError
        The suffix is not a format of ``rule`` (worded by ``rule.unknown``).
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if rule.formats is not None:
        ok, choices = path.suffix.lower() in rule.formats, ", ".join(rule.formats)
    else:
        from matplotlib.figure import Figure

        supported = Figure().canvas.get_supported_filetypes()
        ok, choices = fmt in supported, ", ".join("." + k for k in sorted(supported))
    if not ok:
        raise InputError(rule.unknown.format(path=path, suffix=path.suffix, fmt=fmt,
                                             choices=choices))
    return fmt


def check_outputs(output: str | os.PathLike, plot: str | os.PathLike | None = None,
                  force: bool = False, inputs: Iterable[str | os.PathLike] = (), *,
                  suffixes: Sequence[str] | None = None, written: str = "",
                  fragment: bool = False, figure: FigureRule = PLOT
                  ) -> tuple[Path, Path | None, str | None]:
    """Check a command's output file, and its figure, before any work.

    The one check of every output file (folders: :func:`check_output_folder`). In order: the
    figure is not the output itself; then for the output and then the figure: not a folder,
    its folder can be made, not an input, the right suffix (for the figure: a format of
    ``figure``), not a bundle version, and not existing unless ``force``.

    Parameters
    ----------
    output : path
        The output file.
    plot : path, optional
        The figure (``--plot``).
    force : bool
        ``--force``: an existing output (not an input, not a bundle) may be replaced.
    inputs : iterable of path
        Every input of the command; no output may be one of them.
    suffixes : sequence of str, optional
        The suffixes that match what is written into ``output`` (checked when given).
    written : str
        What ``output`` holds, for the suffix message ("a table (.parquet or .csv)").
    fragment : bool
        ``output`` is a stage's HDF5 fragment: the HDF5 suffixes, "an HDF5 fragment".
    figure : FigureRule
        The formats of the figure and the wording of its refusals.

    Returns
    -------
    tuple
        ``(output, plot or None, figure format or None)``.

    Raises
    ------
    InputError
        An output is a folder, lies below a file, is an input, has the wrong suffix or is a
        bundle version; or the figure is the output.
    OutputExistsError
        An output exists and ``force`` is false.
    """
    out = Path(output)
    plot_path = Path(plot) if plot is not None else None
    if plot_path is not None and plot_path.resolve() == out.resolve():
        raise InputError(figure.same.format(path=plot_path))
    if fragment:
        from rptcal.io.tables import HDF5_SUFFIXES

        suffixes, written = HDF5_SUFFIXES, "an HDF5 fragment"
    inputs = list(inputs)

    def output_suffix(path: Path) -> None:
        if suffixes is not None:
            check_suffix(path, suffixes, written or "a file of another format")

    _check_file(out, force, "output", inputs, output_suffix)
    if plot_path is None:
        return out, None, None
    fmt = _check_file(plot_path, force, figure.what, inputs, lambda p: figure_format(p, figure))
    return out, plot_path, fmt


def _check_file(path: Path, force: bool, what: str, inputs: list,
                check_kind: Callable[[Path], Any]) -> Any:
    """The checks of :func:`check_outputs` on one file; ``check_kind(path)`` checks its suffix
    (and returns what it returns)."""
    if path.is_dir():
        raise InputError(f"{path}: {what} is a folder, expected a file name")
    _check_parents(path)
    check_not_input(path, inputs)
    kind = check_kind(path)
    if is_bundle_version(path):
        raise InputError(f"{path}: is a bundle version, and bundles are never replaced; "
                         "choose another output")
    if (path.exists() or path.is_symlink()) and not force:
        raise OutputExistsError(f"{path}: output exists (use --force to overwrite)")
    return kind


# --- output folders ---------------------------------------------------------------------------

def read_marker(folder: str | os.PathLike) -> dict | None:
    """The marker of an output folder (``command``, ``files``), or None when absent or invalid."""
    try:
        doc = json.loads((Path(folder) / MARKER).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    if not (isinstance(doc, dict) and isinstance(doc.get("command"), str)
            and isinstance(doc.get("files"), list)
            and all(isinstance(f, str) for f in doc["files"])):
        return None
    return doc


def write_marker(folder: str | os.PathLike, command: str, files: Iterable[str], *,
                 merge: bool = True) -> Path:
    """Record (atomically) that ``files`` (relative to ``folder``) are outputs of ``command``.

    With ``merge`` the files of an earlier marker of the same command are kept, so a folder that
    a command fills over several runs stays recognised. Write the marker *before* the files it
    claims, so an interrupted run never leaves an output that the next run would not recognise.
    """
    from rptcal import __version__
    from rptcal.io.atomic import atomic_write_text

    folder = Path(folder)
    names = set(files)
    old = read_marker(folder) if merge else None
    if old is not None and old["command"] == command:
        names |= set(old["files"])
    doc = {"command": command, "files": sorted(names), "rptcal": __version__}
    folder.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(folder / MARKER, json.dumps(doc, indent=1) + "\n", force=True)


def _entries(folder: Path) -> list[str]:
    """Every file (and link) below ``folder`` as a relative POSIX path, the marker excluded."""
    out = []
    for root, dirs, files in os.walk(folder):
        base = Path(root)
        for name in files + [d for d in dirs if (base / d).is_symlink()]:
            rel = (base / name).relative_to(folder).as_posix()
            if rel != MARKER:
                out.append(rel)
    return sorted(out)


def check_output_folder(folder: str | os.PathLike, command: str, *, force: bool,
                        inputs: Iterable[str | os.PathLike] = (), replace: bool = False,
                        writes: Iterable[str] = (),
                        legacy: Callable[[Path], set[str] | None] | None = None) -> None:
    """Check an output folder before any work.

    Parameters
    ----------
    folder : path
        The output folder (it need not exist).
    command : str
        The command that writes it (``report``, ``synth``, ``pipeline``), as in its marker.
    force : bool
        ``--force``: an earlier output of ``command`` may be replaced.
    inputs : iterable of path
        Every input of the command; none may lie in the folder.
    replace : bool
        The command replaces the folder as a whole (``report``): every file in it must be an
        earlier output. Otherwise only the files named by ``writes`` are replaced, and only
        those must be earlier outputs; other files stay untouched.
    writes : iterable of str
        With ``replace`` false: the files (relative paths) the command writes.
    legacy : callable, optional
        ``legacy(folder)``: the files an older rptcal wrote there without a marker, recognised by
        their content, or None.

    Raises
    ------
    InputError
        The folder is a file or lies below one, holds an input, has no marker of ``command``, or
        holds a file that the command would replace but did not write.
    OutputExistsError
        Something would be replaced and ``force`` is false.
    """
    folder = Path(folder)
    _check_parents(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: the output folder is a file; choose another output")
    for p in inputs:
        if p is not None and Path(p).exists() and _inside(p, folder):
            raise InputError(f"{folder}: holds {p}, an input of this command; choose another "
                             "output")
    if not folder.is_dir():
        return
    if replace:
        existing = _entries(folder)
    else:
        existing = [w for w in writes if (folder / w).exists() or (folder / w).is_symlink()]
    if not existing:
        return
    if not force:
        where = folder if replace else folder / existing[0]
        raise OutputExistsError(f"{where}: output exists (use --force to overwrite)")
    marker = read_marker(folder)
    if marker is not None and marker["command"] == command:
        known: set[str] | None = set(marker["files"])
    else:
        known = legacy(folder) if legacy is not None else None
    if known is None:
        whose = (f"an output of rptcal {marker['command']}" if marker is not None
                 else f"no {MARKER}")
        raise InputError(f"{folder}: not an earlier output of rptcal {command} ({whose}); "
                         "--force replaces only that: choose another output")
    foreign = [e for e in existing if e not in known]
    if foreign:
        more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
        raise InputError(f"{folder}: holds {foreign[0]}{more}, not written by rptcal {command}; "
                         "--force replaces only an earlier output: choose another output")


# --- fragments and their figures -----------------------------------------------------------

def write_fragment_and_figure(out_path: Path, fragment, plot_path: Path | None,
                              figure_bytes: bytes | None, *, force: bool) -> None:
    """Write a stage's fragment, then its figure (rendered beforehand by
    :func:`rptcal.report.figure_file.write_figure`), both atomic, and say so on stderr."""
    from rptcal.console import info
    from rptcal.io.fragment import write_fragment
    from rptcal.report.figure_file import write_figure

    write_fragment(out_path, fragment, force=force)
    info(f"wrote {out_path}")
    if figure_bytes is not None and plot_path is not None:
        write_figure(figure_bytes, plot_path, force=force)
        info(f"wrote {plot_path}")
