"""An FMU that documents itself, written into a built FMU by `document`:

    documentation/index.html            what it models and every variable: causality, variability,
                                        type, unit, range, start and description (plain HTML, no
                                        external resources)
    documentation/model.png             the block with its parameters, inputs and outputs
    model.png                           the same picture as the FMU's icon (FMI 2.0, section 2.3)
    documentation/licenses/license.txt  the project's licence and the licences of what the FMU carries

and the model description's `version`, `author`, `copyright` and `license`, from the project's
metadata (`project_metadata`: pyproject.toml, or the installed distribution's metadata; the
copyright is the licence's copyright line). The pages are generated from the FMU's own model
description, so they list exactly what a host sees. Only the root element's attributes of the
model description change: its guid and everything else stay as they are. It runs after the
shim is installed (which reads the model description's variables, never these attributes).
"""
from __future__ import annotations

import html
import importlib.metadata
import importlib.util
import io
import re
import shutil
import tempfile
import tomllib
import zipfile
from collections.abc import Mapping
from pathlib import Path
from xml.etree import ElementTree
from xml.sax.saxutils import escape

from .parameters import range_text
from .shim import HEADERS

DESCRIPTION = "modelDescription.xml"
ABOUT = ("version", "author", "copyright", "license")  # the model description's attributes set here
CAUSALITIES = ("parameter", "structuralParameter", "input", "output", "independent", "local",
               "calculatedParameter")


def project_metadata(package: str) -> dict[str, str]:
    """{version, author, license, copyright, license_text} of the project `package` belongs to:
    its pyproject.toml beside the package where there is one (a source tree), else the
    installed distribution's metadata."""
    root = Path(importlib.util.find_spec(package).origin).resolve().parent.parent
    if (root / "pyproject.toml").is_file():
        project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
        license_text = (root / "LICENSE").read_text()
        declared = project["license"]  # {text = "MIT"}, or an SPDX expression "MIT"
        about = {"version": project["version"], "author": ", ".join(a["name"] for a in project["authors"]),
                 "license": declared["text"] if isinstance(declared, dict) else declared}
    else:
        name = importlib.metadata.packages_distributions()[package][0]
        meta = importlib.metadata.metadata(name)
        files = importlib.metadata.distribution(name).files or []
        license_text = next(f for f in files if f.name == "LICENSE").read_text()
        about = {"version": meta["Version"], "author": meta["Author"],
                 "license": meta["License-Expression"] or meta["License"]}
    found = re.search(r"^Copyright .*$", license_text, re.MULTILINE)
    if found is None:
        raise ValueError("the project's LICENSE has no copyright line")
    return {**about, "copyright": found.group(0), "license_text": license_text}


def document(fmu: Path, about: Mapping[str, str], carried: Mapping[str, str] | None = None) -> None:
    """Write the documentation, the icon, the licences and the `about` attributes into the FMU
    (in place); `carried`: {file name: licence text} of what else the FMU carries."""
    fmu, carried = Path(fmu), carried or {}
    with zipfile.ZipFile(fmu) as archive:
        description = archive.read(DESCRIPTION)
        root = ElementTree.fromstring(description)
        picture = model_picture(root)
        written = {DESCRIPTION: with_attributes(description, {k: about[k] for k in ABOUT}),
                   "documentation/index.html": index_html(root, about).encode(),
                   "documentation/model.png": picture, "model.png": picture,
                   "documentation/licenses/license.txt": licence_text(about["license_text"], carried).encode()}
        written.update({f"documentation/licenses/{name}": text.encode() for name, text in carried.items()})
        with tempfile.TemporaryDirectory(prefix="heartlander-doc-") as folder:
            rewritten = Path(folder) / fmu.name
            with zipfile.ZipFile(rewritten, "w", zipfile.ZIP_DEFLATED) as out:
                for info in archive.infolist():
                    if info.filename not in written:
                        out.writestr(info, archive.read(info))
                for name, data in written.items():
                    entry = zipfile.ZipInfo(name, archive.getinfo(DESCRIPTION).date_time)
                    entry.external_attr, entry.compress_type = 0o644 << 16, zipfile.ZIP_DEFLATED
                    out.writestr(entry, data)
            shutil.move(str(rewritten), fmu)


def with_attributes(description: bytes, attributes: Mapping[str, str]) -> bytes:
    """The model description with these attributes set on its root element, in its start tag
    alone: the rest of the text, the guid included, is unchanged."""
    text = description.decode("utf-8")
    start = re.search(r"<fmiModelDescription\b[^>]*>", text)
    tag = start.group(0)
    for name, value in attributes.items():
        pattern = re.compile(rf'\s{name}="[^"]*"')
        setting = f' {name}="{escape(value, {chr(34): "&quot;"})}"'
        tag = pattern.sub(lambda _, s=setting: s, tag) if pattern.search(tag) else tag[:-1] + setting + ">"
    return (text[:start.start()] + tag + text[start.end():]).encode("utf-8")


def licence_text(project: str, carried: Mapping[str, str]) -> str:
    parts = ["This FMU is licensed under the project's licence, below.", ""]
    if carried:
        parts += ["It also carries software under its own licence, each in this folder:", ""]
        parts += [f"  {name}" for name in carried] + [""]
    return "\n".join(parts) + "\n" + project


# --- index.html ---------------------------------------------------------------------------------

def _variables(root: ElementTree.Element) -> list[dict[str, str]]:
    """Each model variable as a row: name, causality, variability, type, unit, range, start,
    description (FMI 2.0's ScalarVariable or FMI 3.0's typed element)."""
    enumerations = {t.get("name"): ", ".join(f"{i.get('name')} = {i.get('value')}" for i in t.iter("Item"))
                    for t in root.iter() if t.tag in ("SimpleType", "EnumerationType")}
    rows = []
    for node in root.find("ModelVariables"):
        typed = next(iter(node)) if node.tag == "ScalarVariable" else node
        kind = typed.tag
        low, high = typed.get("min"), typed.get("max")
        if kind == "Enumeration":
            span = enumerations.get(typed.get("declaredType"), "")
        elif kind == "Boolean":
            span = "false, true"
        elif low is None and high is None:
            span = ""
        else:
            span = range_text(float(low or "-inf"), float(high or "inf"))  # as the shim's messages show it
        rows.append({"name": node.get("name"), "causality": node.get("causality") or "local",
                     "variability": node.get("variability") or "", "type": kind, "unit": typed.get("unit") or "",
                     "range": span, "start": typed.get("start") or "", "description": node.get("description") or ""})
    return rows


STYLE = ("body{font-family:sans-serif;margin:2em;max-width:80em}table{border-collapse:collapse}"
         "td,th{border:1px solid #bbb;padding:.2em .5em;text-align:left;vertical-align:top}"
         "th{background:#eee}code{white-space:nowrap}")


def index_html(root: ElementTree.Element, about: Mapping[str, str]) -> str:
    """The FMU's page: what it models, its facts, and one table per causality."""
    name, rows = root.get("modelName"), _variables(root)
    facts = [("FMI version", root.get("fmiVersion")), ("version", about["version"]), ("author", about["author"]),
             ("copyright", about["copyright"]), ("license", f'{about["license"]} (licenses/license.txt)'),
             ("generated by", root.get("generationTool")),
             ("guid" if root.get("guid") else "instantiation token", root.get("guid") or root.get("instantiationToken"))]
    experiment = root.find("DefaultExperiment")
    if experiment is not None:
        facts.append(("default experiment", ", ".join(f"{k} = {v}" for k, v in experiment.attrib.items())))
    parts = ["<!DOCTYPE html>", '<html lang="en">', '<head><meta charset="utf-8">',
             f"<title>{html.escape(name)}</title><style>{STYLE}</style></head>", "<body>",
             f"<h1>{html.escape(name)}</h1>", f"<p>{html.escape(root.get('description') or '')}</p>",
             '<p><img src="model.png" alt="the block with its parameters, inputs and outputs"></p>',
             "<table>", *(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in facts),
             "</table>"]
    columns = ("name", "causality", "variability", "type", "unit", "range", "start", "description")
    for causality in sorted({r["causality"] for r in rows}, key=_causality_order):
        chosen = [r for r in rows if r["causality"] == causality]
        parts += [f"<h2>{html.escape(causality)} ({len(chosen)})</h2>", "<table>",
                  "<tr>" + "".join(f"<th>{c}</th>" for c in columns) + "</tr>"]
        parts += ["<tr>" + "".join(f"<td><code>{html.escape(r[c])}</code></td>" if c == "name"
                                   else f"<td>{html.escape(r[c])}</td>" for c in columns) + "</tr>" for r in chosen]
        parts.append("</table>")
    return "\n".join([*parts, "</body>", "</html>", ""])


def _causality_order(causality: str) -> int:
    return CAUSALITIES.index(causality) if causality in CAUSALITIES else len(CAUSALITIES)


# --- model.png ----------------------------------------------------------------------------------

def _grouped(names: list[str]) -> list[str]:
    """Names grouped by their first dotted part: `truth.* (38)` for a group, else the name alone."""
    groups: dict[str, list[str]] = {}
    for name in names:
        groups.setdefault(name.split(".")[0], []).append(name)
    return [members[0] if len(members) == 1 else f"{head}.* ({len(members)})" for head, members in groups.items()]


def model_picture(root: ElementTree.Element) -> bytes:
    """A small PNG: the FMU as a block, its inputs on the left, its outputs on the right (grouped
    by their first name part), the number of parameters above."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    rows = _variables(root)
    inputs = _grouped([r["name"] for r in rows if r["causality"] == "input"])
    outputs = _grouped([r["name"] for r in rows if r["causality"] == "output"])
    parameters = sum(r["causality"] in ("parameter", "structuralParameter") for r in rows)
    height = max(len(inputs), len(outputs), 4)
    figure, axes = plt.subplots(figsize=(7.0, 0.9 + 0.24 * height), dpi=100)
    axes.set_xlim(0, 10)
    axes.set_ylim(-1.2, height + 0.8)
    axes.axis("off")
    axes.add_patch(plt.Rectangle((3.3, -0.5), 3.4, height, facecolor="#dde8f4", edgecolor="#24476b", lw=1.5))
    axes.text(5.0, height / 2 - 0.5, root.get("modelName"), ha="center", va="center", fontsize=9, weight="bold")
    axes.annotate(f"{parameters} parameters", xy=(5.0, height - 0.5), xytext=(5.0, height + 0.5), ha="center",
                  fontsize=8, arrowprops={"arrowstyle": "->", "color": "#555"})
    for side, names, x0, x1, align in (("in", inputs, 1.9, 3.3, "right"), ("out", outputs, 6.7, 8.1, "left")):
        for k, label in enumerate(names):
            y = height - 1 - k * (height / max(len(names), 1))
            axes.annotate("", xy=(x1, y), xytext=(x0, y), arrowprops={"arrowstyle": "->", "color": "#24476b"})
            axes.text(x0 - 0.1 if side == "in" else x1 + 0.1, y, label, ha=align, va="center", fontsize=7)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", metadata={"Software": None})
    plt.close(figure)
    return buffer.getvalue()


def carried_licences(fmi: int, shim: bool) -> dict[str, str]:
    """{file name: text} of the licences of what an FMU carries besides the project: the
    pythonfmu package and binary (pythonfmu3 for FMI 3.0) and, with the `shim`, the FMI
    headers it is compiled with."""
    library = "pythonfmu" if fmi == 2 else "pythonfmu3"
    files = importlib.metadata.distribution(library).files or []
    found = {f"{library}.txt": next(f for f in files if f.name.startswith("LICENSE")).read_text()}
    if shim:
        found["fmi2-headers.txt"] = (HEADERS / "LICENSE.txt").read_text()
    return found
