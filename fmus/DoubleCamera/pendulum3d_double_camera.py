"""DoubleCamera.fmu: the camera of the double pendulum, both balls and four angles."""

from __future__ import annotations

from dataclasses import fields

from pythonfmu.enums import Fmi2Status

from pendulum3d.camera.config import CameraParameters, parameters_from_values
from pendulum3d.camera.double import DOUBLE_MODES, DoubleCameraParameters, build_double_camera
from pendulum3d.fmus.glue import ModelSlave, ParametersFrom, Variable
from pendulum3d.plant.model import MAX_INCLINATION

_DEFAULT = DoubleCameraParameters()
_camera = ParametersFrom(_DEFAULT.camera)
_planes = ParametersFrom(_DEFAULT)
#: CameraParameters the two-ball camera does not take from the FMU (set per plane).
_PER_PLANE = ("l", "camera_height")


class DoubleCamera(ModelSlave):
    """Samples both balls every ``period``; outputs the four angles ``delay`` later."""

    description = (
        "CMOS camera above the double 3D inverted pendulum (6.2): samples both balls every "
        "period, renders and detects them (told apart by size) or projects them, and "
        "measures psi, vartheta, psi_2, vartheta_2 through the "
        "calibration of thesis 5.1 at each ball's plane, after the frame latency (6.2)"
    )
    variables = (
        *(
            Variable(f"{ball}_{axis}", "input", 0.0, "m", f"{which} ball {axis} in frame 0")
            for ball, which in (("ball", "lower"), ("ball_2", "upper"))
            for axis in "XYZ"
        ),
        Variable("x", "input", 0.0, "m", "cart position x"),
        Variable("y", "input", 0.0, "m", "cart position y"),
        Variable("psi", "output", 0.0, "rad", "measured lower link angle psi (chapter 2)"),
        Variable("vartheta", "output", 0.0, "rad", "measured lower link angle vartheta"),
        Variable("psi_2", "output", 0.0, "rad", "measured upper link angle psi_2"),
        Variable("vartheta_2", "output", 0.0, "rad", "measured upper link angle vartheta_2"),
        Variable("u", "output", 0.0, "px", "lower ball centre, image column"),
        Variable("v", "output", 0.0, "px", "lower ball centre, image row"),
        Variable("u_2", "output", 0.0, "px", "upper ball centre, image column"),
        Variable("v_2", "output", 0.0, "px", "upper ball centre, image row"),
        Variable("frames_lost", "output", 0.0, "1", "frames without the lower ball"),
        Variable("frames_lost_2", "output", 0.0, "1", "frames without the upper ball"),
        Variable("swaps", "output", 0.0, "1", "frames whose balls' identities were in doubt"),
        _camera("period", "s", "sampling period (6.2: 8 ms)", minimum=1e-4, maximum=1.0),
        _camera("delay", "s", "latency of a frame (6.2: about 8 ms)", minimum=0.0, maximum=1.0),
        _camera("transfer_delay", "s", "host-to-target delay (6.2)", minimum=0.0, maximum=0.1),
        _camera("mode", "", "image: render and detect; geometric: project", choices=DOUBLE_MODES),
        _camera("noise_px", "px", "centre noise std, geometric mode", minimum=0.0),
        _camera("noise_grey", "1", "sensor grey-level noise std, image mode", minimum=0.0),
        _camera("blur_px", "px", "Gaussian blur std, image mode", minimum=0.0, maximum=5.0),
        _camera("seed", "1", "seed of noise and pattern print error", minimum=0.0),
        _camera("theta", "rad", "camera inclination about Y_0 (3.19)", bound=MAX_INCLINATION),
        _camera("gamma", "rad", "camera inclination about X (3.19)", bound=MAX_INCLINATION),
        _camera("alpha", "rad", "table inclination about Y_0 (3.17)", bound=MAX_INCLINATION),
        _camera("beta", "rad", "table inclination about X_1 (3.17)", bound=MAX_INCLINATION),
        _planes("l_1", "m", "lower rod length", minimum=1e-3, maximum=10.0),
        _planes("l_2", "m", "upper rod length", minimum=1e-3, maximum=10.0),
        _planes("camera_height", "m", "camera centre above the upper ball", minimum=0.01),
        _planes(
            "centre_X",
            "m",
            "camera centre aside along X_0 (image mode: 0.06)",
            minimum=-1.0,
            maximum=1.0,
        ),  # fmt: skip
        _camera("focal_px", "px", "focal length", minimum=1.0),
        _camera("width", "px", "image width", minimum=16.0, maximum=4096.0),
        _camera("height", "px", "image height", minimum=16.0, maximum=4096.0),
        _camera("k1", "1", "radial lens distortion", minimum=-1.0, maximum=1.0),
        _camera("ball_radius", "m", "ball radius", minimum=1e-4, maximum=0.1),
        _camera("pattern_error", "m", "print error std of the pattern", minimum=0.0),
    )

    _start_time = 0.0  # until setup_experiment says otherwise

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._start_time = start_time or 0.0

    def exit_initialization_mode(self):
        camera = parameters_from_values(
            {
                field.name: getattr(self, field.name)
                for field in fields(CameraParameters)
                if field.name not in _PER_PLANE and hasattr(self, field.name)
            }
        )
        parameters = DoubleCameraParameters(
            camera, self.l_1, self.l_2, self.camera_height, self.centre_X
        )
        self.model, lower, upper = build_double_camera(parameters, self._start_time)
        self.model.lower.on_lost = lambda k: self._report_lost("lower", k)
        self.model.upper.on_lost = lambda k: self._report_lost("upper", k)
        if self.model.detector is not None:
            self.model.detector.on_swap = self._report_swap
        self.log(
            "calibrated (5.1) at both ball planes: MSE X, Y lower "
            "{:.3g}, {:.3g} m2, upper {:.3g}, {:.3g} m2".format(*lower.mse(), *upper.mse()),
            Fmi2Status.ok,
        )
        self._step = self.model.step  # bound once: do_step runs every 1 ms
        self._publish()

    def _report_lost(self, which: str, k: int) -> None:
        self.log(
            f"{which} ball not found in frame {k} (t = {k * self.period:.3f} s); holding the "
            "last measurement (counted in frames_lost)",
            Fmi2Status.warning,
        )

    def _report_swap(self, k: int) -> None:
        self.log(
            f"frame {k} (t = {k * self.period:.3f} s): the balls' sizes and their tracks "
            "disagree on which is which; holding both measurements (counted in swaps)",
            Fmi2Status.warning,
        )

    def _publish(self) -> None:
        model = self.model
        self.psi, self.vartheta = model.psi, model.vartheta
        self.psi_2, self.vartheta_2 = model.psi_2, model.vartheta_2
        self.u, self.v, self.u_2, self.v_2 = (
            model.lower.u,
            model.lower.v,
            model.upper.u,
            model.upper.v,
        )
        self.frames_lost = float(model.lower.frames_lost)
        self.frames_lost_2 = float(model.upper.frames_lost)
        self.swaps = 0.0 if model.detector is None else float(model.detector.swaps)

    def do_step(self, current_time: float, step_size: float) -> bool:
        self._step(
            current_time, step_size, (self.ball_X, self.ball_Y, self.ball_Z),
            (self.ball_2_X, self.ball_2_Y, self.ball_2_Z), self.x, self.y,
        )  # fmt: skip
        self._publish()
        return True
