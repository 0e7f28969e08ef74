"""``report.html``: one self-contained page of a results folder, for any browser, offline.

A run's page (a folder of ``cosim run``) holds the scenario (its description and the
resolved scenario.yaml), how the run ended, its metrics, the thesis's figure views (the
folder's PNGs, or drawn from results.mat if the run had none), its animation if the folder
has one (``cosim animate``) and the FMUs the scenario uses with their model identifier,
version and SHA-256 digest.  A comparison's page (``cosim compare``: comparison.csv) or a
study's (``cosim sweep``: summary.csv) holds the summary table and every plot of the
folder.  Images and the animation are embedded as ``data:`` URIs, the styles are inline:
the page refers to nothing outside itself.
"""

from __future__ import annotations

import base64
import csv
import hashlib
import html
import json
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["ReportError", "write_report"]

#: The thesis's figure views of a run, in the order of cosim.plots.
FIGURES = ("angles.png", "cart.png", "voltages.png", "xy.png")
#: Embedded media by suffix: MIME type.
MEDIA = {".png": "image/png", ".gif": "image/gif", ".mp4": "video/mp4"}
SUMMARIES = ("comparison.csv", "summary.csv")
STYLE = (
    "body{font-family:sans-serif;max-width:1100px;margin:1em auto;padding:0 1em;color:#222}"
    "table{border-collapse:collapse;font-size:90%}td,th{border:1px solid #bbb;padding:2px 6px;"
    "text-align:right}th{background:#eee}td:first-child,th:first-child{text-align:left}"
    "img,video{max-width:100%}pre{background:#f6f6f6;padding:.5em;overflow:auto;font-size:85%}"
)


class ReportError(ValueError):
    """The folder holds no results a report can show (one line)."""


def _data_uri(path: Path) -> str:
    encoded = base64.b64encode(path.read_bytes()).decode("ascii")
    return f"data:{MEDIA[path.suffix.lower()]};base64,{encoded}"


def _media(path: Path, caption: str) -> str:
    uri = _data_uri(path)
    if path.suffix.lower() == ".mp4":
        element = f'<video controls loop src="{uri}"></video>'
    else:
        element = f'<img alt="{html.escape(caption)}" src="{uri}">'
    return f"<figure>{element}<figcaption>{html.escape(caption)}</figcaption></figure>"


def _table(headers: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(cell))}</td>" for cell in row) + "</tr>"
        for row in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def _number(value) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return "-" if value is None else str(value)


def _page(title: str, sections: list[str]) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>"
        f"<h1>{html.escape(title)}</h1>" + "\n".join(sections) + "</body></html>\n"
    )


def fmu_rows(scenario) -> list[list[str]]:
    """Instance, model identifier, version, FMI version, SHA-256 and file of each FMU the
    scenario uses (our FMUs as built from the sources now)."""
    from pendulum3d.cosim.fmu_archive import model_description
    from pendulum3d.cosim.run import our_fmus

    built = our_fmus(scenario)
    components = dict(scenario.components)
    if scenario.system is not None:
        components.update(scenario.system.components)
    rows = []
    for instance, component in components.items():
        path = component.fmu or built[component.model_identifier]
        description = model_description(path)
        digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        rows.append([
            instance, description.coSimulation.modelIdentifier, description.version or "-",
            description.fmiVersion, digest, Path(path).name,
        ])  # fmt: skip
    return rows


def _run_figures(folder: Path, scenario, metrics: dict, staging: Path) -> list[Path]:
    """The folder's figure views, or the same drawn from results.mat into ``staging``."""
    present = [folder / name for name in FIGURES if (folder / name).is_file()]
    if present:
        return present
    from pendulum3d.controllers.registry import CONTROLLERS
    from pendulum3d.cosim.plots import plot_runs
    from pendulum3d.cosim.results import PLOT_ROWS, Decimated, mat_blocks

    rows = Decimated(PLOT_ROWS)
    names = None
    for block in mat_blocks(folder / "results.mat"):
        if names is None:
            names = list(block)
            rows.open(names)
        rows.write(np.column_stack([block[name] for name in names]))
    columns = rows.columns()
    if not columns or "plant.psi" not in columns or not columns["time"].size:
        return []
    title = CONTROLLERS[metrics["controller"]].title if metrics.get("controller") else ""
    return plot_runs([(title, columns)], staging, title=scenario.name)


def _animation(folder: Path) -> Path | None:
    for name in ("animation.mp4", "animation.gif"):
        if (folder / name).is_file():
            return folder / name
    return None


def _run_page(folder: Path) -> str:
    from pendulum3d.cosim.scenario import ScenarioError, load_scenario

    metrics = json.loads((folder / "metrics.json").read_text())
    document = (folder / "scenario.yaml").read_text()
    try:
        scenario = load_scenario(folder / "scenario.yaml")
    except ScenarioError as error:
        raise ReportError(str(error)) from None
    ended = "completed" if metrics.get("completed") else f"stopped: {metrics.get('stop_message')}"
    sections = [
        f"<p>{html.escape(scenario.description)}</p>",
        f"<p>Controller <b>{html.escape(str(metrics.get('controller')))}</b>, "
        f"{html.escape(str(metrics.get('algorithm')))}, "
        f"{_number(metrics.get('simulated_time_s'))} s simulated: {html.escape(ended)}.</p>",
        "<h2>Metrics</h2>",
        _table(
            ["metric", "value"],
            [[k, _number(v)] for k, v in metrics.items() if not isinstance(v, dict | list)],
        ),  # fmt: skip
    ]
    with tempfile.TemporaryDirectory() as staging:
        figures = _run_figures(folder, scenario, metrics, Path(staging))
        sections.append("<h2>Figures</h2>")
        sections += [_media(path, path.stem) for path in figures] or ["<p>No rows recorded.</p>"]
    animation = _animation(folder)
    sections.append("<h2>Animation</h2>")
    sections.append(
        _media(animation, animation.name)
        if animation is not None
        else f"<p>None in the folder (<code>cosim animate {html.escape(str(folder))}</code>).</p>"
    )
    sections += [
        "<h2>FMUs</h2>",
        "<p>The FMUs this scenario uses, as found when the report was written.</p>",
        _table(
            ["instance", "model identifier", "version", "FMI", "SHA-256", "file"],
            fmu_rows(scenario),
        ),
        "<h2>Scenario as run</h2>",
        f"<pre>{html.escape(document)}</pre>",
    ]
    return _page(f"{scenario.name}: {metrics.get('controller')}", sections)


def _summary_page(folder: Path, summary: Path) -> str:
    with open(summary, newline="") as file:
        rows = list(csv.reader(file))
    kind = "Comparison" if summary.name == "comparison.csv" else "Study"
    sections = [
        f"<h2>{kind} summary ({html.escape(summary.name)})</h2>",
        _table(rows[0], rows[1:]) if rows else "<p>Empty.</p>",
        "<h2>Plots</h2>",
    ]
    plots = sorted(folder.glob("*.png"))
    sections += [_media(path, path.stem) for path in plots] or ["<p>No plots.</p>"]
    animation = _animation(folder)
    if animation is not None:
        sections += ["<h2>Animation</h2>", _media(animation, animation.name)]
    return _page(f"{kind}: {folder.name}", sections)


def write_report(folder: Path | str, out: Path | str | None = None) -> Path:
    """Write ``report.html`` of a results folder (run, comparison or study).

    Parameters
    ----------
    folder : path
        A folder of ``cosim run``, ``cosim compare`` or ``cosim sweep``.
    out : path, optional
        The page (default ``folder/report.html``).

    Returns
    -------
    Path
        The page written.

    Raises
    ------
    ReportError
        Not a results folder (one line).
    """
    folder = Path(folder)
    summary = next((folder / n for n in SUMMARIES if (folder / n).is_file()), None)
    if folder.is_dir() and all(
        (folder / name).is_file() for name in ("results.mat", "metrics.json", "scenario.yaml")
    ):
        page = _run_page(folder)
    elif summary is not None:
        page = _summary_page(folder, summary)
    else:
        raise ReportError(
            f"{folder}: not a results folder (a run's results.mat, metrics.json and "
            f"scenario.yaml, or a comparison.csv or summary.csv)"
        )
    out = folder / "report.html" if out is None else Path(out)
    staging = out.with_name(f".{out.name}.partial")
    staging.write_text(page, encoding="utf-8")
    staging.replace(out)
    return out
