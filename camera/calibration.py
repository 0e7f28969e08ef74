"""Camera calibration of thesis 5.1 on rendered frames (NumPy and OpenCV only).

Procedure (5.1, steps 1-4): the cart is centred; the 7x7 circle pattern of +-7.5 cm at
2.5 cm pitch lies on the cart case at ball level, parallel to the table (so inclined by
alpha, beta, (3.17)); its circle centres ``u_i, v_i`` are detected in a rendered frame; the
ball is imaged once with the pendulum perpendicular to the table (``u_p, v_p``) and once
parallel to gravity (``u_b, v_b``); the translation (5.6)/(5.7) ``U_i = u_i - u_p + u_b``
moves the pattern so that its middle circle sits where the gravity-upright ball is seen;
the 8 unknowns of (5.3)/(5.4) are fitted to ``(U_i, V_i) -> (X_i, Y_i)``.

The fit here is ``cv2.findHomography`` with all points (method 0): a linear DLT followed by
Levenberg-Marquardt on the squared errors in ``X, Y``, which is the thesis's non-linear
least-squares problem. It runs on OpenCV's baseline code, not on the SIMD kernels OpenCV
dispatches to by CPU, so that it gives the same bits on every x86-64 machine.
:func:`camera.fit.fit_inverse_mapping` solves the same problem with
``scipy.optimize.least_squares`` for the ``cosim calibrate`` report and the tests; the FMU
uses this module because it may not import SciPy.

The pattern's circles carry a seeded print error (``pattern_error``, standard deviation of
each coordinate): with the lens distortion ``k1`` it is what limits the calibration to
errors of the order of Table 5.1 (see docs/camera.md).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import cv2
import numpy as np

from pendulum3d.camera.geometry import CameraGeometry, InverseMapping, rotation_table
from pendulum3d.camera.vision import BACKGROUND_LEVEL, BALL_LEVEL, ImageSensor, detect_pattern

PATTERN_ROWS = PATTERN_COLUMNS = 7  # Figure 5.2: 49 circles
PATTERN_PITCH = 0.025  # [m], 5.1: +-7.5 cm in 7 steps
PATTERN_CIRCLE_RADIUS = 0.005  # [m], our choice (the thesis gives no size)
PAPER_LEVEL = BALL_LEVEL  # white paper, dark circles
INK_LEVEL = BACKGROUND_LEVEL
_CIRCLE_POLYGON_POINTS = 64
#: Noise-window offsets of the calibration frames (fixed, distinct from ball samples).
_PATTERN_OFFSET, _PERPENDICULAR_OFFSET, _GRAVITY_OFFSET = (17, 29), (101, 5), (63, 211)
#: ``cv2.setUseOptimized`` is process-wide: one fit at a time switches it off and back.
_BASELINE_CODE = threading.Lock()


def find_homography(source: np.ndarray, target: np.ndarray) -> np.ndarray | None:
    """``cv2.findHomography`` with all points (method 0) on OpenCV's baseline code.

    OpenCV chooses its kernels by CPU (``OPENCV_CPU_DISABLE`` emulates an older one), and
    the DLT and Levenberg-Marquardt steps of the fit round differently with AVX2 and FMA3
    than without: the tilted scenario's ``H[1, 2]`` is 0.10969298522574938 with them and
    0.10969298522566437 with AVX alone or with only the baseline. With
    ``cv2.setUseOptimized(False)`` (which also turns off IPP) the fit takes the baseline
    path on every CPU, at no cost that matters: it runs once per calibration.

    Parameters
    ----------
    source, target : numpy.ndarray, shape (n, 2)
        Corresponding points, ``n >= 4``.

    Returns
    -------
    numpy.ndarray, shape (3, 3), or None
        The homography from ``source`` to ``target``, ``None`` where OpenCV finds none.
    """
    with _BASELINE_CODE:
        optimized = cv2.useOptimized()
        cv2.setUseOptimized(False)
        try:
            homography, _ = cv2.findHomography(source, target, 0)
        finally:
            cv2.setUseOptimized(optimized)
    return homography


def pattern_coordinates() -> tuple[np.ndarray, np.ndarray]:
    """Nominal circle centres in the pattern's frame, in the order of Table 5.1.

    Returns
    -------
    X, Y : numpy.ndarray, shape (49,)
        [m]; row by row from ``Y = +0.075``, ``X`` increasing within a row.
    """
    # Rounded to 0.1 mm so the printed table shows -0.075, not -0.07500000000000001.
    steps = np.round((np.arange(PATTERN_COLUMNS) - PATTERN_COLUMNS // 2) * PATTERN_PITCH, 4)
    Y, X = np.meshgrid(-steps, steps, indexing="ij")
    return X.ravel(), Y.ravel()


@dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate` (all arrays shape (49,) unless stated).

    Attributes
    ----------
    X, Y : numpy.ndarray
        Nominal pattern coordinates [m] (the "measured data" of Table 5.1).
    u, v : numpy.ndarray
        Detected circle centres [px].
    u_p, v_p, u_b, v_b : float
        Ball seen perpendicular to the table and parallel to gravity [px], (5.6)/(5.7).
    U, V : numpy.ndarray
        Translated coordinates (5.6)/(5.7) [px].
    mapping : InverseMapping
        Fitted (5.3)/(5.4).
    """

    X: np.ndarray
    Y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    u_p: float
    v_p: float
    u_b: float
    v_b: float
    U: np.ndarray
    V: np.ndarray
    mapping: InverseMapping

    def estimates(self, mapping: InverseMapping | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Estimated ``X-hat, Y-hat`` [m] of the pattern through ``mapping`` (default own)."""
        return (mapping or self.mapping).map_points(self.U, self.V)

    def mse(self, mapping: InverseMapping | None = None) -> tuple[float, float]:
        """Mean square errors of ``X`` and ``Y`` [m^2] as in Table 5.1."""
        X_hat, Y_hat = self.estimates(mapping)
        return float(np.mean((X_hat - self.X) ** 2)), float(np.mean((Y_hat - self.Y) ** 2))


def _ball_position(l: float, table: np.ndarray, perpendicular: bool) -> np.ndarray:
    """Ball of the centred cart: along the table normal, or straight up (gravity)."""
    return l * table[:, 2] if perpendicular else np.array([0.0, 0.0, l])


def _detect_ball(
    geometry: CameraGeometry, sensor: ImageSensor, ball_radius: float, ball, offset
) -> tuple[float, float]:
    u, v, depth = geometry.project(*ball)
    radius = geometry.focal_px * ball_radius / depth
    frame = sensor.render_frame(offset, discs=[(u, v, radius, BALL_LEVEL)])
    cu, cv, mass = sensor.centroid(frame)
    if not mass > 0.0:
        raise ValueError("the calibration ball is not in the field of view")
    return cu, cv


def calibrate(
    geometry: CameraGeometry,
    sensor: ImageSensor,
    *,
    alpha: float = 0.0,
    beta: float = 0.0,
    ball_radius: float = 0.0075,
    pattern_error: float = 0.0,
    seed: int = 1,
    translate: bool = True,
) -> Calibration:
    """Run the calibration of 5.1 on frames rendered by ``sensor`` through ``geometry``.

    Parameters
    ----------
    geometry : CameraGeometry
        The true camera (unknown to the fit).
    sensor : ImageSensor
        Renders the frames and detects the centres.
    alpha, beta : float
        Table inclinations [rad] (the pattern lies on the cart case, parallel to the table).
    ball_radius : float
        [m].
    pattern_error : float
        Standard deviation of the printed circle positions, each coordinate [m].
    seed : int
        Seed of the print error.
    translate : bool
        Apply the translation (5.6)/(5.7). Without it (the calibration of [Bro06], which
        assumes the optical axis parallel to gravity) the pendulum perpendicular to an
        inclined table reads zero instead of the pendulum parallel to gravity.

    Returns
    -------
    Calibration
    """
    l = geometry.l
    table = rotation_table(alpha, beta)
    X, Y = pattern_coordinates()
    printed = np.column_stack([X, Y]) + np.random.default_rng(
        np.random.SeedSequence(int(seed), spawn_key=(1,))
    ).normal(0.0, pattern_error, (X.size, 2))
    # Circle outlines in the table frame at ball level, then to frame 0 (3.17).
    phi = np.linspace(0.0, 2.0 * np.pi, _CIRCLE_POLYGON_POINTS, endpoint=False)
    outline = PATTERN_CIRCLE_RADIUS * np.column_stack([np.cos(phi), np.sin(phi)])
    polygons = []
    for centre in printed:
        points = np.column_stack([centre + outline, np.full(phi.size, l)]) @ table.T
        polygons.append((geometry.project_points(points), INK_LEVEL))
    frame = sensor.render_frame(_PATTERN_OFFSET, polygons=polygons, background=PAPER_LEVEL)
    window = 2 * round(PATTERN_CIRCLE_RADIUS / geometry.metres_per_px + 3 * sensor.spread_px)
    centres = detect_pattern(sensor, frame, PATTERN_ROWS, PATTERN_COLUMNS, window)
    u, v = centres[:, 0], centres[:, 1]
    u_p, v_p = _detect_ball(
        geometry, sensor, ball_radius, _ball_position(l, table, True), _PERPENDICULAR_OFFSET
    )
    u_b, v_b = _detect_ball(
        geometry, sensor, ball_radius, _ball_position(l, table, False), _GRAVITY_OFFSET
    )
    if not translate:
        u_b, v_b = u_p, v_p
    U = u - u_p + u_b  # (5.6)
    V = v - v_p + v_b  # (5.7)
    homography = find_homography(np.column_stack([U, V]), np.column_stack([X, Y]))
    if homography is None:
        raise ValueError("cv2.findHomography found no mapping for the pattern")
    mapping = InverseMapping.from_homography(homography)
    return Calibration(X, Y, u, v, u_p, v_p, u_b, v_b, U, V, mapping)
