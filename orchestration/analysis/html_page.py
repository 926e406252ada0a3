"""The HTML of the run and sweep reports: one page template (templates/page.html) and the
pieces both reports are made of.

A page is self-contained and works offline: plotly.js is embedded once, in the page's head,
when the page has an interactive figure; each figure's PNG is embedded too, shown in print
(and where scripts do not run), and linked as its file.
"""
from __future__ import annotations

import base64
import html
from pathlib import Path
from string import Template

_TEMPLATE = Template((Path(__file__).parent / "templates" / "page.html").read_text(encoding="utf-8"))
PLOT_CONFIG = {"displaylogo": False, "responsive": True, "scrollZoom": False}


def page(title: str, parts: list[str], interactive: bool = False) -> str:
    """A whole self-contained page: the template around the body's parts, with plotly.js
    inline when `interactive` (the page has figures made by `figure(..., plot=...)`)."""
    script = ""
    if interactive:
        from plotly.offline import get_plotlyjs
        script = f"<script>{get_plotlyjs()}</script>"
    return _TEMPLATE.substitute(title=html.escape(title), script=script, body="\n".join(parts))


def heading(anchor: str, text: str) -> str:
    return f"<h2 id=\"{html.escape(anchor)}\">{html.escape(text)}</h2>"


def contents(entries: list[tuple[str, str, list[tuple[str, str]]]]) -> str:
    """The contents list: (anchor, text, [(href, text) of links beside it]) per section."""
    items = []
    for anchor, text, links in entries:
        extra = "".join(f" <a class=\"file\" href=\"{html.escape(href)}\">{html.escape(label)}</a>" for href, label in links)
        items.append(f"<li><a href=\"#{html.escape(anchor)}\">{html.escape(text)}</a>{extra}</li>")
    return "<nav id=\"contents\"><h2>Contents</h2><ul>\n" + "\n".join(items) + "\n</ul></nav>"


def figure(caption: str, png: bytes, plot=None, anchor: str = "", png_href: str = "") -> str:
    """A figure: the plotly figure `plot` (when given) on screen, the PNG in print, the caption,
    and a link to the PNG's file (`png_href`)."""
    data = base64.b64encode(png).decode("ascii")
    image = f"<img alt=\"{html.escape(caption)}\" src=\"data:image/png;base64,{data}\">"
    id_attr = f" id=\"{html.escape(anchor)}\"" if anchor else ""
    link = f" <a class=\"file\" href=\"{html.escape(png_href)}\">PNG</a>" if png_href else ""
    if plot is None:
        return f"<figure{id_attr}>{image}<figcaption>{html.escape(caption)}{link}</figcaption></figure>"
    div = plot.to_html(full_html=False, include_plotlyjs=False, config=PLOT_CONFIG,
                       div_id=f"plot-{anchor}" if anchor else None)
    return (f"<figure{id_attr} class=\"interactive\"><div class=\"plot\">{div}</div>"
            f"<div class=\"static\">{image}</div><figcaption>{html.escape(caption)}{link}</figcaption></figure>")


def cell(text: str, title: str = "", href: str = "") -> tuple[str, str, str]:
    """A table cell with a hover text (`title`) or a link (`href`)."""
    return (text, title, href)


def _cell_html(value) -> str:
    if isinstance(value, tuple):
        text, title, href = value
        inner = f"<a href=\"{html.escape(href)}\">{html.escape(text)}</a>" if href else html.escape(text)
        return f"<span title=\"{html.escape(title)}\">{inner}</span>" if title else inner
    return html.escape(value)


def table(header: tuple[str, ...], rows: list[tuple], numbers_from: int = 1, cell_class: str = "number") -> str:
    """A table whose cells from column `numbers_from` on carry `cell_class` (right-aligned numbers);
    a cell is a string or a `cell(...)`."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td class=\"{cell_class}\">{_cell_html(c)}</td>" if i >= numbers_from
                                    else f"<td>{_cell_html(c)}</td>" for i, c in enumerate(row)) + "</tr>\n"
                   for row in rows)
    return f"<table>\n<tr>{head}</tr>\n{body}</table>"
