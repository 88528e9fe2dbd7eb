"""The report's figures: rendered to PNG in memory and embedded in the page, each named uniquely."""

from __future__ import annotations

from rptcal.report import html as H
from rptcal.report.figure_file import write_figure

__all__ = ["EmbeddedFigures", "DPI"]

#: Resolution of the embedded PNGs [dots per inch].
DPI = 110


class EmbeddedFigures:
    """The figures of one page, in the order they were added.

    Attributes
    ----------
    names : list of str
        The figure names (``fig4_tables``, ``pump_fig9``…), unique within the page.
    """

    def __init__(self) -> None:
        self.names: list[str] = []

    def add(self, fig, name: str, caption: str, note: str = "") -> str:
        """Render ``fig`` (then clear it) and return its ``<figure>`` element.

        Parameters
        ----------
        fig : matplotlib.figure.Figure
            The figure.
        name : str
            Its name; a name already on the page gets ``_2``, ``_3``… appended.
        caption : str
            Caption (plain text).
        note : str
            Extra caption text (plain text).

        Returns
        -------
        str
            The HTML, with the PNG as a ``data:`` URI (:func:`rptcal.report.html.embedded_figure`).
        """
        base, k = name, 2
        while name in self.names:
            name, k = f"{base}_{k}", k + 1
        self.names.append(name)
        png = write_figure(fig, fmt="png", dpi=DPI)
        fig.clear()
        return H.embedded_figure(png, caption, name, note)
