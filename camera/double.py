"""The camera of the double pendulum: both balls, four angles, through the calibration (5.1).

One physical camera sees the lower ball (plane ``Z = l_1``) and the upper ball (plane
``Z = l_1 + l_2``) of the upright double pendulum.  The inverse mapping (5.3)/(5.4) holds
for one plane only, so the camera is calibrated as in 5.1 once per ball plane (the
pattern on the cart case at the lower ball's level, then raised by ``l_2`` to the upper
ball's), each calibration with its own translation (5.6)/(5.7).  Each ball is measured by
a :class:`camera.model.CameraModel` of that plane: the same sampling instants, latency,
noise model and lost-frame counting as the single pendulum's camera.  The angles:

* lower link: ``psi, vartheta`` from the lower ball and the cart (chapter 2), as Camera;
* upper link: ``psi_2, vartheta_2`` from the upper ball relative to the lower ball, both
  mapped to frame 0, ``Y_2 - Y_1 = l_2 sin(vartheta_2)``,
  ``X_2 - X_1 = l_2 cos(vartheta_2) sin(psi_2)`` (the same relation, chapter 2).

Only the geometric mode (projection, noise, 1/16 px quantisation) is implemented here: the
balls are told apart by construction (each is projected by itself).  A ball that leaves
the image is counted in its ``frames_lost`` and logged, and its last measurement held.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from pendulum3d.camera.calibration import Calibration
from pendulum3d.camera.config import CameraParameters, build_camera
from pendulum3d.camera.geometry import angles_from_positions
from pendulum3d.camera.model import CameraModel

#: The modes the two-ball camera implements.
DOUBLE_MODES = ("geometric",)


@dataclass(frozen=True)
class DoubleCameraParameters:
    """The camera of :class:`camera.config.CameraParameters` over two ball planes.

    Attributes
    ----------
    camera : CameraParameters
        The camera; its ``l`` and ``camera_height`` are replaced by the planes below,
        its ``mode`` must be ``"geometric"``.
    l_1, l_2 : float
        Rod lengths of the lower and upper link [m]; the ball planes are ``Z = l_1`` and
        ``Z = l_1 + l_2``.
    camera_height : float
        Height of the camera centre above the upper ball's plane [m] (0.6 m: the upper
        ball is seen as the single pendulum's ball, 0.5 mm per px).
    """

    camera: CameraParameters = CameraParameters(mode="geometric")
    l_1: float = 0.5
    l_2: float = 0.5
    camera_height: float = 0.6

    def __post_init__(self) -> None:
        if self.camera.mode not in DOUBLE_MODES:
            raise ValueError(f"mode must be one of {DOUBLE_MODES}, got {self.camera.mode!r}")
        for name in ("l_1", "l_2", "camera_height"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")

    def planes(self) -> tuple[CameraParameters, CameraParameters]:
        """The camera as seen from the lower and from the upper ball plane."""
        upper_plane = self.l_1 + self.l_2
        return (
            replace(self.camera, l=self.l_1, camera_height=self.camera_height + self.l_2),
            # seed + 1: the two balls' noise and the two patterns' print errors independent
            replace(
                self.camera, l=upper_plane, camera_height=self.camera_height,
                seed=self.camera.seed + 1,
            ),
        )  # fmt: skip


class DoubleCameraModel:
    """Both balls sampled and measured together; the four angles of the double pendulum.

    Parameters
    ----------
    lower, upper : CameraModel
        The calibrated camera of each ball plane (same period and latency).
    l_2 : float
        Upper rod length [m].

    Attributes
    ----------
    psi, vartheta, psi_2, vartheta_2 : float
        Latest visible measured angles [rad].
    """

    def __init__(self, lower: CameraModel, upper: CameraModel, l_2: float) -> None:
        if lower.period != upper.period or lower.latency != upper.latency:
            raise ValueError("both ball planes need the same period and latency")
        self.lower, self.upper, self.l_2 = lower, upper, float(l_2)
        self.psi = self.vartheta = self.psi_2 = self.vartheta_2 = 0.0

    def step(
        self, t: float, h: float, lower_ball: tuple, upper_ball: tuple, x: float, y: float
    ) -> None:
        """Advance both balls' cameras over ``[t, t + h)`` and update the four angles.

        Parameters
        ----------
        lower_ball, upper_ball : tuple of float
            ``(X, Y, Z)`` of each ball in frame 0 [m], held over the step.
        x, y : float
            Cart position [m].
        """
        lower, upper = self.lower, self.upper
        lower.step(t, h, *lower_ball, x, y)
        upper.step(t, h, *upper_ball, x, y)
        self.psi, self.vartheta = lower.psi, lower.vartheta
        X_1, Y_1 = lower.mapping(lower.u, lower.v)  # (5.3)/(5.4), lower plane
        X_2, Y_2 = upper.mapping(upper.u, upper.v)  # (5.3)/(5.4), upper plane
        self.psi_2, self.vartheta_2 = angles_from_positions(X_2, Y_2, X_1, Y_1, self.l_2)


def build_double_camera(
    parameters: DoubleCameraParameters, start_time: float = 0.0
) -> tuple[DoubleCameraModel, Calibration, Calibration]:
    """Calibrate both ball planes (5.1) and return the two-ball camera.

    Returns
    -------
    model : DoubleCameraModel
    lower, upper : Calibration
        The calibration of each plane.
    """
    lower_parameters, upper_parameters = parameters.planes()
    lower, lower_calibration = build_camera(lower_parameters, start_time)
    upper, upper_calibration = build_camera(upper_parameters, start_time)
    model = DoubleCameraModel(lower, upper, parameters.l_2)
    return model, lower_calibration, upper_calibration
