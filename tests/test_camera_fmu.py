"""Camera.fmu through FMPy: interface, multi-rate timing, calibration outputs, lost ball."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.model_description import read_model_description
from fmpy.validation import validate_fmu

from pendulum3d.camera.config import CameraParameters, build_camera
from pendulum3d.cosim.build import build_fmu

DEG = math.pi / 180.0
L = 0.5


@pytest.fixture(scope="module")
def camera_fmu(tmp_path_factory):
    out = tmp_path_factory.mktemp("camera-fmu")
    return build_fmu("Camera", out, force=True)


def _inputs(stop: float, psi_of_t, x_of_t=lambda t: 0.0) -> np.ndarray:
    """Input table on a 0.5 ms grid (fmpy interpolates between rows)."""
    rows = []
    for t in np.arange(0.0, stop + 1e-12, 0.0005):
        psi, x = psi_of_t(t), x_of_t(t)
        rows.append((t, x + L * math.sin(psi), 0.0, L * math.cos(psi), x, 0.0))
    names = ("time", "ball_X", "ball_Y", "ball_Z", "x", "y")
    return np.array(rows, dtype=[(name, float) for name in names])


def _simulate(path, step: float, inputs, stop: float = 0.2, logger=None, **start_values):
    return fmpy.simulate_fmu(
        path,
        stop_time=stop,
        step_size=step,
        output_interval=step,
        input=inputs,
        start_values=start_values,
        output=["psi", "vartheta", "u", "v", "frames_lost", "mse_x", "mse_y"],
        logger=logger,
        debug_logging=logger is not None,
    )


def test_interface_has_the_contract_names(camera_fmu):
    assert validate_fmu(str(camera_fmu)) == []
    description = read_model_description(camera_fmu)
    by_name = {variable.name: variable for variable in description.modelVariables}
    for name in ("ball_X", "ball_Y", "ball_Z", "x", "y"):
        assert by_name[name].causality == "input"
    for name in ("psi", "vartheta", "u", "v", "frames_lost", "calibration[1,8]"):
        assert by_name[name].causality == "output"
    for name in ("period", "delay", "mode", "noise_px", "seed", "theta", "gamma", "l"):
        assert by_name[name].causality == "parameter"
    assert float(by_name["transfer_delay"].start) == 0.0  # thesis 6.2 delay off by default
    assert float(by_name["period"].start) == 0.008 and by_name["mode"].start == "image"
    assert by_name["psi"].unit == "rad"


# Sharp step in psi' between the input rows at 30.5 and 31 ms.
_STEP = staticmethod(lambda t: 2.0 * DEG if t >= 0.0309 else 0.0)


@pytest.mark.parametrize("mode", ["image", "geometric"])
def test_step_timing_is_the_same_at_1_and_8_ms(camera_fmu, mode):
    inputs = _inputs(0.2, _STEP)
    fine = _simulate(camera_fmu, 0.001, inputs, mode=mode)
    coarse = _simulate(camera_fmu, 0.008, inputs, mode=mode)
    fine_at_coarse = fine[np.isin(np.round(fine["time"], 9), np.round(coarse["time"], 9))]
    for name in ("psi", "vartheta", "u", "v"):
        np.testing.assert_array_equal(fine_at_coarse[name], coarse[name])
    # First sample seeing the step: 32 ms; visible 8 ms later and held between samples.
    psi = fine["psi"]
    first = np.flatnonzero(psi > 1.0 * DEG)[0]
    assert fine["time"][first] == pytest.approx(0.040)
    assert np.all(psi[:first] < 0.1 * DEG) and np.all(psi[first:] > 1.9 * DEG)
    np.testing.assert_array_equal(psi[first : first + 8], psi[first])


def test_transfer_delay_adds_one_millisecond(camera_fmu):
    result = _simulate(camera_fmu, 0.001, _inputs(0.2, _STEP), transfer_delay=0.001)
    first = np.flatnonzero(result["psi"] > 1.0 * DEG)[0]
    assert result["time"][first] == pytest.approx(0.041)


def test_calibration_outputs_and_inclined_set_up(camera_fmu):
    inclined = {"alpha": 1.0 * DEG, "theta": 1.0 * DEG, "gamma": -1.0 * DEG, "beta": 0.5 * DEG}
    result = _simulate(camera_fmu, 0.008, _inputs(0.1, lambda t: 0.0), **inclined)
    assert 1e-8 < result["mse_x"][-1] < 2e-7 and 1e-8 < result["mse_y"][-1] < 2e-7
    # The gravity-upright pendulum reads zero through the calibration (5.6)/(5.7).
    assert np.max(np.abs(result["psi"][1:])) < 0.02 * DEG
    assert np.max(np.abs(result["vartheta"][1:])) < 0.02 * DEG


def test_lost_ball_is_logged_counted_and_held(camera_fmu):
    messages = []

    def logger(component, instance, status, category, message):
        messages.append((status, message.decode()))

    inputs = _inputs(0.2, lambda t: 1.0 * DEG, lambda t: 0.3 if 0.05 <= t < 0.1 else 0.0)
    result = _simulate(camera_fmu, 0.008, inputs, logger=logger)
    assert result["frames_lost"][-1] == 6
    warnings = [text for status, text in messages if "ball not found" in text]
    assert len(warnings) == 1 and "frame 7" in warnings[0]
    held = result[(result["time"] > 0.0555) & (result["time"] < 0.1115)]
    np.testing.assert_array_equal(held["psi"], held["psi"][0])
    assert result["psi"][-1] == pytest.approx(1.0 * DEG, abs=0.05 * DEG)


FRESH_PROCESS_RUN = """
import math, sys
import fmpy
psi = math.radians(1.5)
rows = [(0.0, 0.5 * math.sin(psi), 0.0, 0.5 * math.cos(psi), 0.0, 0.0)]
rows.append((1.0,) + rows[0][1:])
names = ("time", "ball_X", "ball_Y", "ball_Z", "x", "y")
import numpy as np
inputs = np.array(rows, dtype=[(name, float) for name in names])
result = fmpy.simulate_fmu(sys.argv[1], stop_time=0.096, step_size=0.008, input=inputs)
print(result["psi"][-1], result["u"][-1])
# imported by the FMU under its own package's name, not by this script
print(*(m.__file__ for n, m in sys.modules.items() if n.endswith(".camera.model")))
"""


def test_fmu_runs_its_bundled_camera_in_a_fresh_process(camera_fmu, tmp_path):
    """The FMU runs the copy it carries, in its build's package (resources/pendulum3d_...)."""
    completed = subprocess.run(
        [sys.executable, "-c", FRESH_PROCESS_RUN, str(camera_fmu)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
        check=True,
    )
    values, module_file = completed.stdout.strip().splitlines()[-2:]
    psi, u = map(float, values.split())
    model = build_camera(CameraParameters())[0]
    ball = (L * math.sin(1.5 * DEG), 0.0, L * math.cos(1.5 * DEG), 0.0, 0.0)
    for k in range(12):  # 96 ms
        model.step(k * 0.008, 0.008, *ball)
    assert (psi, u) == (model.psi, model.u)  # same code, same seed: the same numbers
    parts = Path(module_file).parts
    assert "resources" in parts and parts[parts.index("resources") + 1].startswith("pendulum3d_")
