"""The ``documentation/`` folder of each FMU: its readme, variable tables, reference result."""

from __future__ import annotations

import html
import xml.etree.ElementTree as ElementTree
from pathlib import Path

from pendulum3d.fmus.catalogue import FMUS_ROOT


def documentation_sources(model_identifier: str) -> list[Path]:
    """The readme and reference result files of ``fmus/<model_identifier>/`` (no shell)."""
    folder = FMUS_ROOT / model_identifier
    if not folder.is_dir():
        return []
    return sorted(path for path in folder.iterdir() if path.is_file() and path.suffix != ".py")


def fmu_documentation(model_identifier: str, model_description: bytes) -> dict[str, bytes]:
    """The files of an FMU's ``documentation/`` folder.

    Parameters
    ----------
    model_identifier : str
    model_description : bytes
        The FMU's modelDescription.xml (the variable tables are rendered from it, so they
        always state the FMU's real start values, including baked gains).

    Returns
    -------
    dict
        File name -> content: ``readme.md``, ``index.html`` and the reference result files
        of ``fmus/<model_identifier>/``.
    """
    root = ElementTree.fromstring(model_description)
    rows = []
    for variable in root.find("ModelVariables"):
        typed = variable[0]
        rows.append(
            (
                variable.get("name"),
                variable.get("causality", "local"),
                typed.tag,
                typed.get("unit", ""),
                typed.get("start", ""),
                typed.get("min", ""),
                typed.get("max", ""),
                variable.get("description", ""),
            )
        )
    header = ("name", "causality", "type", "unit", "start", "min", "max", "description")
    readme = FMUS_ROOT / model_identifier / "readme.md"
    readme_text = readme.read_text() if readme.is_file() else f"# {model_identifier}\n"
    text = readme_text.rstrip() + "\n\n"
    html_tables = []
    for causality in ("input", "output", "parameter", "local"):
        selected = [row for row in rows if row[1] == causality]
        if not selected:
            continue
        title = f"{causality.capitalize()}s"
        text += f"## {title}\n\n| {' | '.join(header)} |\n|{'---|' * len(header)}\n"
        text += "".join(f"| {' | '.join(c.replace('|', '/') for c in row)} |\n" for row in selected)
        text += "\n"
        cells = "".join(
            "<tr>" + "".join(f"<td>{html.escape(cell)}</td>" for cell in row) + "</tr>\n"
            for row in selected
        )
        heads = "".join(f"<th>{name}</th>" for name in header)
        html_tables.append(f"<h2>{title}</h2>\n<table>\n<tr>{heads}</tr>\n{cells}</table>")
    page = (
        f'<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>{model_identifier}</title>'
        "</head><body>\n"
        f"<pre>{html.escape(readme_text)}</pre>\n" + "\n".join(html_tables) + "\n</body></html>\n"
    )
    files = {"readme.md": text.encode(), "index.html": page.encode()}
    for path in documentation_sources(model_identifier):
        if path.name != "readme.md":
            files[path.name] = path.read_bytes()
    return files
