"""Camera.fmu: the CMOS camera with its sampling, latency and image processing.

At initialisation the FMU calibrates itself as in thesis 5.1 (rendered pattern, detected
circle centres, translation (5.6)/(5.7), 8-parameter fit of (5.3)/(5.4) by
``cv2.findHomography``) and then measures through that calibration, never through the
true projection. The fitted parameters and the calibration MSEs are outputs.
"""

from __future__ import annotations

from dataclasses import fields

from pythonfmu.enums import Fmi2Status

from pendulum3d.camera.config import CameraParameters, build_camera, parameters_from_values
from pendulum3d.camera.geometry import InverseMapping
from pendulum3d.camera.model import MODES
from pendulum3d.fmus.glue import ModelSlave, ParametersFrom, Variable
from pendulum3d.plant.model import MAX_INCLINATION

_DEFAULT = CameraParameters()


_parameter = ParametersFrom(_DEFAULT)


class Camera(ModelSlave):
    """Samples the ball every ``period``; outputs the measurement ``delay`` later."""

    description = (
        "CMOS camera above the 3D inverted pendulum: samples the ball every period, renders "
        "and detects it (OpenCV) or projects it, and measures psi, vartheta through the "
        "calibration of thesis 5.1 (5.3)-(5.7), after the frame latency (6.2)"
    )
    variables = (
        Variable("ball_X", "input", 0.0, "m", "ball position X_B in frame 0 (3.20)"),
        Variable("ball_Y", "input", 0.0, "m", "ball position Y_B in frame 0 (3.20)"),
        Variable("ball_Z", "input", _DEFAULT.l, "m", "ball position Z_B in frame 0 (3.20)"),
        Variable("x", "input", 0.0, "m", "cart position x (stepper-motor count)"),
        Variable("y", "input", 0.0, "m", "cart position y (stepper-motor count)"),
        Variable("psi", "output", 0.0, "rad", "measured pendulum angle psi (chapter 2)"),
        Variable("vartheta", "output", 0.0, "rad", "measured pendulum angle vartheta"),
        Variable("u", "output", 0.0, "px", "detected ball centre, image column"),
        Variable("v", "output", 0.0, "px", "detected ball centre, image row"),
        Variable("frames_lost", "output", 0.0, "1", "frames in which the ball was not found"),
        Variable("mse_x", "output", 0.0, "m2", "calibration mean square error of X (Table 5.1)"),
        Variable("mse_y", "output", 0.0, "m2", "calibration mean square error of Y (Table 5.1)"),
        *(
            Variable(f"calibration[1,{i + 1}]", "output", 0.0, "", f"fitted {name} of (5.3)/(5.4)")
            for i, name in enumerate(InverseMapping.NAMES)
        ),
        _parameter("period", "s", "sampling period (6.2: 8 ms)", minimum=1e-4, maximum=1.0),
        _parameter("delay", "s", "latency of a frame (6.2: about 8 ms)", minimum=0.0, maximum=1.0),
        _parameter(
            "transfer_delay", "s", "host-to-target delay (6.2: 1 ms)", minimum=0.0, maximum=0.1
        ),
        _parameter("mode", "", "image: render and detect; geometric: project", choices=MODES),
        _parameter("noise_px", "px", "centre noise std, geometric mode", minimum=0.0),
        _parameter("noise_grey", "1", "sensor grey-level noise std, image mode", minimum=0.0),
        _parameter("blur_px", "px", "Gaussian blur std, image mode", minimum=0.0, maximum=5.0),
        _parameter("seed", "1", "seed of noise and pattern print error", minimum=0.0),
        _parameter("theta", "rad", "camera inclination about Y_0 (3.19)", bound=MAX_INCLINATION),
        _parameter("gamma", "rad", "camera inclination about X (3.19)", bound=MAX_INCLINATION),
        _parameter(
            "alpha",
            "rad",
            "table inclination about Y_0, for the calibration (3.17)",
            bound=MAX_INCLINATION,
        ),
        _parameter(
            "beta",
            "rad",
            "table inclination about X_1, for the calibration (3.17)",
            bound=MAX_INCLINATION,
        ),
        _parameter("l", "m", "pendulum length (chapter 2)", minimum=1e-3, maximum=10.0),
        _parameter("focal_px", "px", "focal length", minimum=1.0),
        _parameter("width", "px", "image width", minimum=16.0, maximum=4096.0),
        _parameter("height", "px", "image height", minimum=16.0, maximum=4096.0),
        _parameter("camera_height", "m", "camera centre above the ball plane", minimum=0.01),
        _parameter("k1", "1", "radial lens distortion", minimum=-1.0, maximum=1.0),
        _parameter("ball_radius", "m", "ball radius", minimum=1e-4, maximum=0.1),
        _parameter("pattern_error", "m", "print error std of the pattern", minimum=0.0),
        _parameter("roi_size", "px", "side of the region of interest", minimum=8.0),
        Variable(
            "translate",
            "parameter",
            1.0,
            "1",
            "1: calibrate with the translation (5.6)/(5.7); 0: without it ([Bro06])",
            minimum=0.0,
            maximum=1.0,
        ),
    )

    _start_time = 0.0  # until setup_experiment says otherwise

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start_time = start_time or 0.0

    def exit_initialization_mode(self):
        values = {field.name: getattr(self, field.name) for field in fields(CameraParameters)}
        try:
            self.model, calibration = build_camera(parameters_from_values(values), self._start_time)
        except ValueError as error:
            self.log(f"camera set-up failed: {error}", Fmi2Status.error)
            raise
        self.model.on_lost = self._report_lost
        self.mse_x, self.mse_y = calibration.mse()
        self.calibration[0][:] = calibration.mapping.parameters
        self.log(
            f"calibrated (5.1): MSE X {self.mse_x:.3g} m2, Y {self.mse_y:.3g} m2", Fmi2Status.ok
        )
        self._step = self.model.step  # bound once: do_step runs every 1 ms
        self._publish()

    def _report_lost(self, k: int) -> None:
        self.log(
            f"ball not found in frame {k} (t = {k * self.period:.3f} s); holding the last "
            "measurement (counted in frames_lost)",
            Fmi2Status.warning,
        )

    def _publish(self) -> None:
        model = self.model
        self.psi, self.vartheta, self.u, self.v = model.psi, model.vartheta, model.u, model.v
        self.frames_lost = float(model.frames_lost)

    def do_step(self, current_time: float, step_size: float) -> bool:
        self._step(current_time, step_size, self.ball_X, self.ball_Y, self.ball_Z, self.x, self.y)
        self._publish()
        return True
