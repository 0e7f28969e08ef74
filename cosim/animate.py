"""Animations of runs: the rig in 3D, the camera's own frame, the traces with a cursor.

One picture per frame (:class:`Scene`): a 3D view of the inclined table (3.17) with the
cart, the rod and the ball at its recorded position (3.20; the double pendulum's two rods
and balls), the reference path and the cart's trace so far; beside it the frame the
camera took last, rendered again by the camera model from the recorded ball position
with the scenario's seed
(:meth:`pendulum3d.camera.model.CameraModel.sample_frame`), with the true and the detected
centre marked; below, the angles and the voltages with a cursor at the frame's time; the
time, the scenario and the controller as text.  Several runs of one scenario (a
comparison) stand side by side on the same clock, without camera panels.

The static parts of the figure are drawn once; each frame restores them and draws only
what moves (blitting on matplotlib's Agg canvas).  Frames go to the file one at a time:
MP4 (H.264) through the ffmpeg of imageio-ffmpeg (the ``animate`` extra), else GIF through
Pillow, written frame by frame (:class:`GifWriter`), so memory does not grow with the
number of frames.  The recorded rows are read a block at a time
(:func:`pendulum3d.cosim.results.mat_blocks`): the values at the frames' instants and an
evenly decimated copy for the traces (:class:`pendulum3d.cosim.results.Decimated`) are
all that is kept.

Frame ``n`` shows the instant ``t_from + n speed / fps``; a run that ended early (a fall)
gets one more frame at its last recorded instant, so the animation ends with the fall.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pendulum3d.camera.geometry import rotation_table

__all__ = [
    "AnimationError",
    "Recording",
    "Scene",
    "animate",
    "animate_comparison",
    "default_output",
    "frame_times",
    "read_recording",
    "recording_of_blocks",
    "recording_of_columns",
    "write_animation",
]

FORMATS = (".mp4", ".gif")
#: Columns an animation reads (the camera's are optional).
COLUMNS = (
    "time", "plant.x", "plant.y", "plant.ball_X", "plant.ball_Y", "plant.ball_Z", "plant.psi",
    "plant.vartheta", "controller.V_x", "controller.V_y", "reference.r_x", "reference.r_y",
)  # fmt: skip
BALL_INPUTS = ("plant.ball_X", "plant.ball_Y", "plant.ball_Z")
#: The double pendulum's upper ball, drawn on a second rod from the lower ball.
UPPER_BALL = ("plant.ball_2_X", "plant.ball_2_Y", "plant.ball_2_Z")
#: Rows kept for the traces and the cart's path (evenly spaced over the shown interval).
TRACE_ROWS = 4000
#: Picture size [px] and resolution: 1280 x 720 (H.264 needs even sides).
SIZE_PX = (1280, 720)
DPI = 100
TOLERANCE = 1e-9  # [s] on instants
#: Colours: the ball (also read back by the tests), cart, rod, marks in the camera panel.
BALL_COLOUR = "#d62728"
CART_COLOUR = "#1f4e9a"
ROD_COLOUR = "#404040"
TRUE_COLOUR = "#2ca02c"
DETECTED_COLOUR = "#ff7f0e"
#: Half side of the drawn cart [m] (drawing only: the thesis gives no cart size).
CART_HALF_SIDE = 0.02
DEG = 180.0 / math.pi


class AnimationError(ValueError):
    """Bad input for an animation (one line for the user)."""


def frame_times(t_first: float, t_last: float, fps: float, speed: float) -> np.ndarray:
    """Instants shown by the frames: every ``speed / fps`` from ``t_first``, and
    ``t_last`` last if that step does not reach it.

    Returns
    -------
    numpy.ndarray, shape (n,)
        [s], increasing.
    """
    dt = speed / fps
    count = math.floor((t_last - t_first) / dt + TOLERANCE) + 1
    times = t_first + dt * np.arange(count)
    if times[-1] < t_last - TOLERANCE:
        times = np.append(times, t_last)
    return times


@dataclass
class Recording:
    """What an animation needs of one run, sampled at its frames' instants.

    Attributes
    ----------
    scenario, controller : str
        Names shown on the picture.
    times : numpy.ndarray, shape (n,)
        The frames' instants [s].
    at_frames : dict
        Column name -> values at ``times``, shape (n,) (SI units).
    trace : dict
        Column name -> evenly decimated rows of the shown interval (at most
        :data:`TRACE_ROWS`).
    rotation : numpy.ndarray, shape (3, 3)
        Table frame 1 to frame 0, (3.17).
    l : float
        Pendulum length [m].
    camera : CameraModel or None
        The run's camera model (image mode, our Camera FMU), None otherwise.
    samples : numpy.ndarray of int, shape (n,)
        The camera's last sample index at or before each frame's instant.
    at_samples : dict
        Ball position (``plant.ball_X``, ...) at the samples' instants ``k * period``, shape
        (n,) [m]: the camera's inputs (linear between recorded rows if not recorded).
    fall_time : float or None
        When the pendulum fell [s].
    camera_note : str
        Why there is no camera panel (empty if there is one).
    upper : bool
        A double pendulum: ``at_frames`` and ``trace`` also hold :data:`UPPER_BALL`.
    """

    scenario: str
    controller: str
    times: np.ndarray
    at_frames: dict
    trace: dict
    rotation: np.ndarray
    l: float
    camera: object
    samples: np.ndarray
    at_samples: dict
    fall_time: float | None
    camera_note: str = ""
    upper: bool = False

    def pivot(self, x, y) -> np.ndarray:
        """Pivot (cart) positions in frame 0, ``01R (x, y, 0)`` (3.17), shape (3, ...) [m]."""
        return self.rotation[:, 0:1] * np.atleast_1d(x) + self.rotation[:, 1:2] * np.atleast_1d(y)


def _sampled(blocks: Iterable[dict], names: list[str], instants: list[np.ndarray]):
    """Values of ``names`` at each array of sorted ``instants`` (linear between recorded
    rows, the recorded value at a recorded instant, the last row's after it), and an
    evenly decimated copy of the rows between the first and last instant, block by block.
    """
    from pendulum3d.cosim.results import Decimated

    out = [{name: np.full(len(times), np.nan) for name in names} for times in instants]
    first, last = min(t[0] for t in instants), max(t[-1] for t in instants)
    trace = Decimated(TRACE_ROWS)
    trace.open(names)
    previous = None
    for block in blocks:
        if not len(block["time"]):
            continue
        if previous is not None:
            block = {name: np.concatenate(([previous[name]], block[name])) for name in names}
        time = block["time"]
        for times, values in zip(instants, out, strict=True):
            lo = np.searchsorted(times, time[0] - TOLERANCE, "left")
            hi = np.searchsorted(times, time[-1] + TOLERANCE, "right")
            if hi > lo:
                at = np.clip(times[lo:hi], time[0], time[-1])
                for name in names:
                    values[name][lo:hi] = np.interp(at, time, block[name])
        shown = (time >= first - TOLERANCE) & (time <= last + TOLERANCE)
        if previous is not None:
            shown[0] = False  # written with the block before
        if shown.any():
            trace.write(np.column_stack([block[name][shown] for name in names]))
        previous = {name: block[name][-1] for name in names}
    if previous is not None:  # after the last row (a run that ended early): held
        for times, values in zip(instants, out, strict=True):
            after = times > previous["time"] + TOLERANCE
            for name in names:
                values[name][after] = previous[name]
    return out, trace.columns()


def _columns_of(scenario) -> list[str]:
    """The columns drawn of a loaded scenario's run: :data:`COLUMNS`, and
    :data:`UPPER_BALL` for the double pendulum."""
    from pendulum3d.cosim.system import DOUBLE_PLANT

    plant = scenario.components.get("plant")
    double = plant is not None and plant.model_identifier == DOUBLE_PLANT
    return [*COLUMNS, *UPPER_BALL] if double else list(COLUMNS)


def _camera_of(scenario) -> tuple[object, str]:
    """The camera model of a loaded scenario (image mode, our FMU) or why there is none."""
    from pendulum3d.camera.config import build_camera, parameters_from_values

    component = scenario.components.get("camera")
    if component is None:
        return None, "no camera in this system"
    if component.fmu is not None:
        return None, f"camera from {component.fmu.name}: not rendered here"
    if component.model_identifier != "Camera":  # the double pendulum's sees two balls
        return None, f"camera {component.model_identifier}: not rendered here"
    parameters = parameters_from_values(component.start_values)
    if parameters.mode != "image":
        return None, f"camera in {parameters.mode} mode: no image"
    model, _ = build_camera(parameters)
    return model, ""


def recording_of_blocks(
    scenario,
    blocks: Iterable[dict],
    times: np.ndarray,
    fall_time: float | None = None,
    camera: bool = True,
) -> Recording:
    """A :class:`Recording` of a loaded scenario's recorded rows, read once, in blocks.

    Parameters
    ----------
    scenario : Scenario
        The scenario as run (its ``scenario.yaml``).
    blocks : iterable of dict
        Column name -> 1-D array of consecutive rows (:data:`COLUMNS` at least).
    times : numpy.ndarray, shape (n,)
        The frames' instants [s] (:func:`frame_times`).
    camera : bool
        Build the camera model for the camera panel.
    """
    model, note = _camera_of(scenario) if camera else (None, "")
    if model is not None:
        samples = np.floor((times + TOLERANCE) / model.period).astype(np.int64)
        sample_times = samples * model.period
    else:
        samples, sample_times = np.zeros(len(times), np.int64), times
    names = _columns_of(scenario)
    (at_frames, at_samples), trace = _sampled(blocks, names, [times, sample_times])
    plant = scenario.components["plant"].start_values
    return Recording(
        scenario=scenario.name,
        controller=scenario.controller_id,
        times=times,
        at_frames=at_frames,
        trace=trace,
        rotation=rotation_table(plant.get("alpha", 0.0), plant.get("beta", 0.0)),  # (3.17)
        l=plant.get("l", 0.5),
        camera=model,
        samples=samples,
        at_samples={name: at_samples[name] for name in BALL_INPUTS},
        fall_time=fall_time,
        camera_note=note,
        upper=UPPER_BALL[0] in names,
    )


def recording_of_columns(scenario, columns: dict, times: np.ndarray, **options) -> Recording:
    """:func:`recording_of_blocks` of whole columns held in memory (one block)."""
    return recording_of_blocks(scenario, [columns], times, **options)


def _load_results(folder: Path):
    """Scenario, metrics and the path of results.mat of a results folder (checked)."""
    import json

    from pendulum3d.cosim.scenario import ScenarioError, load_scenario

    folder = Path(folder)
    needed = [folder / name for name in ("results.mat", "scenario.yaml", "metrics.json")]
    if not folder.is_dir() or not all(path.is_file() for path in needed):
        raise AnimationError(
            f"{folder}: not a results folder of `cosim run` (needs results.mat, "
            "scenario.yaml and metrics.json)"
        )
    try:
        scenario = load_scenario(folder / "scenario.yaml")
    except ScenarioError as error:
        raise AnimationError(str(error)) from None
    if not scenario.default_loop and "plant" not in scenario.components:
        raise AnimationError(f"{folder}: a system without the pendulum loop; nothing to draw")
    metrics = json.loads((folder / "metrics.json").read_text())
    return scenario, metrics, folder / "results.mat"


def read_recording(
    folder: Path | str,
    fps: float = 25.0,
    speed: float = 1.0,
    t_from: float | None = None,
    t_to: float | None = None,
) -> Recording:
    """The :class:`Recording` of a results folder of ``cosim run``.

    Parameters
    ----------
    folder : path
        Holds results.mat, scenario.yaml and metrics.json.
    fps : float
        Frames per second of the animation [1/s].
    speed : float
        Simulated seconds per second of animation.
    t_from, t_to : float, optional
        The shown interval [s] (default: all that was recorded).

    Raises
    ------
    AnimationError
        Not a results folder, or an interval outside the recorded one.
    """
    import h5py

    from pendulum3d.cosim.results import mat_blocks

    _check_rates(fps, speed)
    scenario, metrics, mat = _load_results(Path(folder))
    with h5py.File(mat, "r") as file:
        time = file["time"]
        if time.shape[1] == 0:
            raise AnimationError(f"{mat}: no recorded rows")
        first, last = float(time[0, 0]), float(time[0, -1])
    t_from, t_to = check_interval(t_from, t_to, first, last, str(folder))
    times = frame_times(t_from, t_to, fps, speed)
    fall = metrics.get("fall_time_s") if metrics.get("fell") else None
    return recording_of_blocks(scenario, mat_blocks(mat, _columns_of(scenario)), times, fall)


def _check_rates(fps: float, speed: float) -> None:
    if not (math.isfinite(fps) and 1.0 <= fps <= 120.0):
        raise AnimationError(f"--fps: {fps!r} is not allowed: a number from 1 to 120")
    if not (math.isfinite(speed) and speed > 0.0):
        raise AnimationError(f"--speed: {speed!r} is not allowed: a number > 0")


def check_interval(
    t_from: float | None, t_to: float | None, first: float, last: float, where: str
) -> tuple[float, float]:
    """``(t_from, t_to)`` with the recorded span ``[first, last]`` as defaults, checked.

    Raises
    ------
    AnimationError
        ``--from`` not before ``--to`` or outside the recorded span.
    """
    start = first if t_from is None else float(t_from)
    end = last if t_to is None else float(t_to)
    if not (math.isfinite(start) and first - TOLERANCE <= start <= last + TOLERANCE):
        raise AnimationError(
            f"{where}: --from: {t_from!r} is not allowed: a time in the recorded "
            f"[{first:g}, {last:g}] s"
        )
    if not (math.isfinite(end) and start < end):
        raise AnimationError(
            f"{where}: --to: {t_to!r} is not allowed: a time after --from ({start:g} s)"
        )
    return max(start, first), min(end, last)


class Scene:
    """The picture of one or more recordings (same frame instants), redrawn per frame.

    Parameters
    ----------
    recordings : list of Recording
        One run, or the runs of a comparison (same ``times``); the camera panel only for
        a single run.
    labels : list of str, optional
        Names of the runs (default: their controllers).
    """

    def __init__(self, recordings: list[Recording], labels: list[str] | None = None):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.recordings = recordings
        self.labels = labels or [r.controller for r in recordings]
        first = recordings[0]
        self.times = first.times
        self.figure = Figure(figsize=(SIZE_PX[0] / DPI, SIZE_PX[1] / DPI), dpi=DPI)
        self.canvas = FigureCanvasAgg(self.figure)
        single = len(recordings) == 1
        grid = self.figure.add_gridspec(
            2, 2 * len(recordings) if not single else 2, height_ratios=(2.5, 1.0),
            left=0.06, right=0.98, bottom=0.08, top=0.93, hspace=0.3, wspace=0.25,
        )  # fmt: skip
        self.moving: list = []
        if single:
            self.rig_axes = [self.figure.add_subplot(grid[0, 0], projection="3d")]
            self.camera_axes = self.figure.add_subplot(grid[0, 1])
        else:
            self.rig_axes = [
                self.figure.add_subplot(grid[0, 2 * i : 2 * i + 2], projection="3d")
                for i in range(len(recordings))
            ]
            self.camera_axes = None
        half = grid.ncols // 2
        self.angle_axes = self.figure.add_subplot(grid[1, :half])
        self.voltage_axes = self.figure.add_subplot(grid[1, half:], sharex=self.angle_axes)
        self.rigs = [
            self._rig(axes, recording, label)
            for axes, recording, label in zip(self.rig_axes, recordings, self.labels, strict=True)
        ]
        self._traces()
        self.camera = self._camera_panel(first) if single else None
        title = (
            f"{first.scenario} · controller {first.controller}"
            if single
            else f"{first.scenario} · {', '.join(self.labels)}"
        )
        heading = self.figure.text(0.01, 0.965, title, fontsize=12, va="center")
        self.canvas.draw()  # the static parts; the moving artists are left out
        # the time right after the static title: text is the costliest artist of a frame
        end = heading.get_window_extent().x1 / SIZE_PX[0]
        self.text = self._moving(self.figure.text(end + 0.005, 0.965, "", fontsize=12,
                                                  va="center"))  # fmt: skip
        self.background = self.canvas.copy_from_bbox(self.figure.bbox)

    def _moving(self, artist):
        artist.set_animated(True)
        self.moving.append(artist)
        return artist

    def _rig(self, axes, recording: Recording, label: str) -> dict:
        """Table, reference path (static); cart, rod, ball, trace (moving) of one run."""
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        trace = recording.trace
        # the cart, the reference and the ball (a fall) stay inside the box
        balls = (BALL_INPUTS, UPPER_BALL) if recording.upper else (BALL_INPUTS,)
        shown = ("plant.x", "plant.y", "reference.r_x", "reference.r_y")
        shown += tuple(name for ball in balls for name in ball[:2])
        reach = max(0.08, *(float(np.nanmax(np.abs(trace[name]))) for name in shown))
        e = 1.25 * reach + CART_HALF_SIDE
        corners = recording.pivot(np.array([-e, e, e, -e, -e]), np.array([-e, -e, e, e, -e]))

        axes.add_collection3d(
            Poly3DCollection([corners.T[:4]], facecolor="#c8c8c8", edgecolor="#808080",
                             alpha=0.5)
        )  # fmt: skip
        reference = recording.pivot(trace["reference.r_x"], trace["reference.r_y"])
        axes.plot(*reference, color="k", linewidth=0.8, label="reference path")
        z_low = float(corners[2].min()) - 0.02
        z_high = max(recording.l, *(float(np.nanmax(trace[ball[2]])) for ball in balls)) + 0.05
        axes.set(xlim=(-e, e), ylim=(-e, e), zlim=(z_low, z_high))
        axes.set_box_aspect((2 * e, 2 * e, z_high - z_low), zoom=1.1)  # one scale on all axes
        axes.set_xlabel("X₀ [m]", fontsize=8)
        axes.set_ylabel("Y₀ [m]", fontsize=8)
        axes.set_zlabel("Z₀ [m]", fontsize=8)
        axes.tick_params(labelsize=7)
        axes.view_init(elev=22.0, azim=-60.0)
        if len(self.recordings) > 1:
            axes.set_title(label, fontsize=10)
        axes.computed_zorder = False
        (path,) = axes.plot([], [], [], color=CART_COLOUR, linewidth=1.0, alpha=0.7)
        (cart,) = axes.plot([], [], [], color=CART_COLOUR, linewidth=2.5)
        (rod,) = axes.plot([], [], [], color=ROD_COLOUR, linewidth=2.5)
        (ball,) = axes.plot([], [], [], "o", color=BALL_COLOUR, markersize=11)
        artists = {"path": path, "cart": cart, "rod": rod, "ball": ball}
        if recording.upper:  # the upper rod is the rod's second segment
            (artists["ball_2"],) = axes.plot([], [], [], "o", color=BALL_COLOUR, markersize=9)
        return {name: self._moving(artist) for name, artist in artists.items()}

    def _traces(self) -> None:
        from pendulum3d.cosim.plots import STYLES

        for recording, label, style in zip(self.recordings, self.labels, STYLES * 4,
                                           strict=False):  # fmt: skip
            t = recording.trace["time"]
            prefix = f"{label}: " if len(self.recordings) > 1 else ""
            self.angle_axes.plot(t, DEG * recording.trace["plant.psi"], linestyle=style,
                                 color="C0", linewidth=0.8, label=f"{prefix}ψ")  # fmt: skip
            self.angle_axes.plot(t, DEG * recording.trace["plant.vartheta"], linestyle=style,
                                 color="C1", linewidth=0.8, label=f"{prefix}ϑ")  # fmt: skip
            self.voltage_axes.plot(t, recording.trace["controller.V_x"], linestyle=style,
                                   color="C2", linewidth=0.8, label=f"{prefix}V_x")  # fmt: skip
            self.voltage_axes.plot(t, recording.trace["controller.V_y"], linestyle=style,
                                   color="C3", linewidth=0.8, label=f"{prefix}V_y")  # fmt: skip
        self.angle_axes.set_xlim(self.times[0], max(self.times[-1], self.times[0] + 1e-3))
        self.angle_axes.set_ylabel("angle [deg]", fontsize=9)
        self.voltage_axes.set_ylabel("voltage [V]", fontsize=9)
        self.cursors = []
        for axes in (self.angle_axes, self.voltage_axes):
            axes.set_xlabel("time [s]", fontsize=9)
            axes.grid(True, alpha=0.4)
            axes.tick_params(labelsize=8)
            axes.legend(loc="upper right", fontsize=7, ncol=2)
            self.cursors.append(self._moving(axes.axvline(self.times[0], color="k",
                                                          linewidth=1.0)))  # fmt: skip

    def _camera_panel(self, recording: Recording) -> dict | None:
        axes = self.camera_axes
        model = recording.camera
        if model is None:
            axes.set_axis_off()
            axes.text(0.5, 0.5, recording.camera_note, ha="center", va="center",
                      transform=axes.transAxes)  # fmt: skip
            return None
        geometry = model.geometry
        blank = np.zeros((geometry.height, geometry.width), np.uint8)
        # The frame itself is pasted into the canvas per frame (:meth:`render`), scaled by
        # OpenCV to the panel's pixels: matplotlib's image pipeline took most of a frame.
        axes.imshow(blank, cmap="gray", vmin=0, vmax=255)
        axes.set_xlabel("u [px]", fontsize=8)
        axes.set_ylabel("v [px]", fontsize=8)
        axes.tick_params(labelsize=7)
        (true,) = axes.plot([], [], "x", color=TRUE_COLOUR, markersize=9, mew=1.5,
                            label="true centre")  # fmt: skip
        (detected,) = axes.plot([], [], "+", color=DETECTED_COLOUR, markersize=11, mew=1.5,
                                label="detected centre")  # fmt: skip
        # above the image, which is pasted over the panel's box
        axes.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=7, ncol=2,
                    frameon=False, borderaxespad=0.1)  # fmt: skip
        axes.text(0.0, 1.02, "the camera's last frame", transform=axes.transAxes, fontsize=9)
        self.canvas.draw()  # places the panel
        return {
            "box": self.panel_box(),
            **{
                name: self._moving(artist)
                for name, artist in (("true", true), ("detected", detected))
            },
        }

    def panel_box(self) -> tuple[int, int, int, int]:
        """Pixels of the camera panel on the picture: ``(row0, row1, column0, column1)``
        (the image's ``[0, height) x [0, width)`` px drawn as slices of the picture)."""
        height = self.canvas.get_width_height()[1]
        box = self.camera_axes.get_window_extent()  # display pixels, origin bottom left
        return (
            height - round(box.y1), height - round(box.y0), round(box.x0), round(box.x1)
        )  # fmt: skip

    def update(self, i: int) -> None:
        """Set every moving artist to frame ``i``."""
        t = self.times[i]
        for recording, rig in zip(self.recordings, self.rigs, strict=True):
            values = recording.at_frames
            pivot = recording.pivot(values["plant.x"][i], values["plant.y"][i])[:, 0]
            ball = np.array([values[name][i] for name in BALL_INPUTS])
            shown = recording.trace["time"] <= t + TOLERANCE
            path = recording.pivot(recording.trace["plant.x"][shown],
                                   recording.trace["plant.y"][shown])  # fmt: skip
            rig["path"].set_data_3d(*np.column_stack((path, pivot)))
            s = CART_HALF_SIDE
            square = np.array([[-s, s, s, -s, -s], [-s, -s, s, s, -s]])
            rig["cart"].set_data_3d(*recording.pivot(square[0] + values["plant.x"][i],
                                                     square[1] + values["plant.y"][i]))  # fmt: skip
            rig["ball"].set_data_3d([ball[0]], [ball[1]], [ball[2]])
            if recording.upper:
                ball_2 = np.array([values[name][i] for name in UPPER_BALL])
                rig["ball_2"].set_data_3d([ball_2[0]], [ball_2[1]], [ball_2[2]])
                rig["rod"].set_data_3d(*np.column_stack((pivot, ball, ball_2)))
            else:
                rig["rod"].set_data_3d(*np.column_stack((pivot, ball)))
        for cursor in self.cursors:
            cursor.set_xdata([t, t])
        first = self.recordings[0]
        text = f"· t = {t:.2f} s"
        for recording, label in zip(self.recordings, self.labels, strict=True):
            if recording.fall_time is not None and t >= recording.fall_time - TOLERANCE:
                who = f"{label} " if len(self.recordings) > 1 else ""
                text += f" · {who}fell at {recording.fall_time:.3f} s"
        if self.camera is not None:
            text += self._update_camera(first, i)
        self.text.set_text(text)  # one text: its layout costs more than its glyphs

    def camera_frame(self, i: int):
        """The camera model's frame of frame ``i``: ``(image, true_centre, detected)``
        (:meth:`pendulum3d.camera.model.CameraModel.sample_frame`)."""
        recording = self.recordings[0]
        inputs = [recording.at_samples[name][i] for name in BALL_INPUTS]
        return recording.camera.sample_frame(int(recording.samples[i]), *inputs)

    def _update_camera(self, recording: Recording, i: int) -> str:
        """Set the camera panel to frame ``i``; returns its part of the text."""
        image, true, detected = self.camera_frame(i)
        panel = self.camera
        self._image = image
        panel["true"].set_data([true[0]], [true[1]])
        caption = f" · camera frame {int(recording.samples[i])}"
        if detected is None:
            panel["detected"].set_data([], [])
            return caption + ": ball not found"
        panel["detected"].set_data([detected[0]], [detected[1]])
        return caption

    def render(self, i: int) -> np.ndarray:
        """The picture of frame ``i``.

        Returns
        -------
        numpy.ndarray, shape (height, width, 4), uint8
            RGBA, a view of the canvas's buffer (valid until the next frame).
        """
        self.update(i)
        self.canvas.restore_region(self.background)
        picture = np.asarray(self.canvas.buffer_rgba())
        if self.camera is not None:
            import cv2

            row0, row1, column0, column1 = self.camera["box"]
            scaled = cv2.resize(self._image, (column1 - column0, row1 - row0),
                                interpolation=cv2.INTER_LINEAR)  # fmt: skip
            picture[row0:row1, column0:column1] = cv2.cvtColor(scaled, cv2.COLOR_GRAY2RGBA)
        for artist in self.moving:
            if artist.axes is not None:
                artist.axes.draw_artist(artist)
            else:
                self.figure.draw_artist(artist)
        return picture

    def close(self) -> None:
        self.figure.clear()


class Mp4Writer:
    """H.264 MP4 through the ffmpeg of imageio-ffmpeg, one RGBA frame at a time."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float):
        import imageio_ffmpeg

        self.writer = imageio_ffmpeg.write_frames(
            str(path), size, pix_fmt_in="rgba", fps=fps, codec="libx264", quality=6,
            macro_block_size=1, output_params=["-preset", "veryfast", "-f", "mp4"],
        )  # fmt: skip
        self.writer.send(None)

    def write(self, rgba: np.ndarray) -> None:
        self.writer.send(rgba.tobytes())

    def close(self) -> None:
        self.writer.close()


class GifWriter:
    """An animated GIF written frame by frame with Pillow (no frame is kept).

    Each frame is quantised to its own palette of 256 colours (a local colour table);
    the frame duration is ``1 / fps`` rounded to GIF's 10 ms.
    """

    def __init__(self, path: Path, size: tuple[int, int], fps: float):
        self.file = open(path, "wb")  # noqa: SIM115 - closed by close()
        self.duration_ms = 10 * max(1, round(100.0 / fps))
        self.started = False

    def write(self, rgba: np.ndarray) -> None:
        from PIL import GifImagePlugin, Image

        image = Image.fromarray(np.ascontiguousarray(rgba[:, :, :3])).quantize(
            256, method=Image.Quantize.FASTOCTREE
        )
        if not self.started:
            header, _ = GifImagePlugin.getheader(image, info={"loop": 0})
            self.file.write(b"".join(header))
            self.started = True
        for data in GifImagePlugin.getdata(
            image, duration=self.duration_ms, include_color_table=True
        ):
            self.file.write(data)

    def close(self) -> None:
        if self.file is not None:
            self.file.write(b";")  # trailer
            self.file.close()
            self.file = None


def has_ffmpeg() -> bool:
    """Whether imageio-ffmpeg (the ``animate`` extra) is installed."""
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def default_output(folder: Path | str) -> Path:
    """``animation.mp4`` in ``folder`` with imageio-ffmpeg, else ``animation.gif``."""
    return Path(folder) / ("animation.mp4" if has_ffmpeg() else "animation.gif")


def check_output(out: Path) -> None:
    """Refuse an unknown format, or MP4 without imageio-ffmpeg (one line)."""
    suffix = Path(out).suffix.lower()
    if suffix not in FORMATS:
        raise AnimationError(
            f"--out: {str(out)!r} is not allowed: a file ending in {' or '.join(FORMATS)}"
        )
    if suffix == ".mp4" and not has_ffmpeg():
        raise AnimationError(
            f"--out: {str(out)!r}: MP4 needs imageio-ffmpeg "
            "(pip install 'pendulum3d-cosim[animate]'); or write a .gif"
        )


def write_animation(
    scene: Scene, out: Path | str, fps: float, progress: Callable[[float, float], None] | None
) -> Path:
    """Draw every frame of ``scene`` into ``out`` (.mp4 or .gif), one frame at a time.

    The file is written beside ``out`` under a temporary name and renamed when complete,
    so ``out`` is never half written.

    Parameters
    ----------
    progress : callable, optional
        ``progress(shown, total)``: simulated seconds drawn so far and in all, from the
        first frame's instant (as :class:`pendulum3d.cosim.run.ProgressBar` takes them).
    """
    out = Path(out)
    check_output(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer_class = Mp4Writer if out.suffix.lower() == ".mp4" else GifWriter
    # same suffix: ffmpeg picks the container by it
    staging = out.with_name(f".{out.stem}.{os.getpid()}.partial{out.suffix}")
    width, height = scene.canvas.get_width_height()
    writer = writer_class(staging, (width, height), fps)
    try:
        times = scene.times
        for i in range(len(times)):
            writer.write(scene.render(i))
            if progress is not None:
                progress(times[i] - times[0], times[-1] - times[0])
        writer.close()
        os.replace(staging, out)
    except BaseException:
        writer.close()
        staging.unlink(missing_ok=True)
        raise
    finally:
        scene.close()
    return out


def animate(
    folder: Path | str,
    out: Path | str | None = None,
    *,
    fps: float = 25.0,
    speed: float = 1.0,
    t_from: float | None = None,
    t_to: float | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> Path:
    """``cosim animate``: the animation of a results folder of ``cosim run``.

    Parameters
    ----------
    folder : path
        The results folder.
    out : path, optional
        ``.mp4`` or ``.gif`` (default :func:`default_output` in ``folder``).
    fps, speed, t_from, t_to
        See :func:`read_recording`.
    progress : callable, optional
        See :func:`write_animation`.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    AnimationError
        Bad input (one line).
    """
    out = default_output(folder) if out is None else Path(out)
    check_output(out)
    recording = read_recording(folder, fps, speed, t_from, t_to)
    return write_animation(Scene([recording]), out, fps, progress)


def animate_comparison(
    folder: Path | str,
    scenario,
    runs: list,
    out: Path | str | None = None,
    *,
    fps: float = 25.0,
    speed: float = 1.0,
    progress: Callable[[float, float], None] | None = None,
) -> Path:
    """``cosim compare --animate``: the controllers' runs side by side on one clock.

    Parameters
    ----------
    folder : path
        The comparison's folder (the default ``out`` goes there).
    scenario : Scenario
        The compared scenario.
    runs : list of ControllerRun
        Each with ``controller``, ``columns`` (every recorded row) and ``metrics``.
    out, fps, speed, progress
        See :func:`animate`.  A run that fell holds its last row until the longest ends.
    """
    out = default_output(folder) if out is None else Path(out)
    check_output(out)
    _check_rates(fps, speed)
    first = min(float(run.columns["time"][0]) for run in runs)
    last = max(float(run.columns["time"][-1]) for run in runs)
    times = frame_times(first, max(last, first + speed / fps), fps, speed)
    recordings = []
    for run in runs:
        fall = run.metrics.get("fall_time_s") if run.metrics.get("fell") else None
        recording = recording_of_columns(scenario, run.columns, times, fall_time=fall, camera=False)
        recording.controller = run.controller
        recordings.append(recording)
    labels = [run.controller for run in runs]
    return write_animation(Scene(recordings, labels), out, fps, progress)
