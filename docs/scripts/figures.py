"""Figures of docs/delay-compensation.md (docs/figures/delay-*.png).

Reads ``delay_margin.json`` and ``tracking.json`` (and the tracking trajectories) written
by the two other scripts of this folder and runs the few regulation runs it plots.  Run
from the source root after them (not imported by the package)::

    COSIM_FMU_DIR=/tmp/fmus python docs/scripts/figures.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

from delay_margin import regulation_document  # noqa: E402
from tracking import TRAJECTORIES  # noqa: E402

from pendulum3d.controllers.registry import CONTROLLERS  # noqa: E402
from pendulum3d.cosim.plots import DEG, STYLES  # noqa: E402

FIGURES = ROOT / "docs" / "figures"
REGULATORS = [cid for cid, info in CONTROLLERS.items() if info.problem == "regulation"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, figure, name: str, title: str) -> None:
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(FIGURES / name, dpi=110)
    plt.close(figure)


def margins_figure(margins: list[dict]) -> None:
    """Largest balanced camera delay per controller, without and with prediction."""
    plt = _pyplot()
    by_case = {(m["controller"], m["predict"]): m["largest_balanced_delay_s"] for m in margins}
    controllers = [c for c in CONTROLLERS if (c, False) in by_case]
    positions = np.arange(len(controllers))
    figure, axis = plt.subplots(figsize=(8.0, 4.0))
    for offset, predict, label in ((-0.2, False, "without prediction"), (0.2, True, "with")):
        values = [1e3 * by_case[(c, predict)] for c in controllers]
        axis.bar(positions + offset, values, 0.4, label=label, hatch="" if predict else "//",
                 color="white" if not predict else "0.6", edgecolor="black")  # fmt: skip
    twice = [2e3 * by_case[(c, False)] for c in controllers]
    axis.scatter(positions + 0.2, twice, marker="_", s=400, color="black", label="2 x without")
    axis.set_xticks(positions, [CONTROLLERS[c].title + f"\n({c})" for c in controllers],
                    fontsize=6, rotation=30)  # fmt: skip
    axis.set_ylabel("largest balanced camera delay [ms]")
    axis.set_ylim(0.0, 1.25e3 * max(by_case.values()))  # room for the legend above the bars
    axis.grid(True, axis="y", alpha=0.4)
    axis.legend(fontsize=8, loc="upper center", ncol=3)
    _save(plt, figure, "delay-margin.png", "regulation.yaml, 10 s, camera period 8 ms")


def _regulation_columns(controller: str, delay: float, predict: bool) -> dict:
    from pendulum3d.cosim.run import run_scenario

    return run_scenario(regulation_document(controller, delay, predict), write=False).columns


def regulation_figure(name: str, runs: list[tuple[str, float, bool]], title: str) -> None:
    """psi and vartheta [deg] of regulation runs (controller, delay, predict), overlaid."""
    plt = _pyplot()
    figure, axes = plt.subplots(2, 1, figsize=(8.0, 6.0), sharex=True)
    for (controller, delay, predict), style in zip(runs, STYLES * 2, strict=False):
        columns = _regulation_columns(controller, delay, predict)
        label = f"{controller}, {1e3 * delay:.0f} ms, " + ("predicted" if predict else "plain")
        for axis, angle in zip(axes, ("psi", "vartheta"), strict=True):
            axis.plot(columns["time"], columns[f"plant.{angle}"] * DEG, linestyle=style,
                      label=label)  # fmt: skip
    axes[0].set_ylabel("psi [deg]")
    axes[1].set_ylabel("vartheta [deg]")
    axes[1].set_xlabel("time [s]")
    for axis in axes:
        axis.grid(True, alpha=0.4)
        axis.set_ylim(-4.0, 4.0)
    axes[0].legend(fontsize=7, loc="upper right")
    _save(plt, figure, name, title)


def tracking_figure() -> None:
    """robust_tracking's tracking error on circle_ramp over time, per measurement."""
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(8.0, 4.0))
    cases = [("image", False), ("image", True), ("true", False), ("true", True)]
    for (camera, predict), style in zip(cases, STYLES, strict=False):
        name = f"circle_ramp-robust_tracking-{'predict' if predict else 'plain'}-{camera}"
        data = np.load(TRAJECTORIES / f"{name}.npz")
        error = np.hypot(data["plant_x"] - data["reference_r_x"],
                         data["plant_y"] - data["reference_r_y"])  # fmt: skip
        label = f"{camera} angles, " + ("predicted" if predict else "plain")
        axis.plot(data["time"], 1e3 * error, linestyle=style, label=label, linewidth=0.8)
    axis.set_xlim(60.0, 120.0)
    axis.set_ylim(0.0, 2.0)
    axis.set_xlabel("time [s]")
    axis.set_ylabel("tracking error |r - (x, y)| [mm]")
    axis.grid(True, alpha=0.4)
    axis.legend(fontsize=8)
    _save(plt, figure, "delay-tracking-error.png", "robust_tracking on circle_ramp.yaml")


def main() -> None:
    FIGURES.mkdir(parents=True, exist_ok=True)
    margins = json.loads((HERE / "delay_margin.json").read_text())["margins"]
    margins_figure(margins)
    regulation_figure(
        "delay-regulation-8ms.png",
        [(c, 0.008, p) for c in ("pid", "state_feedback") for p in (False, True)],
        "regulation.yaml at the camera's 8 ms delay",
    )
    plain = {m["controller"]: m["largest_balanced_delay_s"] for m in margins if not m["predict"]}
    regulation_figure(
        "delay-regulation-twice.png",
        [(c, round(2 * plain[c], 6), p) for c in ("state_feedback", "mrac") for p in (False, True)],
        "regulation.yaml at twice the largest delay balanced without prediction",
    )
    tracking_figure()


if __name__ == "__main__":
    main()
