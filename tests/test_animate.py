"""`cosim animate`: frames and duration of the file, the ball where the recorded position
projects to, the camera panel as the camera model renders it, the GIF without ffmpeg, a
run that fell, bad input."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import yaml
from matplotlib.colors import to_rgb

from pendulum3d.camera.config import build_camera, parameters_from_values
from pendulum3d.cosim import animate as animate_module
from pendulum3d.cosim.animate import BALL_COLOUR, Scene, read_recording
from pendulum3d.cosim.cli import main
from pendulum3d.cosim.results import read_mat
from pendulum3d.cosim.run import run_scenario
from pendulum3d.cosim.scenario import load_scenario

from .conftest import SCENARIOS

imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="MP4 needs the animate extra")


def written_run(tmp_path_factory, name: str, **changes):
    """A results folder of the shipped scenario ``name`` with ``changes`` (no plots)."""
    document = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())
    plant = changes.pop("plant", {})
    document.update(changes)
    document.setdefault("plant", {}).update(plant)
    out = tmp_path_factory.mktemp(name) / "results"
    run_scenario(document, out_dir=out)
    return out


@pytest.fixture(scope="module")
def circle_run(tmp_path_factory):
    """The first 2 s of circle_ramp (image-mode camera, seed 1)."""
    return written_run(tmp_path_factory, "circle_ramp", stop_time=2.0)


@pytest.fixture(scope="module")
def fallen_run(tmp_path_factory):
    """regulation starting 8 deg off with at most 0.5 V: falls past 10 deg within 5 s."""
    return written_run(
        tmp_path_factory, "regulation", stop_time=5.0, fall_limit_deg=10.0,
        plant={"initial": {"psi_deg": 8.0}, "V_limit": 0.5},
    )  # fmt: skip


def test_mp4_has_one_frame_per_instant_and_the_runs_duration(circle_run, tmp_path):
    out = tmp_path / "a.mp4"
    assert main(["animate", str(circle_run), "--out", str(out), "--fps", "10"]) == 0
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == 21  # 0, 0.1, ..., 2.0 s
    assert seconds == pytest.approx(2.1, abs=0.01)  # 21 frames of 0.1 s
    # twice as fast from 0.5 s, 0.4 s apart: 0.5, 0.9, 1.3, 1.7 and the end, 2.0 s
    fast = tmp_path / "fast.mp4"
    argv = ["animate", str(circle_run), "--out", str(fast), "--fps", "5", "--speed", "2"]
    assert main([*argv, "--from", "0.5"]) == 0
    assert imageio_ffmpeg.count_frames_and_secs(str(fast))[0] == 5


def _ball_pixel(scene: Scene, i: int, n: int = 0, ball: str = "ball") -> tuple[int, int]:
    """Row and column of the recorded position of ``ball`` (``ball_2``: the double
    pendulum's upper one) of frame ``i`` of run ``n`` through its 3D axes' projection
    (data -> projected 2D -> display pixels, origin bottom left)."""
    from mpl_toolkits.mplot3d import proj3d

    axes = scene.rig_axes[n]
    values = scene.recordings[n].at_frames
    X, Y, Z = (values[f"plant.{ball}_{c}"][i] for c in "XYZ")
    x2, y2, _ = proj3d.proj_transform(X, Y, Z, axes.get_proj())
    column, y = axes.transData.transform((x2, y2))
    height = scene.canvas.get_width_height()[1]
    return round(height - y), round(column)


def test_the_ball_is_drawn_where_its_recorded_position_projects(circle_run):
    scene = Scene([read_recording(circle_run, fps=10)])
    ball = np.array(to_rgb(BALL_COLOUR)) * 255
    moved = []
    for i in (0, 20):
        picture = scene.render(i)
        row, column = _ball_pixel(scene, i)
        assert np.abs(picture[row, column, :3] - ball).max() <= 2
        # 40 px to either side is not the ball (radius about 5 px)
        assert np.abs(picture[row, column - 40, :3] - ball).max() > 30
        assert np.abs(picture[row, column + 40, :3] - ball).max() > 30
        moved.append((row, column))
    assert moved[0] != moved[1]  # the ramp moved the cart and the ball


def test_the_double_pendulums_upper_ball_is_drawn_on_its_rod(tmp_path_factory):
    """Both balls where their recorded positions project, the rod through both."""
    folder = written_run(tmp_path_factory, "double_regulation", stop_time=0.5)
    recording = read_recording(folder, fps=10)
    assert recording.upper
    scene = Scene([recording])
    ball = np.array(to_rgb(BALL_COLOUR)) * 255
    last = len(scene.times) - 1
    picture = scene.render(last)
    lower, upper = _ball_pixel(scene, last), _ball_pixel(scene, last, ball="ball_2")
    assert np.hypot(*np.subtract(lower, upper)) > 40  # two balls, 0.5 m apart
    for row, column in (lower, upper):
        assert np.abs(picture[row, column, :3] - ball).max() <= 2
    rod = np.array(scene.rigs[0]["rod"].get_data_3d())
    tip = [recording.at_frames[f"plant.ball_2_{c}"][last] for c in "XYZ"]
    assert rod.shape == (3, 3) and np.array_equal(rod[:, 2], tip)


def test_the_camera_panel_is_the_camera_models_frame(circle_run):
    """The panel shows the frame the camera model renders for the last sample, from the
    recorded ball position; its centroid is the measurement the run recorded."""
    recording = read_recording(circle_run, fps=10)
    scene = Scene([recording])
    i = 4  # t = 0.4 s: sample 50 (period 8 ms) at exactly a recorded instant
    picture = scene.render(i).copy()

    scenario = load_scenario(circle_run / "scenario.yaml")
    model, _ = build_camera(parameters_from_values(scenario.components["camera"].start_values))
    rows = read_mat(circle_run / "results.mat")
    at = int(np.flatnonzero(np.isclose(rows["time"], 0.4))[0])
    k = math.floor(0.4 / model.period + 1e-9)
    assert k == 50
    frame, true, detected = model.sample_frame(k, *(rows[f"plant.ball_{c}"][at] for c in "XYZ"))
    row0, row1, column0, column1 = scene.panel_box()
    panel = picture[row0:row1, column0:column1, :3]
    expected = cv2.resize(frame, (column1 - column0, row1 - row0), interpolation=cv2.INTER_LINEAR)
    grey = (panel[:, :, 0] == panel[:, :, 1]) & (panel[:, :, 1] == panel[:, :, 2])
    assert grey.mean() > 0.995  # all but the two coloured marks on the ball
    assert (panel[grey][:, 0] == expected[grey]).all()
    assert not grey[round(true[1] * (row1 - row0) / frame.shape[0]), :].all()  # a mark
    assert 1 <= panel.min() and panel.max() >= 200  # noise floor and the bright ball
    # sample 50 is visible from 0.408 s until sample 51 at 0.416 s: the row of 0.41 s
    seen = int(np.flatnonzero(np.isclose(rows["time"], 0.41))[0])
    assert detected == pytest.approx((rows["camera.u"][seen], rows["camera.v"][seen]), abs=1e-6)
    assert np.hypot(detected[0] - true[0], detected[1] - true[1]) < 0.5  # px


def test_without_ffmpeg_a_gif_is_written_frame_by_frame(circle_run, tmp_path, monkeypatch, capsys):
    from PIL import Image

    monkeypatch.setitem(__import__("sys").modules, "imageio_ffmpeg", None)  # import fails
    assert not animate_module.has_ffmpeg()
    assert main(["animate", str(circle_run), "--fps", "10", "--to", "1.0"]) == 0
    out = circle_run / "animation.gif"
    with Image.open(out) as gif:
        assert gif.n_frames == 11
        durations = []
        for n in range(gif.n_frames):
            gif.seek(n)
            durations.append(gif.info["duration"])
            if n == 10:
                last = np.asarray(gif.convert("RGB"))
    assert durations == [100] * 11
    assert last.shape == (720, 1280, 3) and last.std() > 10  # a picture, not a blank
    out.unlink()
    code = main(["animate", str(circle_run), "--out", str(tmp_path / "a.mp4")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "imageio-ffmpeg" in err


def test_a_run_that_fell_ends_with_the_fall(fallen_run):
    import json

    metrics = json.loads((fallen_run / "metrics.json").read_text())
    assert metrics["fell"]
    recorded = read_mat(fallen_run / "results.mat", ["time"])["time"]
    recording = read_recording(fallen_run, fps=25)
    assert recording.times[-1] == recorded[-1]
    assert recorded[-1] == pytest.approx(metrics["fall_time_s"], abs=0.01)
    scene = Scene([recording])
    last = len(recording.times) - 1
    picture = scene.render(last)
    assert f"fell at {metrics['fall_time_s']:.3f} s" in scene.text.get_text()
    row, column = _ball_pixel(scene, last)
    ball = np.array(to_rgb(BALL_COLOUR)) * 255
    assert np.abs(picture[row, column, :3] - ball).max() <= 2
    # the rod leans past 10 deg: the ball is 0.5 m sin(10 deg) = 87 mm off the pivot
    values = recording.at_frames
    assert abs(values["plant.ball_X"][last] - values["plant.x"][last]) > 0.08


@pytest.mark.parametrize(
    "extra, named",
    [
        (["--from", "1.5", "--to", "1.0"], "--to"),
        (["--from", "9"], "--from"),
        (["--out", "a.avi"], "a.avi"),
        (["--fps", "0"], "--fps"),
        (["--speed", "-1"], "--speed"),
    ],
)
def test_bad_input_exits_2_with_one_line(circle_run, extra, named, capsys):
    assert main(["animate", str(circle_run), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and named in err and "Traceback" not in err


def test_a_folder_that_is_not_results_exits_2(tmp_path, capsys):
    assert main(["animate", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(tmp_path) in err and "not a results folder" in err


def _short(tmp_path, name: str, stop_time: float):
    document = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())
    document["stop_time"] = stop_time
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def test_run_animate_writes_the_animation_into_the_results(tmp_path):
    out = tmp_path / "results"
    path = _short(tmp_path, "circle_ramp", 0.5)
    assert main(["run", str(path), "--out", str(out), "--no-plot", "--animate"]) == 0
    # 0, 0.04, ..., 0.48 s and the last row, 0.5 s
    assert imageio_ffmpeg.count_frames_and_secs(str(out / "animation.mp4"))[0] == 14
    assert not list(out.glob(".animation*"))  # nothing half written left behind


def test_compare_animate_puts_the_controllers_side_by_side_on_one_clock(tmp_path):
    out = tmp_path / "compare"
    path = _short(tmp_path, "circle_ramp", 0.5)
    controllers = ["robust_tracking", "mrac_tracking"]
    argv = ["compare", str(path), "--controllers", ",".join(controllers), "--jobs", "2"]
    assert main([*argv, "--out", str(out), "--animate"]) == 0
    reader = imageio_ffmpeg.read_frames(str(out / "animation.mp4"))
    width, height = next(reader)["size"]
    pictures = [np.frombuffer(frame, np.uint8).reshape(height, width, 3) for frame in reader]
    assert len(pictures) == 14  # one clock: 0, 0.04, ..., 0.48, 0.5 s
    # the last frame: each controller's ball where its own recorded position projects
    scenario = load_scenario(path)
    recordings = [
        animate_module.recording_of_columns(
            scenario, read_csv_columns(out / f"{controller}.csv"), np.array([0.5]), camera=False
        )
        for controller in controllers
    ]
    scene = Scene(recordings, controllers)
    scene.render(0)
    ball = np.array(to_rgb(BALL_COLOUR)) * 255
    pixels = [_ball_pixel(scene, 0, n) for n in range(2)]
    for row, column in pixels:
        assert np.abs(pictures[-1][row, column] - ball).max() <= 40  # H.264's colours
    assert pixels[1][1] - pixels[0][1] > 400  # side by side
    assert recordings[0].at_frames["plant.x"][0] != recordings[1].at_frames["plant.x"][0]


def read_csv_columns(path) -> dict:
    """A results CSV as name -> column."""
    import csv

    with open(path, newline="") as file:
        rows = list(csv.reader(file))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, j] for j, name in enumerate(rows[0])}


#: Shipped scenarios that need a process outside the run (a remote controller serving the
#: bridge, docs/realtime.md): without one they stop at t = 0 with nothing to animate.
NEEDS_A_REMOTE = ("remote_controller",)


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(
            stem,
            marks=pytest.mark.skip(
                reason="needs a remote controller process (tests/test_remote.py runs it); "
                "the animation reads its results as any other run's"
            ),
        )
        if stem in NEEDS_A_REMOTE
        else stem
        for stem in sorted(path.stem for path in SCENARIOS.glob("*.yaml"))
    ],
)
def test_every_shipped_scenario_animates(name, tmp_path_factory):
    """The first 0.2 s of each shipped scenario (the tilted table and camera, the filter
    system, friction): the ball where it projects, the camera's frame in its panel."""
    folder = written_run(tmp_path_factory, name, stop_time=0.2)
    scene = Scene([read_recording(folder, fps=10)])
    last = len(scene.times) - 1
    assert scene.times[-1] == pytest.approx(0.2)
    picture = scene.render(last)
    row, column = _ball_pixel(scene, last)
    assert np.abs(picture[row, column, :3] - np.array(to_rgb(BALL_COLOUR)) * 255).max() <= 2
    if name.startswith("double_"):  # its camera sees two balls: no single-ball panel
        assert scene.camera is None
        assert scene.recordings[0].camera_note == "camera DoubleCamera: not rendered here"
        return
    assert scene.camera is not None
    _, true, detected = scene.camera_frame(last)
    assert detected is not None and np.hypot(*np.subtract(detected, true)) < 0.5  # px


def test_reading_block_by_block_gives_what_whole_columns_give(circle_run):
    """The rows are read 7 at a time: the values at instants between recorded rows are
    the linear interpolation of the whole columns, across the blocks' borders too."""
    from pendulum3d.cosim.animate import COLUMNS, frame_times, recording_of_blocks
    from pendulum3d.cosim.results import mat_blocks

    scenario = load_scenario(circle_run / "scenario.yaml")
    mat = circle_run / "results.mat"
    times = frame_times(0.0, 2.0, 7.0, 1.0)  # 1/7 s apart: between the 10 ms rows
    names = list(COLUMNS)
    blocks = recording_of_blocks(scenario, mat_blocks(mat, names, 7), times, camera=False)
    rows = read_mat(mat, names)
    for name in names:
        np.testing.assert_array_equal(
            blocks.at_frames[name], np.interp(times, rows["time"], rows[name])
        )
        np.testing.assert_array_equal(blocks.trace[name], rows[name])  # 201 rows: all kept


def test_the_gif_writer_writes_each_frame_as_it_comes(tmp_path):
    from PIL import Image

    from pendulum3d.cosim.animate import GifWriter

    writer = GifWriter(tmp_path / "a.gif", (64, 48), fps=20.0)
    sizes = []
    for n in range(5):
        frame = np.zeros((48, 64, 4), np.uint8)
        frame[:, :, 0] = 50 * n  # red rises frame by frame
        frame[10:20, 10 * n : 10 * n + 10, 1] = 255
        writer.write(frame)
        sizes.append(writer.file.tell())
    writer.close()
    assert all(b > a for a, b in zip(sizes, sizes[1:], strict=False))  # nothing held back
    with Image.open(tmp_path / "a.gif") as gif:
        assert gif.n_frames == 5
        for n in range(5):
            gif.seek(n)
            pixel = gif.convert("RGB").getpixel((10 * n + 5, 15))
            assert gif.info["duration"] == 50
            assert abs(pixel[0] - 50 * n) <= 8 and pixel[1] >= 247
