"""The self-contained HTML report: parameter tables and figures of a bundle and its runs.

The page is one self-contained HTML file: inline CSS, and every figure embedded as a base64 PNG
(``data:`` URI), so the file can be mailed or archived alone and opens offline in any browser.
These are the page's building blocks; the page itself is assembled in :mod:`rptcal.report.page`,
its figures rendered by :mod:`rptcal.report.embed`.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Mapping, Sequence
from typing import Any

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2rem auto;max-width:1200px;
color:#1d2430;padding:0 1rem;line-height:1.45}
h1{font-size:1.6rem;margin-bottom:.2rem}h2{margin-top:2.2rem;border-bottom:2px solid #dde3ea;
padding-bottom:.2rem}h3{margin-top:1.4rem}
.meta{color:#5a6675;font-size:.9rem}
table{border-collapse:collapse;margin:.6rem 0;font-size:.9rem}
th,td{border:1px solid #d4dbe3;padding:.25rem .6rem;text-align:right}
th{background:#f1f4f8;text-align:center}td.l{text-align:left}
.ok{color:#1a7f37;font-weight:600}.bad{color:#b42318;font-weight:600}
figure{margin:1rem 0}figure img{max-width:100%;border:1px solid #e3e8ee}
figcaption{color:#5a6675;font-size:.88rem}
code{background:#f1f4f8;padding:0 .2rem;border-radius:3px}
nav a{margin-right:1rem}
.synthetic{background:#fff7e0;border:1px solid #f0d58a;padding:.5rem .8rem;border-radius:4px}
"""


def esc(x: Any) -> str:
    return html.escape(str(x))


def fmt(x: Any, digits: int = 4) -> str:
    """A number for a table cell: 4 significant digits, '–' for missing or NaN."""
    if x is None:
        return "–"
    if isinstance(x, (bool,)):
        return str(x)
    try:
        v = float(x)
    except (TypeError, ValueError):
        return esc(x)
    if not math.isfinite(v):
        return "–"
    return f"{v:.{digits}g}"


def table(header: Sequence[str], rows: Sequence[Sequence[Any]], *, left: int = 1) -> str:
    """An HTML table; the first ``left`` columns are left-aligned text."""
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = []
    for row in rows:
        cells = []
        for i, c in enumerate(row):
            cls = ' class="l"' if i < left else ""
            cells.append(f"<td{cls}>{c if isinstance(c, Raw) else (esc(c) if i < left else fmt(c))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


class Raw(str):
    """Already-escaped HTML for a table cell."""


def figure(src: str, caption: str) -> str:
    """A figure whose image is at ``src`` (a URL or path)."""
    return (f'<figure><img src="{esc(src)}" alt="{esc(caption)}">'
            f"<figcaption>{esc(caption)}</figcaption></figure>")


def embedded_figure(png: bytes, caption: str, name: str, note: str = "") -> str:
    """A figure with its PNG embedded as a ``data:`` URI.

    Parameters
    ----------
    png : bytes
        The PNG file.
    caption : str
        Caption (plain text).
    name : str
        Figure name, used as the element id (``pump_fig9``).
    note : str
        Extra caption text (plain text), e.g. an explanation of a feature of the figure.
    """
    data = base64.b64encode(png).decode("ascii")
    extra = f"<br>{esc(note)}" if note else ""
    return (f'<figure id="{esc(name)}"><img src="data:image/png;base64,{data}" '
            f'alt="{esc(caption)}" data-name="{esc(name)}">'
            f"<figcaption><b>{esc(name)}</b>: {esc(caption)}{extra}</figcaption></figure>")


def verdict(ok: bool | None, text: str = "") -> Raw:
    if ok is None:
        return Raw("–")
    return Raw(f'<span class="{"ok" if ok else "bad"}">{"pass" if ok else "FAIL"}</span>'
               + (f" {esc(text)}" if text else ""))


def page(title: str, meta: str, sections: Sequence[tuple[str, str, str]]) -> str:
    """The whole page. ``sections`` are (anchor, heading, html body)."""
    nav = "".join(f'<a href="#{esc(a)}">{esc(h)}</a>' for a, h, _ in sections)
    body = "".join(f'<h2 id="{esc(a)}">{esc(h)}</h2>{b}' for a, h, b in sections)
    return (f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>"
            f"<h1>{esc(title)}</h1><p class=\"meta\">{meta}</p><nav>{nav}</nav>{body}"
            f"</body></html>\n")


def dict_rows(d: Mapping[str, Any]) -> list[list[Any]]:
    return [[k, v] for k, v in d.items()]
