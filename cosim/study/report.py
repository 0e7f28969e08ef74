"""What a person looks at after a study: the summary table and the plots.

``summary.csv`` / ``summary.md`` (and the printed table): per controller the cases, how
many balanced (``ok``), fell, timed out or failed, the range of each numeric key path over
the balancing cases and the median of the study's metrics over them.  Plots: for one
varied key, each metric against it per controller (``metrics_vs_<key>.png``); for two
keys, a map per controller of where it balances (``balance_map.png``); for random
samples, the success rate (``success_rate.png``) and the metrics' distributions
(``distributions.png``) per controller.
"""

from __future__ import annotations

import csv
import io
import math
import re
import statistics
from pathlib import Path

from pendulum3d.cosim.study.spec import Study, is_number
from pendulum3d.cosim.study.table import STATUSES

#: Metrics that are bookkeeping, not a figure of merit: never summarised or plotted.
BOOKKEEPING = {"fell", "completed", "fall_time_s", "simulated_time_s", "steps", "window_start_s"}
#: The metrics summarised and plotted when the study names none.
DEFAULT_FIGURES = ("max_abs_psi_deg", "rms_psi_window_deg", "max_abs_V_x")
#: Marker colour of each status in the maps.
COLOURS = {"ok": "tab:green", "fell": "tab:red", "timeout": "tab:purple", "error": "black"}
#: Sizes of the plots, for a report page: resolution [dpi], figure width, height per
#: panel and per map panel, the success rate's width per controller (at least
#: ``BAR_MIN_WIDTH``) and height [in].
DPI = 110
WIDTH, PANEL_HEIGHT, BOX_PANEL_HEIGHT, MAP_PANEL = 8.0, 2.6, 2.8, (5.0, 4.0)
BAR_WIDTH, BAR_MIN_WIDTH, BAR_HEIGHT = 1.6, 5.0, 3.5
#: Font sizes [pt]: legends (the map's smaller), metric names on the y axes, the map's
#: panel titles, the bars' percentages.
LEGEND_PT, MAP_LEGEND_PT, METRIC_PT, MAP_TITLE_PT, BAR_LABEL_PT = 8, 7, 8, 10, 9
#: Marker sizes [pt]: the balance line, a case's metric, a case in the map (area, pt^2).
LINE_MARKER, CASE_MARKER, MAP_MARKER_AREA = 3, 4, 14
#: The success rate's axis top and its labels' height above the bars [%].
RATE_TOP, RATE_LABEL_ABOVE = 105, 1


def figures_of(study: Study) -> list[str]:
    """The metrics the summary and the plots show."""
    named = study.document.get("metrics")
    chosen = study.metrics if named else DEFAULT_FIGURES
    return [name for name in chosen if name not in BOOKKEEPING]


def numeric_keys(study: Study, records: list[dict]) -> list[str]:
    """The key paths whose values are all numbers."""
    return [
        key
        for key in study.keys
        if records and all(is_number(r["values"].get(key)) for r in records)
    ]


def aligned_table(headers: list[str], rows: list[list[str]]) -> str:
    """Text table: the first column left-aligned, the others right-aligned."""
    widths = [max(len(row[i]) for row in [headers, *rows]) for i in range(len(headers))]
    lines = []
    for row in [headers, *rows]:
        cells = zip(row, widths, strict=True)
        lines.append("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(cells)))
    return "\n".join(lines)


def _fmt(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def summary_rows(study: Study, records: list[dict]) -> tuple[list[str], list[list]]:
    """Header and one row per controller of the summary."""
    keys = numeric_keys(study, records)
    figures = figures_of(study)
    headers = ["controller", "cases", *STATUSES, "balanced_%"]
    headers += [f"{key} balanced" for key in keys] + [f"median {name}" for name in figures]
    rows = []
    for controller in study.controllers:
        mine = [r for r in records if r["controller"] == controller]
        ok = [r for r in mine if r["status"] == "ok"]
        row = [controller, len(mine), *(sum(r["status"] == s for r in mine) for s in STATUSES)]
        row.append(100.0 * len(ok) / len(mine) if mine else None)
        for key in keys:
            values = [r["values"][key] for r in ok]
            row.append(f"{min(values):.4g}..{max(values):.4g}" if values else None)
        for name in figures:
            values = [r["metrics"][name] for r in ok if is_number(r["metrics"].get(name))]
            row.append(statistics.median(values) if values else None)
        rows.append(row)
    return headers, rows


def write_report(out: Path, study: Study, records: list[dict], plot: bool = True) -> str:
    """summary.csv, summary.md and (``plot``) the PNG plots; returns the summary as text."""
    records = sorted(records, key=lambda r: r["index"])
    headers, rows = summary_rows(study, records)
    text = io.StringIO()
    csv.writer(text).writerows([headers, *rows])  # None written as an empty field
    (out / "summary.csv").write_text(text.getvalue())
    shown = [[_fmt(v) for v in row] for row in rows]
    markdown = [f"| {' | '.join(headers)} |", "|" + "---|" * len(headers)]
    markdown += [f"| {' | '.join(row)} |" for row in shown]
    (out / "summary.md").write_text(
        f"# {study.name}: {len(records)} cases\n\n{study.description}\n\n"
        + "\n".join(markdown)
        + "\n"
    )
    if plot and records:
        plot_study(out, study, records)
    return aligned_table(headers, shown)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(figure, path: Path) -> Path:
    """Lay ``figure`` out, write it to ``path`` (PNG) and close it; ``path``."""
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    _pyplot().close(figure)
    return path


def _file_name(key: str) -> str:
    return re.sub(r"[^0-9A-Za-z_.-]+", "_", key)


def plot_study(out: Path, study: Study, records: list[dict]) -> list[Path]:
    """The plots that fit the study's shape (see the module docstring); their paths."""
    keys = numeric_keys(study, records)
    figures = figures_of(study)
    written = []
    if len(study.grid) == 1 and not study.sampled and keys:
        written.append(_metrics_against(out, study, records, keys[0], figures))
    if len(keys) == 2:
        written.append(_balance_map(out, study, records, keys))
    if study.sampled:
        written += _sample_plots(out, study, records, figures)
    return written


def _metrics_against(out, study, records, key, figures) -> Path:
    plt = _pyplot()
    rows = len(figures) + 1
    figure, axes = plt.subplots(
        rows, 1, figsize=(WIDTH, PANEL_HEIGHT * rows), sharex=True, squeeze=False
    )
    for controller in study.controllers:
        mine = [r for r in records if r["controller"] == controller]
        x = [r["values"][key] for r in mine]
        balanced = [1.0 if r["status"] == "ok" else 0.0 for r in mine]
        (line,) = axes[0, 0].plot(x, balanced, "o-", label=controller, markersize=LINE_MARKER)
        for axis, name in zip(axes[1:, 0], figures, strict=True):
            y = [_number((r["metrics"] or {}).get(name)) for r in mine]
            axis.plot(x, y, "-", color=line.get_color())
            for r, xv, yv in zip(mine, x, y, strict=True):
                marker = "o" if r["status"] == "ok" else "x"
                axis.plot([xv], [yv], marker, color=line.get_color(), markersize=CASE_MARKER)
    axes[0, 0].set_ylabel("balances")
    axes[0, 0].set_yticks([0, 1], ["no", "yes"])
    axes[0, 0].legend(fontsize=LEGEND_PT, loc="best")
    for axis, name in zip(axes[1:, 0], figures, strict=True):
        axis.set_ylabel(name, fontsize=METRIC_PT)
    axes[-1, 0].set_xlabel(key)
    for axis in axes[:, 0]:
        axis.grid(True, alpha=0.4)
    figure.suptitle(f"{study.name}: metrics against {key} (x: did not balance)")
    return _save(figure, out / f"metrics_vs_{_file_name(key)}.png")


def _number(value) -> float:
    return float(value) if is_number(value) else math.nan


def _balance_map(out, study, records, keys) -> Path:
    plt = _pyplot()
    n = len(study.controllers)
    columns = min(n, 2)
    rows = math.ceil(n / columns)
    figure, axes = plt.subplots(
        rows,
        columns,
        figsize=(MAP_PANEL[0] * columns, MAP_PANEL[1] * rows),
        squeeze=False,
        sharex=True,
        sharey=True,
    )
    for axis, controller in zip(axes.flat, study.controllers, strict=False):
        mine = [r for r in records if r["controller"] == controller]
        for status in STATUSES:
            chosen = [r for r in mine if r["status"] == status]
            if chosen:
                axis.scatter(
                    [r["values"][keys[0]] for r in chosen],
                    [r["values"][keys[1]] for r in chosen],
                    s=MAP_MARKER_AREA,
                    color=COLOURS[status],
                    label=status,
                    marker="o" if status == "ok" else "x",
                )
        ok = sum(r["status"] == "ok" for r in mine)
        axis.set_title(f"{controller}: balances in {ok}/{len(mine)}", fontsize=MAP_TITLE_PT)
        axis.set_xlabel(keys[0])
        axis.set_ylabel(keys[1])
        axis.grid(True, alpha=0.4)
        axis.legend(fontsize=MAP_LEGEND_PT, loc="best")
    for axis in list(axes.flat)[n:]:
        axis.set_visible(False)
    figure.suptitle(f"{study.name}: where each controller balances")
    return _save(figure, out / "balance_map.png")


def _sample_plots(out, study, records, figures) -> list[Path]:
    plt = _pyplot()
    controllers = study.controllers
    rates = []
    for controller in controllers:
        mine = [r for r in records if r["controller"] == controller]
        rates.append(100.0 * sum(r["status"] == "ok" for r in mine) / max(len(mine), 1))
    figure, axis = plt.subplots(
        figsize=(max(BAR_MIN_WIDTH, BAR_WIDTH * len(controllers)), BAR_HEIGHT)
    )
    axis.bar(controllers, rates, color="tab:green")
    axis.set_ylabel("balanced [%]")
    axis.set_ylim(0, RATE_TOP)
    for i, rate in enumerate(rates):
        axis.text(i, rate + RATE_LABEL_ABOVE, f"{rate:.0f} %", ha="center", fontsize=BAR_LABEL_PT)
    axis.set_title(f"{study.name}: success rate over {study.n_samples} random cases")
    paths = [_save(figure, out / "success_rate.png")]
    if figures:
        figure, axes = plt.subplots(
            len(figures), 1, figsize=(WIDTH, BOX_PANEL_HEIGHT * len(figures)), squeeze=False
        )
        for axis, name in zip(axes[:, 0], figures, strict=True):
            data = [
                [
                    r["metrics"][name]
                    for r in records
                    if r["controller"] == c
                    and r["status"] == "ok"
                    and is_number(r["metrics"].get(name))
                ]
                or [math.nan]
                for c in controllers
            ]
            axis.boxplot(data)
            axis.set_xticks(range(1, len(controllers) + 1), controllers)
            axis.set_ylabel(name, fontsize=METRIC_PT)
            axis.grid(True, alpha=0.4)
        figure.suptitle(f"{study.name}: metrics of the balancing cases")
        paths.append(_save(figure, out / "distributions.png"))
    return paths
