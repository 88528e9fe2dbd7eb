"""The one figure writer: a matplotlib figure rendered to a file format, and written atomically.

Every figure of rptcal goes through :func:`write_figure`: the ``--plot`` outputs of the commands
(rendered before anything is written, so that a figure that fails to render leaves no output, and
written last) and the PNGs the report embeds in its page (bytes, no file).

Examples
--------
>>> data = write_figure(fig, fmt="png")                         # doctest: +SKIP
>>> write_fragment(out, fragment, force=force)                  # doctest: +SKIP
>>> write_figure(data, plot_path, force=force)                  # doctest: +SKIP
"""

from __future__ import annotations

import io
import os
from pathlib import Path

__all__ = ["write_figure"]


def write_figure(figure, path: str | os.PathLike | None = None, *, fmt: str | None = None,
                 dpi: float | None = None, force: bool = False) -> bytes:
    """Render a figure to file content and, given ``path``, write it atomically.

    Parameters
    ----------
    figure : matplotlib.figure.Figure or bytes
        The figure, rendered with Agg (no pyplot); or the bytes of an earlier call that only
        rendered it, to write them now.
    path : path, optional
        The output file, written through :func:`rptcal.io.atomic.atomic_write_bytes` (temp file
        and rename; an existing file only with ``force``). Without it nothing is written.
    fmt : str, optional
        The format (``png``, ``pdf``, ``svg``…) [default: the suffix of ``path``, else ``png``].
        Checked beforehand by :func:`rptcal.commands.outputs.check_outputs`.
    dpi : float, optional
        Resolution [dots per inch] [default: the figure's own].
    force : bool
        Allow replacing an existing ``path``.

    Returns
    -------
    bytes
        The file content.
    """
    if isinstance(figure, bytes):
        data = figure
    else:
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        if fmt is None:
            fmt = Path(path).suffix.lower().lstrip(".") if path is not None else "png"
        FigureCanvasAgg(figure)
        buf = io.BytesIO()
        figure.savefig(buf, format=fmt, **({} if dpi is None else {"dpi": dpi}))
        data = buf.getvalue()
    if path is not None:
        from rptcal.io.atomic import atomic_write_bytes

        atomic_write_bytes(path, data, force=force)
    return data
