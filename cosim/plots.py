"""PNG plots in the layout of the thesis's figures (4.11-4.16, 4.21-4.27).

``angles.png``: psi and vartheta [deg] over time; ``cart.png``: x and y [m] against the
reference; ``voltages.png``: the control signals V_x, V_y [V]; ``xy.png``: the cart's path
on the xy-plane against the reference path.  One run or several (a comparison) overlaid.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

DEG = 180.0 / np.pi
#: Line styles in the order of the thesis's legends (solid, dashed, dash-dot, dotted, ...).
STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 1)), (0, (8, 2)), (0, (3, 3)))
Run = tuple[str, dict[str, np.ndarray]]


def _figure(rows: int):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(rows, 1, figsize=(8.0, 3.0 * rows), sharex=True, squeeze=False)
    return plt, figure, axes[:, 0]


def _finish(plt, figure, axes, path: Path, title: str, legend: bool) -> None:
    for axis in axes:
        axis.grid(True, alpha=0.4)
    if legend:
        axes[0].legend(loc="best", fontsize=8)
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def plot_runs(runs: Sequence[Run], folder: Path | str, title: str = "") -> list[Path]:
    """Draw the four views of one or more runs into ``folder``.

    Parameters
    ----------
    runs : sequence of (label, columns)
        ``columns`` as recorded by the master (``time``, ``plant.psi``, ...).
    folder : path
    title : str
        Figure title prefix (the scenario name).

    Returns
    -------
    list of Path
        The PNG files written.
    """
    folder = Path(folder)
    single = len(runs) == 1
    written = []

    plt, figure, axes = _figure(2)
    for (label, c), style in zip(runs, STYLES * 4, strict=False):
        for axis, angle, symbol in zip(axes, ("psi", "vartheta"), ("ψ", "ϑ"), strict=True):
            axis.plot(c["time"], c[f"plant.{angle}"] * DEG, linestyle=style, label=label)
            if single and f"camera.{angle}" in c:
                axis.plot(
                    c["time"],
                    c[f"camera.{angle}"] * DEG,
                    linestyle=":",
                    linewidth=0.8,
                    label="measured (camera)",
                )
            axis.set_ylabel(f"{symbol} [deg]")
    axes[-1].set_xlabel("time [s]")
    _finish(plt, figure, axes, folder / "angles.png", f"{title}: inclination angles", True)
    written.append(folder / "angles.png")

    plt, figure, axes = _figure(2)
    for (label, c), style in zip(runs, STYLES * 4, strict=False):
        for axis, axis_name in zip(axes, ("x", "y"), strict=True):
            axis.plot(c["time"], c[f"plant.{axis_name}"], linestyle=style, label=label)
    for axis, axis_name in zip(axes, ("x", "y"), strict=True):
        c = runs[0][1]
        axis.plot(
            c["time"],
            c[f"reference.r_{axis_name}"],
            color="k",
            linewidth=0.8,
            label="reference path",
        )
        axis.set_ylabel(f"{axis_name} [m]")
    axes[-1].set_xlabel("time [s]")
    _finish(plt, figure, axes, folder / "cart.png", f"{title}: cart position", True)
    written.append(folder / "cart.png")

    plt, figure, axes = _figure(2)
    for (label, c), style in zip(runs, STYLES * 4, strict=False):
        for axis, axis_name in zip(axes, ("x", "y"), strict=True):
            axis.plot(c["time"], c[f"controller.V_{axis_name}"], linestyle=style, label=label)
            axis.set_ylabel(f"V_{axis_name} [V]")
    axes[-1].set_xlabel("time [s]")
    _finish(plt, figure, axes, folder / "voltages.png", f"{title}: control signals", True)
    written.append(folder / "voltages.png")

    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(6.0, 6.0))
    for (label, c), style in zip(runs, STYLES * 4, strict=False):
        axis.plot(c["plant.x"], c["plant.y"], linestyle=style, linewidth=0.9, label=label)
    c = runs[0][1]
    axis.plot(
        c["reference.r_x"], c["reference.r_y"], color="k", linewidth=0.8, label="reference path"
    )
    axis.set_xlabel("x [m]")
    axis.set_ylabel("y [m]")
    axis.set_aspect("equal", adjustable="datalim")
    _finish(plt, figure, [axis], folder / "xy.png", f"{title}: cart position on the xy-plane", True)
    written.append(folder / "xy.png")
    return written
