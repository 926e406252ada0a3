"""The HTML of the run and sweep reports: one page template (templates/page.html) and the
pieces both reports are made of."""
from __future__ import annotations

import base64
import html
from pathlib import Path
from string import Template

_TEMPLATE = Template((Path(__file__).parent / "templates" / "page.html").read_text(encoding="utf-8"))


def page(title: str, parts: list[str]) -> str:
    """A whole self-contained page: the template around the body's parts."""
    return _TEMPLATE.substitute(title=html.escape(title), body="\n".join(parts))


def figure(caption: str, png: bytes) -> str:
    """A figure embedded as a data URI, with its caption."""
    data = base64.b64encode(png).decode("ascii")
    return (f"<figure><img alt=\"{html.escape(caption)}\" src=\"data:image/png;base64,{data}\">"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def table(header: tuple[str, ...], rows: list[tuple[str, ...]], numbers_from: int = 1, cell_class: str = "number") -> str:
    """A table whose cells from column `numbers_from` on carry `cell_class` (right-aligned numbers)."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td class=\"{cell_class}\">{html.escape(c)}</td>" if i >= numbers_from
                                    else f"<td>{html.escape(c)}</td>" for i, c in enumerate(row)) + "</tr>\n"
                   for row in rows)
    return f"<table>\n<tr>{head}</tr>\n{body}</table>"
