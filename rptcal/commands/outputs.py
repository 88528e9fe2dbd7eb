"""Checks and rendering shared by the commands' outputs (fragments, runs, figures).

Every command checks its outputs before any work, so that a refused output costs nothing and a
failed run leaves no file.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

from rptcal.errors import InputError, OutputExistsError


def check_output(path: Path, force: bool, what: str = "output", inputs: Sequence[Path] = ()) -> None:
    """Refuse an output that is a folder, one of the inputs, or exists without ``--force``."""
    if path.is_dir():
        raise InputError(f"{path}: {what} is a folder, expected a file name")
    resolved = path.resolve()
    for p in inputs:
        if Path(p).resolve() == resolved:
            raise InputError(f"{path}: the output is also an input")
    if (path.exists() or path.is_symlink()) and not force:
        raise OutputExistsError(f"{path}: output exists (use --force to overwrite)")


def plot_format(path: Path) -> str:
    """The figure format of ``path`` by its suffix (png, pdf, svg…); InputError when unknown."""
    from matplotlib.figure import Figure

    fmt = path.suffix.lower().lstrip(".")
    supported = Figure().canvas.get_supported_filetypes()
    if fmt not in supported:
        raise InputError(f"{path}: unsupported figure format '{path.suffix}' (use one of "
                         f"{', '.join('.' + k for k in sorted(supported))})")
    return fmt


def render_figure(fig, fmt: str, dpi: int = 120) -> bytes:
    """A matplotlib figure as file content in format ``fmt`` (rendered with Agg, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi)
    return buf.getvalue()


def write_fragment_and_figure(out_path: Path, fragment, plot_path: Path | None,
                              figure_bytes: bytes | None, *, force: bool) -> None:
    """Write a stage's fragment, then its figure (both atomic), and say so on stderr."""
    from rptcal.console import info
    from rptcal.io.atomic import atomic_write_bytes
    from rptcal.io.fragment import write_fragment

    write_fragment(out_path, fragment, force=force)
    info(f"wrote {out_path}")
    if figure_bytes is not None and plot_path is not None:
        atomic_write_bytes(plot_path, figure_bytes, force=force)
        info(f"wrote {plot_path}")
