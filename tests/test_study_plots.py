"""What the plots of a study show: the cases' values and metrics per controller, their
labels, titles and legends, in the figures ``cosim sweep`` writes (each figure is caught
when it is saved, the PNG is still written)."""

from __future__ import annotations

import math
import random
import warnings
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.markers import MarkerStyle

from pendulum3d.cosim.study import report

from .test_study import load

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)


@pytest.fixture
def saved(monkeypatch) -> dict[str, Figure]:
    """The figures saved, by file name, in the order saved; each PNG is still written."""
    figures: dict[str, Figure] = {}
    savefig = Figure.savefig

    def record(figure, path, **options):
        figures[Path(path).name] = figure
        savefig(figure, path, **options)

    monkeypatch.setattr(Figure, "savefig", record)
    return figures


def plot(tmp_path: Path, study, records: list[dict], saved: dict[str, Figure]) -> dict[str, Figure]:
    """``write_report``'s figures of ``records`` (in a new folder of ``tmp_path``): written,
    each closed, without a warning."""
    out = tmp_path / f"report-{len(list(tmp_path.glob('report-*')))}"
    out.mkdir()
    saved.clear()
    open_before = plt.get_fignums()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report.write_report(out, study, records)
    assert [str(w.message) for w in caught] == []
    assert plt.get_fignums() == open_before
    assert sorted(path.name for path in out.glob("*.png")) == sorted(saved)
    assert all((out / name).stat().st_size > 0 for name in saved)
    return dict(saved)


def records_of(study, outcomes: dict[tuple, tuple[str, dict | None]]) -> list[dict]:
    """A record per case of ``outcomes`` (by controller and values), shuffled."""
    records = []
    for case in study.cases:
        key = (case.controller, *case.values.values())
        if key in outcomes:
            status, metrics = outcomes[key]
            records.append(
                {
                    "case_id": case.id,
                    "index": case.index,
                    "controller": case.controller,
                    "values": case.values,
                    "status": status,
                    "metrics": metrics,
                }
            )
    random.Random(7).shuffle(records)
    return records


def nan_as_none(values) -> list:
    return [None if math.isnan(v) else v for v in np.asarray(values, dtype=float)]


def drawn(line) -> tuple:
    """A line as seen: x, y (None where NaN), marker, line style, colour."""
    return (
        nan_as_none(line.get_xdata()),
        nan_as_none(line.get_ydata()),
        line.get_marker(),
        line.get_linestyle(),
        to_rgba(line.get_color()),
    )


def assert_faint_grid(axis) -> None:
    """A grid on both axes, drawn behind the data and lighter than it."""
    lines = axis.get_xgridlines() + axis.get_ygridlines()
    assert lines and all(line.get_visible() for line in lines)
    assert all(0.0 < line.get_alpha() < 1.0 for line in lines)


def panel_height(figure: Figure) -> float:
    return figure.get_size_inches()[1] / len(figure.axes)


def marker_path(marker: str) -> np.ndarray:
    style = MarkerStyle(marker)
    return style.get_path().transformed(style.get_transform()).vertices


# -- one varied key: balances and each metric against it ------------------------------------------
DELAYS = [0.0, 0.01, 0.02, 0.03]
#: per controller and delay: the status and metrics.json (None: the run gave none)
MARGINS = {
    ("pid", 0.0): ("ok", {"max_abs_psi_deg": 1.5, "rms_psi_window_deg": 0.25, "lost_steps": 0}),
    ("pid", 0.01): ("fell", {"max_abs_psi_deg": 30.0, "rms_psi_window_deg": None, "lost_steps": 2}),
    ("pid", 0.02): ("ok", {"max_abs_psi_deg": 2.5, "rms_psi_window_deg": 0.5, "lost_steps": 1}),
    ("pid", 0.03): ("timeout", None),
    ("mrac", 0.0): ("error", None),
    ("mrac", 0.01): ("ok", {"max_abs_psi_deg": 1.0, "rms_psi_window_deg": 0.125, "lost_steps": 0}),
    ("mrac", 0.02): ("ok", {"max_abs_psi_deg": 1.25, "rms_psi_window_deg": 0.375}),
    ("mrac", 0.03): ("fell", {"max_abs_psi_deg": 45.0, "lost_steps": 4}),
}  # fmt: skip


def test_each_metric_against_the_varied_key_per_controller(tmp_path, saved):
    """Top: balances (yes 1 / no 0) per controller; below, one panel per metric, its values
    joined by a line (a gap where a case has none) and marked per case, o where it
    balanced and x where not, in the controller's colour; cases by their value."""
    study = load(
        tmp_path,
        name="margins",
        controllers=["pid", "mrac"],
        vary={"camera.delay": DELAYS},
        metrics=["fell", "max_abs_psi_deg", "rms_psi_window_deg", "lost_steps"],
    )
    figures = plot(tmp_path, study, records_of(study, MARGINS), saved)
    assert list(figures) == ["metrics_vs_camera.delay.png"]
    figure = figures["metrics_vs_camera.delay.png"]
    assert figure.get_suptitle() == "margins: metrics against camera.delay (x: did not balance)"
    top, *panels = figure.axes
    assert len(panels) == 3
    assert [axis.get_ylabel() for axis in figure.axes] == [
        "balances", "max_abs_psi_deg", "rms_psi_window_deg", "lost_steps",
    ]  # fmt: skip
    assert [axis.get_xlabel() for axis in figure.axes] == ["", "", "", "camera.delay"]
    assert all(axis.get_shared_x_axes().joined(top, axis) for axis in panels)
    assert list(top.get_yticks()) == [0, 1]
    assert [label.get_text() for label in top.get_yticklabels()] == ["no", "yes"]
    assert [text.get_text() for text in top.get_legend().get_texts()] == ["pid", "mrac"]
    assert all(axis.get_legend() is None for axis in panels)
    for axis in figure.axes:
        assert_faint_grid(axis)

    colour = {line.get_label(): to_rgba(line.get_color()) for line in top.get_lines()}
    assert colour["pid"] != colour["mrac"]
    balances = {"pid": [1.0, 0.0, 1.0, 0.0], "mrac": [0.0, 1.0, 1.0, 0.0]}
    assert [drawn(line) for line in top.get_lines()] == [
        (DELAYS, balances[c], "o", "-", colour[c]) for c in ("pid", "mrac")
    ]
    nan = None
    values = {
        "max_abs_psi_deg": {"pid": [1.5, 30.0, 2.5, nan], "mrac": [nan, 1.0, 1.25, 45.0]},
        "rms_psi_window_deg": {"pid": [0.25, nan, 0.5, nan], "mrac": [nan, 0.125, 0.375, nan]},
        "lost_steps": {"pid": [0.0, 2.0, 1.0, nan], "mrac": [nan, 0.0, nan, 4.0]},
    }
    markers = {"pid": "oxox", "mrac": "xoox"}
    for axis, name in zip(panels, values, strict=True):
        expected = []
        for c in ("pid", "mrac"):
            y = values[name][c]
            expected.append((DELAYS, y, "None", "-", colour[c]))
            expected += [
                ([x], [v], m, "None", colour[c])
                for x, v, m in zip(DELAYS, y, markers[c], strict=True)
            ]
        assert [drawn(line) for line in axis.get_lines()] == expected, name


def test_a_study_of_bookkeeping_metrics_only_plots_whether_it_balances(tmp_path, saved):
    """No metric to show: the one panel of balances, with the key below it; a panel is
    as tall as in a figure of several."""
    outcomes = {("pid", 0.0): ("ok", {}), ("pid", 0.01): ("fell", {})}
    delays = {"camera.delay": [0.0, 0.01]}
    study = load(tmp_path, controllers=["pid"], vary=delays, metrics=["fell"])
    study_2 = load(tmp_path, controllers=["pid"], vary=delays)
    (one,) = plot(tmp_path, study, records_of(study, outcomes), saved).values()
    (axis,) = one.axes
    assert (axis.get_ylabel(), axis.get_xlabel()) == ("balances", "camera.delay")
    assert [drawn(line)[:2] for line in axis.get_lines()] == [([0.0, 0.01], [1.0, 0.0])]
    (four,) = plot(tmp_path, study_2, records_of(study_2, outcomes), saved).values()
    assert len(four.axes) == 4
    assert one.get_size_inches()[0] == four.get_size_inches()[0]
    assert panel_height(one) == pytest.approx(panel_height(four))


# -- two keys: where each controller balances ----------------------------------------------------
#: per controller and (camera.delay, plant.l): the status
GRID = {
    "pid": {(0.0, 0.4): "ok", (0.0, 0.5): "fell", (0.01, 0.4): "timeout", (0.01, 0.5): "error"},
    "mrac": {(0.0, 0.4): "ok", (0.0, 0.5): "ok", (0.01, 0.4): "fell", (0.01, 0.5): "ok"},
    "state_feedback": {(0.0, 0.4): "fell", (0.0, 0.5): "fell", (0.01, 0.4): "fell",
                       (0.01, 0.5): "fell"},
}  # fmt: skip


def test_the_balance_map_marks_each_case_by_its_status(tmp_path, saved):
    """A panel per controller, two a row, on the same axes: each case at its two values,
    in its status's colour (o balanced, x not), the statuses in the legend, the count of
    balancing cases in the title; a spare panel is hidden."""
    study = load(
        tmp_path,
        name="grid",
        controllers=list(GRID),
        vary={"camera.delay": [0.0, 0.01], "plant.l": [0.4, 0.5]},
    )
    outcomes = {
        (c, *point): (status, {"max_abs_psi_deg": 1.0})
        for c, statuses in GRID.items()
        for point, status in statuses.items()
    }
    figures = plot(tmp_path, study, records_of(study, outcomes), saved)
    assert list(figures) == ["balance_map.png"]
    figure = figures["balance_map.png"]
    assert figure.get_suptitle() == "grid: where each controller balances"
    axes = figure.axes
    assert [axis.get_subplotspec().get_geometry() for axis in axes] == [
        (2, 2, i, i) for i in range(4)
    ]
    assert [axis.get_visible() for axis in axes[:3]] == [True, True, True]
    assert not axes[3].get_visible()
    assert all(axes[0].get_shared_x_axes().joined(axes[0], axis) for axis in axes[:3])
    assert all(axes[0].get_shared_y_axes().joined(axes[0], axis) for axis in axes[:3])
    titles = ["pid: balances in 1/4", "mrac: balances in 3/4", "state_feedback: balances in 0/4"]
    assert [axis.get_title() for axis in axes[:3]] == titles
    for axis, (controller, statuses) in zip(axes, GRID.items(), strict=False):
        assert (axis.get_xlabel(), axis.get_ylabel()) == ("camera.delay", "plant.l")
        assert_faint_grid(axis)
        shown = [s for s in report.STATUSES if s in statuses.values()]
        assert [text.get_text() for text in axis.get_legend().get_texts()] == shown
        for collection, status in zip(axis.collections, shown, strict=True):
            points = [list(p) for p, s in statuses.items() if s == status]
            assert collection.get_label() == status
            assert collection.get_offsets().tolist() == points, (controller, status)
            assert [tuple(c) for c in collection.get_facecolor()] == [
                to_rgba(report.COLOURS[status])
            ]
            marker = "o" if status == "ok" else "x"
            np.testing.assert_array_equal(collection.get_paths()[0].vertices, marker_path(marker))
    assert len({report.COLOURS[s] for s in report.STATUSES}) == 4  # a colour says the status

    single = load(tmp_path, controllers=["mrac"], vary={"camera.delay": [0.0], "plant.l": [0.4]})
    (alone,) = plot(tmp_path, single, records_of(single, outcomes), saved).values()
    (axis,) = alone.axes
    assert axis.get_title() == "mrac: balances in 1/1"
    assert axis.get_subplotspec().get_geometry() == (1, 1, 0, 0)
    assert list(figure.get_size_inches() / alone.get_size_inches()) == [2.0, 2.0]  # same panels


# -- random samples: the success rate and the distributions --------------------------------------
def test_the_success_rate_and_the_distributions_of_the_balancing_cases(tmp_path, saved):
    """A bar per controller of its share of balancing cases among those run (0 % for one
    not run yet), labelled above the bar, on a fixed 0-100 % scale; a box plot per metric
    of each controller's balancing cases that have the metric (none: an empty box)."""
    study = load(
        tmp_path,
        name="spread",
        controllers=["pid", "mrac", "state_feedback"],
        sample={"n": 4, "seed": 3, "plant.l": {"uniform": [0.4, 0.6]}},
        metrics=["fell", "max_abs_psi_deg", "rms_psi_window_deg"],
    )
    lengths = [case.values["plant.l"] for case in study.cases if case.controller == "pid"]
    outcomes = {
        ("pid", lengths[0]): ("ok", {"max_abs_psi_deg": 2.0, "rms_psi_window_deg": 0.25}),
        ("pid", lengths[1]): ("fell", {"max_abs_psi_deg": 40.0, "rms_psi_window_deg": 9.0}),
        ("pid", lengths[2]): ("ok", {"max_abs_psi_deg": 3.5, "rms_psi_window_deg": None}),
        ("mrac", lengths[0]): ("ok", {"max_abs_psi_deg": 1.25, "rms_psi_window_deg": 0.5}),
    }  # pid: 3 of 4 run, mrac: 1, state_feedback: none yet
    figures = plot(tmp_path, study, records_of(study, outcomes), saved)
    assert list(figures) == ["success_rate.png", "distributions.png"]
    (bars,) = figures["success_rate.png"].axes
    assert bars.get_title() == "spread: success rate over 4 random cases"
    assert bars.get_ylabel() == "balanced [%]"
    rates = [200.0 / 3.0, 100.0, 0.0]
    assert [bar.get_height() for bar in bars.patches] == pytest.approx(rates)
    assert all(bar.get_facecolor() == to_rgba(report.COLOURS["ok"]) for bar in bars.patches)
    assert [label.get_text() for label in bars.get_xticklabels()] == list(GRID)
    assert [text.get_text() for text in bars.texts] == ["67 %", "100 %", "0 %"]
    for text, bar, rate in zip(bars.texts, bars.patches, rates, strict=True):
        x, y = text.get_position()
        assert x == pytest.approx(bar.get_x() + bar.get_width() / 2) and text.get_ha() == "center"
        assert 0.0 < y - rate < 5.0  # just above the bar

    distributions = figures["distributions.png"]
    assert distributions.get_suptitle() == "spread: metrics of the balancing cases"
    data = {
        "max_abs_psi_deg": [[2.0, 3.5], [1.25], [math.nan]],
        "rms_psi_window_deg": [[0.25], [0.5], [math.nan]],
    }
    for axis, (name, boxes) in zip(distributions.axes, data.items(), strict=True):
        assert axis.get_ylabel() == name
        assert list(axis.get_xticks()) == [1, 2, 3]
        assert [label.get_text() for label in axis.get_xticklabels()] == list(GRID)
        assert_faint_grid(axis)
        reference = Figure().subplots()
        reference.boxplot(boxes)
        assert len(axis.get_lines()) == len(reference.get_lines())
        for line, expected in zip(axis.get_lines(), reference.get_lines(), strict=True):
            assert drawn(line)[:2] == drawn(expected)[:2], name
    assert len(distributions.axes) == 2


def test_the_success_rate_keeps_its_scale_and_widens_with_the_controllers(tmp_path, saved):
    """The scale stays 0-100 % (and room for the labels) when no controller reaches 100 %;
    a bar per controller widens the figure; a panel of distributions is as tall as in a
    figure of several."""
    controllers = ["pid", "mrac", "state_feedback", "feedback_linearization", "mpc"]
    narrow = load(
        tmp_path,
        controllers=controllers[:3],
        sample={"n": 2, "seed": 3, "plant.l": {"uniform": [0.4, 0.6]}},
        metrics=["max_abs_psi_deg", "rms_psi_window_deg"],
    )
    wide = load(
        tmp_path,
        controllers=controllers,
        sample={"n": 2, "seed": 3, "plant.l": {"uniform": [0.4, 0.6]}},
        metrics=["max_abs_psi_deg"],
    )
    lengths = list(dict.fromkeys(case.values["plant.l"] for case in wide.cases))
    metrics = {"max_abs_psi_deg": 2.0, "rms_psi_window_deg": 0.25}
    outcomes = {("pid", lengths[0]): ("ok", metrics), ("pid", lengths[1]): ("fell", metrics)}
    three = plot(tmp_path, narrow, records_of(narrow, outcomes), saved)
    five = plot(tmp_path, wide, records_of(wide, outcomes), saved)
    (bars,) = five["success_rate.png"].axes
    assert [bar.get_height() for bar in bars.patches] == [50.0, 0.0, 0.0, 0.0, 0.0]
    assert bars.get_ylim()[0] == 0.0 and bars.get_ylim()[1] > 101.0
    width = [figures["success_rate.png"].get_size_inches()[0] for figures in (three, five)]
    assert width[1] > width[0]
    assert [len(figures["distributions.png"].axes) for figures in (three, five)] == [2, 1]
    assert panel_height(three["distributions.png"]) == pytest.approx(
        panel_height(five["distributions.png"])
    )


# -- the sizes of a report page --------------------------------------------------------------------
def png_size(path: Path) -> tuple[int, int]:
    """Width and height [px] of a PNG, from its IHDR chunk."""
    header = path.read_bytes()[16:24]
    return int.from_bytes(header[:4], "big"), int.from_bytes(header[4:], "big")


def test_the_figures_are_drawn_at_the_sizes_of_a_report_page(tmp_path, saved):
    """Each figure at the module's sizes, not matplotlib's defaults (which are larger fonts
    and markers, 100 dpi): the PNG at DPI of its size in inches, the panels, fonts and
    markers as report.py names them."""
    one_key = load(tmp_path, controllers=["pid", "mrac"], vary={"camera.delay": DELAYS},
                   metrics=["max_abs_psi_deg"])  # fmt: skip
    figure = plot(tmp_path, one_key, records_of(one_key, MARGINS), saved)[
        "metrics_vs_camera.delay.png"
    ]
    (png,) = tmp_path.glob("report-*/metrics_vs_camera.delay.png")
    width, height = figure.get_size_inches()
    assert (width, height) == (report.WIDTH, 2 * report.PANEL_HEIGHT)
    assert png_size(png) == (round(width * report.DPI), round(height * report.DPI))
    top, panel = figure.axes
    assert {t.get_fontsize() for t in top.get_legend().get_texts()} == {report.LEGEND_PT}
    assert panel.yaxis.label.get_fontsize() == report.METRIC_PT
    assert {line.get_markersize() for line in top.get_lines()} == {report.LINE_MARKER}
    case_markers = [line for line in panel.get_lines() if line.get_linestyle() == "None"]
    assert {line.get_markersize() for line in case_markers} == {report.CASE_MARKER}

    grid = load(tmp_path, controllers=list(GRID), vary={"camera.delay": [0.0, 0.01],
                "plant.l": [0.4, 0.5]})  # fmt: skip
    outcomes = {(c, *p): (s, {}) for c, statuses in GRID.items() for p, s in statuses.items()}
    figure = plot(tmp_path, grid, records_of(grid, outcomes), saved)["balance_map.png"]
    assert tuple(figure.get_size_inches()) == (2 * report.MAP_PANEL[0], 2 * report.MAP_PANEL[1])
    for axis in figure.axes[:3]:
        assert axis.title.get_fontsize() == report.MAP_TITLE_PT
        assert {t.get_fontsize() for t in axis.get_legend().get_texts()} == {report.MAP_LEGEND_PT}
        assert {float(s) for c in axis.collections for s in c.get_sizes()} == {
            report.MAP_MARKER_AREA
        }

    sampled = load(tmp_path, controllers=["pid"], metrics=["max_abs_psi_deg"],
                   sample={"n": 2, "seed": 3, "plant.l": {"uniform": [0.4, 0.6]}})  # fmt: skip
    outcomes = {(case.controller, *case.values.values()): ("ok", {"max_abs_psi_deg": 1.0})
                for case in sampled.cases}  # fmt: skip
    figures = plot(tmp_path, sampled, records_of(sampled, outcomes), saved)
    (bars,) = figures["success_rate.png"].axes
    assert {text.get_fontsize() for text in bars.texts} == {report.BAR_LABEL_PT}
    (box,) = figures["distributions.png"].axes
    assert box.yaxis.label.get_fontsize() == report.METRIC_PT
