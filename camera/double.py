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

Geometric mode: each ball centre is projected, noised and quantised to 1/16 px by its
plane's model, so the balls are told apart by construction.  Image mode
(:class:`TwoBallDetector`): one frame with both balls is rendered per sample and both are
detected in it (connected components of the pixels above the detection level, each one's
intensity-weighted centroid) and told apart **by size**: the upper ball is nearer to the
camera and imaged larger (15 px against 8 px radius with the defaults); a blob is the ball
whose expected image mass (:meth:`camera.vision.ImageSensor.expected_mass`) it is closer
to, if it is 0.75 to 1.15 times that mass (a heavier blob holds part of the other ball:
both are then not found).  Tracking is the check: when the size's assignment puts the balls
nearer to each other's last detection than to their own, the frame is counted as a swap
(``swaps``), reported, and both measurements are held.  The upright balls lie on one line
of sight of a camera above the origin, so in image mode the camera sits aside
(``centre_X``, 0.06 m: the two images 55 px apart).  A ball not found (occluded, merged
with the other, outside the image) is counted in its ``frames_lost``, reported, and its
last measurement held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from pendulum3d.camera.calibration import Calibration
from pendulum3d.camera.config import CameraParameters, build_camera
from pendulum3d.camera.geometry import CameraGeometry, angles_from_positions
from pendulum3d.camera.model import CameraModel
from pendulum3d.camera.vision import BALL_LEVEL, DETECTION_LEVEL, NOISE_OFFSETS, ImageSensor

#: The modes the two-ball camera implements.
DOUBLE_MODES = ("image", "geometric")
#: A blob is a ball if its mass over the ball's expected mass is in this range: blur and
#: the detection threshold take up to about 10 % of a small ball's mass; a blob heavier by
#: more than 15 % holds part of the other ball (measured in tests/test_double_pendulum.py).
_MASS_RANGE = (0.75, 1.15)


@dataclass(frozen=True)
class DoubleCameraParameters:
    """The camera of :class:`camera.config.CameraParameters` over two ball planes.

    Attributes
    ----------
    camera : CameraParameters
        The camera; its ``l`` and ``camera_height`` are replaced by the planes below.
    l_1, l_2 : float
        Rod lengths of the lower and upper link [m]; the ball planes are ``Z = l_1`` and
        ``Z = l_1 + l_2``.
    camera_height : float
        Height of the camera centre above the upper ball's plane [m] (0.6 m: the upper
        ball is seen as the single pendulum's ball, 0.5 mm per px).
    centre_X : float
        Offset of the camera centre along ``X0`` [m] (:class:`camera.geometry.CameraGeometry`);
        image mode needs the camera aside (0.06 m), the geometric mode does not.
    """

    camera: CameraParameters = CameraParameters(mode="geometric")
    l_1: float = 0.5
    l_2: float = 0.5
    camera_height: float = 0.6
    centre_X: float = 0.0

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
    detector : TwoBallDetector, optional
        Image mode: the planes' models measure through it.

    Attributes
    ----------
    psi, vartheta, psi_2, vartheta_2 : float
        Latest visible measured angles [rad].
    """

    def __init__(
        self,
        lower: CameraModel,
        upper: CameraModel,
        l_2: float,
        detector: TwoBallDetector | None = None,
    ) -> None:
        if lower.period != upper.period or lower.latency != upper.latency:
            raise ValueError("both ball planes need the same period and latency")
        self.lower, self.upper, self.l_2 = lower, upper, float(l_2)
        self.detector = detector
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
        if self.detector is not None:
            self.detector.balls = (lower_ball, upper_ball)
        lower.step(t, h, *lower_ball, x, y)
        upper.step(t, h, *upper_ball, x, y)
        self.psi, self.vartheta = lower.psi, lower.vartheta
        X_1, Y_1 = lower.mapping(lower.u, lower.v)  # (5.3)/(5.4), lower plane
        X_2, Y_2 = upper.mapping(upper.u, upper.v)  # (5.3)/(5.4), upper plane
        self.psi_2, self.vartheta_2 = angles_from_positions(X_2, Y_2, X_1, Y_1, self.l_2)


class TwoBallDetector:
    """Renders both balls into one frame per sample and tells them apart by size (image mode).

    :meth:`measure_lower` and :meth:`measure_upper` are the two planes' measurements
    (:class:`camera.model.CameraModel` ``measure``); the first call of a sample renders
    and detects, the second reads the result.

    Parameters
    ----------
    geometry : CameraGeometry
        The true camera (either plane's: one camera).
    sensor : ImageSensor
    ball_radius : float
        [m].
    seed : int
        Seed of the frames' noise offsets, drawn by sample index.

    Attributes
    ----------
    balls : tuple
        ``((X_1, Y_1, Z_1), (X_2, Y_2, Z_2))`` in frame 0 [m], set before each step.
    swaps : int
        Frames whose assignment by size tracking contradicted (both measurements held).
    on_swap : callable or None
        Called with the sample index of each such frame.
    """

    def __init__(
        self, geometry: CameraGeometry, sensor: ImageSensor, ball_radius: float, seed: int
    ):
        self.geometry, self.sensor, self.ball_radius = geometry, sensor, ball_radius
        self.seed = int(seed)
        self.balls = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.swaps = 0
        self.on_swap = None
        self._k = -1
        self._found: list = [None, None]
        self._last: list = [None, None]
        self._weights = np.empty((geometry.height, geometry.width), np.uint8)

    def measure_lower(self, k: int, *_ball) -> tuple[float, float] | None:
        """Lower ball centre ``(u, v)`` [px] of sample ``k``, None if not found."""
        return self._detect(k)[0]

    def measure_upper(self, k: int, *_ball) -> tuple[float, float] | None:
        """Upper ball centre ``(u, v)`` [px] of sample ``k``, None if not found."""
        return self._detect(k)[1]

    def _detect(self, k: int) -> list:
        if k == self._k:
            return self._found
        self._k = k
        geometry, sensor = self.geometry, self.sensor
        discs, masses = [], []
        for X, Y, Z in self.balls:
            u, v, depth = geometry.project(X, Y, Z)
            radius = geometry.focal_px * self.ball_radius / depth
            discs.append((u, v, radius, BALL_LEVEL))
            masses.append(sensor.expected_mass(radius))
        # the nearer (upper) ball drawn last, over the lower one where they overlap
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(3, k)))
        offset = tuple(int(o) for o in rng.integers(0, NOISE_OFFSETS, 2))
        frame = sensor.render_frame(offset, discs=discs)
        found = [None, None]
        for cu, cv, mass in _blobs(frame, self._weights):
            ratios = [abs(math.log(mass / expected)) for expected in masses]
            ball = 0 if ratios[0] < ratios[1] else 1
            low, high = _MASS_RANGE
            if low <= mass / masses[ball] <= high and found[ball] is None:
                found[ball] = (cu, cv)
            else:  # a merged blob, or a second blob of one size: not to be trusted
                found[ball] = False
        found = [centre or None for centre in found]
        if self._swapped(found):
            self.swaps += 1
            if self.on_swap is not None:
                self.on_swap(k)
            found = [None, None]
        for ball, centre in enumerate(found):
            if centre is not None:
                self._last[ball] = centre
        self._found = found
        return found

    def _swapped(self, found: list) -> bool:
        """Whether both balls sit nearer to the other's last detection than to their own."""
        if None in found or None in self._last:
            return False

        def distance(a, b):
            return math.hypot(a[0] - b[0], a[1] - b[1])

        own = distance(found[0], self._last[0]) + distance(found[1], self._last[1])
        crossed = distance(found[0], self._last[1]) + distance(found[1], self._last[0])
        return crossed < own


def _blobs(frame: np.ndarray, weights: np.ndarray) -> list[tuple[float, float, float]]:
    """``(u, v, mass)`` of each connected bright region of ``frame``: the intensity-weighted
    centroid of ``max(I - DETECTION_LEVEL, 0)`` over the region [px, px, weight]."""
    cv2.subtract(frame, DETECTION_LEVEL, dst=weights)
    count, labels, stats, _ = cv2.connectedComponentsWithStats((weights > 0).view(np.uint8))
    blobs = []
    for label in range(1, count):
        x0, y0, width, height = (int(value) for value in stats[label, :4])
        region = weights[y0 : y0 + height, x0 : x0 + width].astype(np.float64)
        region[labels[y0 : y0 + height, x0 : x0 + width] != label] = 0.0
        moments = cv2.moments(region)
        mass = moments["m00"]
        if mass > 0.0:
            blobs.append((x0 + moments["m10"] / mass, y0 + moments["m01"] / mass, mass))
    return blobs


def build_double_camera(
    parameters: DoubleCameraParameters, start_time: float = 0.0
) -> tuple[DoubleCameraModel, Calibration, Calibration]:
    """Calibrate both ball planes (5.1) and return the two-ball camera.

    Returns
    -------
    model : DoubleCameraModel
        In image mode with its :class:`TwoBallDetector` as ``model.detector``.
    lower, upper : Calibration
        The calibration of each plane.
    """
    planes = parameters.planes()
    geometries = [
        CameraGeometry(
            plane.width,
            plane.height,
            plane.focal_px,
            plane.camera_height,
            plane.l,
            plane.theta,
            plane.gamma,
            plane.k1,
            parameters.centre_X,
        )  # fmt: skip
        for plane in planes
    ]
    detector = None
    measures = (None, None)
    if parameters.camera.mode == "image":
        camera = parameters.camera
        detector = TwoBallDetector(
            geometries[1], planes[1].sensor(), camera.ball_radius, camera.seed
        )
        measures = (detector.measure_lower, detector.measure_upper)
    # the planes' own models run in geometric mode: image mode only replaces their measure
    lower, lower_calibration = build_camera(
        replace(planes[0], mode="geometric"), start_time, geometries[0], measures[0]
    )
    upper, upper_calibration = build_camera(
        replace(planes[1], mode="geometric"), start_time, geometries[1], measures[1]
    )
    model = DoubleCameraModel(lower, upper, parameters.l_2, detector)
    return model, lower_calibration, upper_calibration
