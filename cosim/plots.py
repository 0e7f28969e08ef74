"""PNG plots in the layout of the thesis's figures (4.11-4.16, 4.21-4.27).

``angles.png``: psi and vartheta [deg] over time; ``cart.png``: x and y [m] against the
reference; ``voltages.png``: the control signals V_x, V_y [V]; ``xy.png``: the cart's path
on the xy-plane against the reference path; for the double pendulum ``upper_angles.png``,
psi_2 and vartheta_2.  One run or several (a comparison) overlaid.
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


def _time_series(
    runs: Sequence[Run],
    path: Path,
    title: str,
    signals: tuple[str, str],
    labels: tuple[str, str],
    scale: float = 1.0,
    measured: tuple[str, str] | None = None,
    reference: tuple[str, str] | None = None,
) -> Path:
    """Two stacked time plots (x and y axis of the thesis's figure pairs), one line a run.

    ``measured`` overlays a second column of a single run (the camera's angles);
    ``reference`` draws the reference path of the first run in black.
    """
    plt, figure, axes = _figure(2)
    for (label, c), style in zip(runs, STYLES * 4, strict=False):
        for axis, signal in zip(axes, signals, strict=True):
            axis.plot(c["time"], c[signal] * scale, linestyle=style, label=label)
    if measured is not None and len(runs) == 1:
        c = runs[0][1]
        for axis, signal in zip(axes, measured, strict=True):
            if signal in c:
                axis.plot(c["time"], c[signal] * scale, linestyle=":", linewidth=0.8,
                          label="measured (camera)")  # fmt: skip
    if reference is not None:
        c = runs[0][1]
        for axis, signal in zip(axes, reference, strict=True):
            axis.plot(c["time"], c[signal] * scale, color="k", linewidth=0.8,
                      label="reference path")  # fmt: skip
    for axis, label in zip(axes, labels, strict=True):
        axis.set_ylabel(label)
    axes[-1].set_xlabel("time [s]")
    _finish(plt, figure, axes, path, title, True)
    return path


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
    written = [
        _time_series(
            runs, folder / "angles.png", f"{title}: inclination angles",
            ("plant.psi", "plant.vartheta"), ("ψ [deg]", "ϑ [deg]"), DEG,
            measured=("camera.psi", "camera.vartheta"),
        ),
        _time_series(
            runs, folder / "cart.png", f"{title}: cart position", ("plant.x", "plant.y"),
            ("x [m]", "y [m]"), reference=("reference.r_x", "reference.r_y"),
        ),
        _time_series(
            runs, folder / "voltages.png", f"{title}: control signals",
            ("controller.V_x", "controller.V_y"), ("V_x [V]", "V_y [V]"),
        ),
    ]  # fmt: skip
    if "plant.psi_2" in runs[0][1]:  # the double pendulum's upper link
        written.append(
            _time_series(
                runs,
                folder / "upper_angles.png",
                f"{title}: upper link's angles",
                ("plant.psi_2", "plant.vartheta_2"),
                ("ψ₂ [deg]", "ϑ₂ [deg]"),
                DEG,
                measured=("camera.psi_2", "camera.vartheta_2"),
            )  # fmt: skip
        )

    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(6.0, 6.0))
    for (label, c), style in zip(runs, STYLES * 4, strict=False):
        axis.plot(c["plant.x"], c["plant.y"], linestyle=style, linewidth=0.9, label=label)
    c = runs[0][1]
    axis.plot(c["reference.r_x"], c["reference.r_y"], color="k", linewidth=0.8,
              label="reference path")  # fmt: skip
    axis.set_xlabel("x [m]")
    axis.set_ylabel("y [m]")
    axis.set_aspect("equal", adjustable="datalim")
    _finish(plt, figure, [axis], folder / "xy.png", f"{title}: cart position on the xy-plane",
            True)  # fmt: skip
    written.append(folder / "xy.png")
    return written
