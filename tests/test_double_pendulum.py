"""The double pendulum's loop: camera, scenario, fall detection, bad input, closed loop."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from pendulum3d.camera.config import CameraParameters
from pendulum3d.camera.double import DoubleCameraParameters, build_double_camera
from pendulum3d.cosim.cli import main
from pendulum3d.cosim.run import run_scenario
from pendulum3d.cosim.scenario import load_scenario
from pendulum3d.cosim.system import fall_limits
from pendulum3d.plant.double_model import DoublePendulumParameters, ball_positions

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
DEG = math.pi / 180.0


def _document() -> dict:
    return yaml.safe_load((SCENARIOS / "double_regulation.yaml").read_text())


def _measure(camera, state, p, frames=3):
    balls = ball_positions(state, p)
    for k in range(frames):
        camera.step(k * 0.008, 0.008, balls[:3], balls[3:], state[2], state[6])
    return camera.psi, camera.vartheta, camera.psi_2, camera.vartheta_2


def test_the_camera_measures_the_four_angles_through_its_calibrations():
    camera, lower, upper = build_double_camera(DoubleCameraParameters())
    assert max(*lower.mse(), *upper.mse()) < 1e-7  # [m^2], the order of Table 5.1
    p = DoublePendulumParameters()
    state = [0.0] * 12
    state[0], state[4], state[8], state[10] = 0.02, -0.015, 0.01, 0.008  # [rad]
    state[2], state[6] = 0.01, 0.005  # [m]
    measured = _measure(camera, state, p)
    truth = (0.02, -0.015, 0.01, 0.008)
    assert measured == pytest.approx(truth, abs=0.03 * DEG)
    # the upper link's angle is the upper ball relative to the lower one: tilting only the
    # lower link leaves psi_2 where it was
    state[0] = 0.03
    camera, _, _ = build_double_camera(DoubleCameraParameters())
    tilted = _measure(camera, state, p)
    assert tilted[0] == pytest.approx(0.03, abs=0.03 * DEG)
    assert tilted[2] == pytest.approx(0.01, abs=0.03 * DEG)


def test_a_ball_out_of_the_image_is_counted_and_reported():
    camera, _, _ = build_double_camera(
        DoubleCameraParameters(CameraParameters(mode="geometric", delay=0.0))
    )
    lost = []
    camera.upper.on_lost = lost.append
    p = DoublePendulumParameters()
    state = [0.0] * 12
    state[8] = 0.4  # [rad]: the upper ball 0.19 m aside, beyond the image's +-0.16 m
    _measure(camera, state, p, frames=4)
    assert camera.upper.frames_lost == 4 and camera.lower.frames_lost == 0
    assert lost == [0]  # reported once, when it was lost


def _image_camera(centre_X=0.06, **camera):
    return build_double_camera(
        DoubleCameraParameters(CameraParameters(mode="image", **camera), centre_X=centre_X)
    )[0]


def test_image_mode_detects_both_balls_and_tells_them_apart_by_size():
    p = DoublePendulumParameters()
    state = [0.0] * 12
    state[0], state[4], state[8], state[10] = 0.02, -0.015, 0.01, 0.008  # [rad]
    state[2], state[6] = 0.01, 0.005  # [m]
    camera = _image_camera()
    measured = _measure(camera, state, p)
    assert measured == pytest.approx((0.02, -0.015, 0.01, 0.008), abs=0.03 * DEG)
    # the upper link leaning towards the camera's side brings its image to 30 px from the
    # lower ball's (edges 7 px apart): still both found, each by its size
    state[0], state[8], state[10] = 0.0, 0.015, 0.0
    camera = _image_camera()
    measured = _measure(camera, state, p)
    lower, upper = camera.lower, camera.upper
    assert math.hypot(lower.u - upper.u, lower.v - upper.v) < 35.0  # [px]
    assert measured == pytest.approx((0.0, -0.015, 0.015, 0.0), abs=0.03 * DEG)
    assert lower.frames_lost == upper.frames_lost == camera.detector.swaps == 0
    # 5 px further the blobs merge: neither ball is trusted, both counted as lost
    state[8] = 0.02
    camera = _image_camera()
    _measure(camera, state, p)
    assert camera.lower.frames_lost == camera.upper.frames_lost == 3


def test_image_mode_counts_an_occluded_ball_and_a_swap():
    p = DoublePendulumParameters()
    upright = [0.0] * 12
    camera = _image_camera(centre_X=0.0)  # above the origin: the upper ball hides the lower
    lost = []
    camera.lower.on_lost = lost.append
    _measure(camera, upright, p, frames=2)
    assert camera.lower.frames_lost == 2 and camera.upper.frames_lost == 0 and lost == [0]
    camera = _image_camera()
    swaps = []
    camera.detector.on_swap = swaps.append
    _measure(camera, upright, p, frames=1)
    detector = camera.detector
    detector._last.reverse()  # as if the two had swapped places since the last frame
    camera.step(0.008, 0.008, *(lambda b: (b[:3], b[3:]))(ball_positions(upright, p)), 0, 0)
    assert detector.swaps == 1 and swaps == [1]
    assert camera.lower.frames_lost == camera.upper.frames_lost == 1  # both held


def test_the_controller_brings_the_double_loop():
    scenario = load_scenario(_document())
    models = {name: c.model_identifier for name, c in scenario.components.items()}
    assert models["plant"] == "DoublePendulum3D" and models["camera"] == "DoubleCamera"
    assert models["controller"] == "DoubleStateFeedback"
    plant = scenario.components["plant"].start_values
    assert plant["psi_2_0"] == pytest.approx(0.5 * DEG) and plant["psi_0"] == pytest.approx(DEG)
    camera = scenario.components["camera"].start_values
    assert camera["l_1"] == 0.5 and camera["l_2"] == 0.5  # shared from the plant
    targets = {c.target for c in scenario.system.connections}
    assert {"controller.psi_2", "controller.vartheta_2", "camera.ball_2_Z"} <= targets
    limits = fall_limits(0.5, scenario.components)
    assert [limit.column for limit in limits][2:] == ["plant.psi_2", "plant.vartheta_2"]
    assert len(fall_limits(0.5)) == 2  # the single pendulum's two


@pytest.mark.parametrize(
    "key, value", [("l_1", 0.0), ("l_2", -0.5), ("M_1", 0.0), ("M_2", 0.0), ("M_2", -0.1)]
)
def test_non_positive_sizes_exit_2_naming_the_key(tmp_path, capsys, key, value):
    document = _document()
    document["plant"][key] = value
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(document))
    assert main(["run", str(path), "--no-plot", "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err.strip()
    assert len(error.splitlines()) == 1, error
    assert str(path) in error and f"plant.{key}" in error and repr(value) in error
    assert not (tmp_path / "out").exists()


def test_the_upper_link_falling_stops_the_run(fmu_dir):
    document = _document()
    document["stop_time"] = 2.0
    document["plant"]["initial"] = {"psi_2_deg": 20.0}
    result = run_scenario(document, fmu_dir=fmu_dir, write=False)
    assert result.metrics["fell"] and result.metrics["fall_time_s"] < 1.0
    assert "plant.psi_2" in result.metrics["stop_message"]
    assert result.metrics["max_abs_psi_2_deg"] >= 30.0


@pytest.mark.slow
def test_it_balances_through_the_camera_for_20_s(fmu_dir, tmp_path):
    result = run_scenario(_document(), fmu_dir=fmu_dir, out_dir=tmp_path / "run", plot=True)
    metrics = result.metrics
    assert (tmp_path / "run" / "upper_angles.png").is_file()
    assert not metrics["fell"] and metrics["completed"]
    assert metrics["max_abs_psi_deg"] < 3.0 and metrics["max_abs_psi_2_deg"] < 1.5
    assert metrics["rms_psi_window_deg"] < 0.05 and metrics["rms_vartheta_window_deg"] < 0.05
    assert metrics["max_cart_offset_window_m"] < 0.02  # [m], near the table's centre


@pytest.mark.slow
def test_it_balances_through_the_image_mode_camera(fmu_dir):
    document = _document()
    document["stop_time"] = 10.0
    document["camera"].update(mode="image", centre_X=0.06)
    result = run_scenario(document, fmu_dir=fmu_dir, write=False)
    assert not result.metrics["fell"] and result.metrics["max_cart_offset_window_m"] < 0.02
    columns = result.columns
    for name in ("camera.frames_lost", "camera.frames_lost_2", "camera.swaps"):
        assert columns[name][-1] == 0.0, name


@pytest.mark.slow
def test_the_tracker_follows_the_circle_balanced_with_a_phase_lag(fmu_dir):
    document = yaml.safe_load((SCENARIOS / "double_circle_ramp.yaml").read_text())
    document["stop_time"] = 40.0
    result = run_scenario(document, fmu_dir=fmu_dir, write=False)
    assert not result.metrics["fell"] and result.metrics["max_abs_psi_2_deg"] < 1.5
    columns = result.columns
    last = columns["time"] >= 35.0
    x, y = columns["plant.x"][last], columns["plant.y"][last]
    radius = np.hypot(x, y + 0.01)  # [m]: the camera's error holds it 1 cm to -y
    assert np.all(np.abs(radius - 0.05) < 0.01)  # on the circle of R = 0.05 m
    # about 110 deg behind the reference (the linear loop: 109 deg at 2 rad/s)
    r_x, r_y = columns["reference.r_x"][last], columns["reference.r_y"][last]
    lag = np.degrees(np.angle(np.mean((r_x + 1j * r_y) / (x + 1j * (y + 0.01)))))
    assert 90.0 < lag < 130.0
