"""Pin-hole camera above the table, the inverse mapping (5.3)/(5.4) and angles from positions.

Frames (thesis 3.2.2): frame 0 is the gravity frame with its origin at the pivot of the
centred cart; the table (frame 1) is inclined by ``alpha``, ``beta`` (3.17). The camera's
centre is ``camera_height`` above the ball plane ``Z = l`` on the vertical through the
origin; its body is rotated by ``Rotate(Y0, theta) Rotate(X, gamma)`` (the convention of
(3.17), applied to the camera inclinations theta, gamma). Untilted, the image axes are
``u`` along ``+X0`` and ``v`` along ``-Y0`` (a top view with ``Y`` pointing up in the
image) and the optical axis points down (``-Z0``). Pixel centres are at integer
coordinates (OpenCV's convention), so the principal point of a ``640 x 480`` sensor is
``(319.5, 239.5)``. A one-term radial distortion ``k1`` models the lens.
"""

from __future__ import annotations

import math

import numpy as np


def rotation_table(alpha: float, beta: float) -> np.ndarray:
    """Rotation ``01R`` from the table frame 1 to the gravity frame 0, (3.17).

    Parameters
    ----------
    alpha, beta : float
        Table inclinations [rad] about ``Y0`` and ``X1``.

    Returns
    -------
    numpy.ndarray, shape (3, 3)

    Notes
    -----
    The printed (3.17) has ``cos(alpha)`` as element (3, 3); the product of its two
    rotations is ``cos(alpha) cos(beta)`` (the thesis's (3.18) uses only the first two
    columns, so the typo does not matter there; the table normal, column 3, needs it).
    """
    ca, sa, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
    return np.array([[ca, sa * sb, sa * cb], [0.0, cb, -sb], [-sa, ca * sb, ca * cb]])  # (3.17)


class CameraGeometry:
    """Intrinsics and pose of the pin-hole camera; projects frame-0 points to pixels.

    Parameters
    ----------
    width, height : int
        Sensor size [px].
    focal_px : float
        Focal length [px].
    camera_height : float
        Height of the camera centre above the ball plane [m].
    l : float
        Pendulum length [m]; the ball plane (ball of the upright pendulum on the centred
        cart of a level table) is ``Z0 = l``.
    theta, gamma : float
        Camera inclinations [rad] (thesis notation, 3.2.2).
    k1 : float
        Radial distortion coefficient on normalised image coordinates [1].
    centre_X : float
        Horizontal offset of the camera centre along ``X0`` [m] (0: above the origin).  The
        double pendulum's camera sits aside so that its two balls, one above the other,
        are not on one line of sight.
    """

    __slots__ = (
        "width",
        "height",
        "focal_px",
        "camera_height",
        "l",
        "theta",
        "gamma",
        "k1",
        "c_u",
        "c_v",
        "centre_Z",
        "centre_X",
        "_r",
    )

    def __init__(
        self,
        width: int = 640,
        height: int = 480,
        focal_px: float = 1200.0,
        camera_height: float = 0.6,
        l: float = 0.5,
        theta: float = 0.0,
        gamma: float = 0.0,
        k1: float = 0.0,
        centre_X: float = 0.0,
    ) -> None:
        if width < 16 or height < 16 or focal_px <= 0.0 or camera_height <= 0.0 or l <= 0.0:
            raise ValueError("camera size, focal length, height and l must be positive")
        self.width, self.height = int(width), int(height)
        self.focal_px, self.camera_height, self.l = float(focal_px), float(camera_height), l
        self.theta, self.gamma, self.k1 = float(theta), float(gamma), float(k1)
        self.c_u, self.c_v = (self.width - 1) / 2.0, (self.height - 1) / 2.0
        self.centre_Z = l + camera_height
        self.centre_X = float(centre_X)
        body = rotation_table(theta, gamma) @ np.diag([1.0, -1.0, -1.0])  # camera axes in 0
        # Rows of body^T as nine floats: the hot path multiplies plain floats (faster than
        # NumPy on 3-vectors).
        self._r = tuple(float(value) for value in body.T.ravel())

    @property
    def metres_per_px(self) -> float:
        """Size of one pixel in the ball plane at the image centre [m]."""
        return self.camera_height / self.focal_px

    def project(self, X: float, Y: float, Z: float) -> tuple[float, float, float]:
        """Project one frame-0 point (plain floats, the per-sample path).

        Returns
        -------
        u, v : float
            Image coordinates [px], distortion included.
        depth : float
            Distance along the optical axis [m] (for the apparent size of the ball).
        """
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = self._r
        dZ = Z - self.centre_Z
        X = X - self.centre_X  # exact for the centred camera (X - 0.0 is X)
        x_c = r00 * X + r01 * Y + r02 * dZ
        y_c = r10 * X + r11 * Y + r12 * dZ
        depth = r20 * X + r21 * Y + r22 * dZ
        x_n, y_n = x_c / depth, y_c / depth
        scale = self.focal_px * (1.0 + self.k1 * (x_n * x_n + y_n * y_n))
        return self.c_u + scale * x_n, self.c_v + scale * y_n, depth

    def project_points(self, points: np.ndarray) -> np.ndarray:
        """Project many frame-0 points.

        Parameters
        ----------
        points : numpy.ndarray, shape (n, 3)
            Points in frame 0 [m].

        Returns
        -------
        numpy.ndarray, shape (n, 2)
            Image coordinates ``(u, v)`` [px].
        """
        body_t = np.array(self._r).reshape(3, 3)
        camera = (points - np.array([self.centre_X, 0.0, self.centre_Z])) @ body_t.T
        normalised = camera[:, :2] / camera[:, 2:3]
        radius2 = np.sum(normalised**2, axis=1, keepdims=True)
        pixels = self.focal_px * (1.0 + self.k1 * radius2) * normalised
        return pixels + np.array([self.c_u, self.c_v])

    def in_image(self, u: float, v: float) -> bool:
        """Whether pixel coordinates lie on the sensor."""
        return -0.5 <= u <= self.width - 0.5 and -0.5 <= v <= self.height - 0.5


class InverseMapping:
    """The 8-parameter inverse pin-hole mapping (5.3)/(5.4) at ball height (Z const).

    ``X = (N_XU U + N_XV V + N_X) / (D_U U + D_V V + 1)`` and
    ``Y = (N_YU U + N_YV V + N_Y) / (D_U U + D_V V + 1)``.

    Parameters
    ----------
    parameters : sequence of float, length 8
        ``(N_XU, N_XV, N_X, N_YU, N_YV, N_Y, D_U, D_V)``, i.e. the first eight entries of
        the row-major homography ``U, V -> X, Y`` normalised to ``H[2, 2] = 1``.
    """

    __slots__ = ("parameters",)

    NAMES = ("N_XU", "N_XV", "N_X", "N_YU", "N_YV", "N_Y", "D_U", "D_V")

    def __init__(self, parameters) -> None:
        values = tuple(float(value) for value in parameters)
        if len(values) != 8 or not all(math.isfinite(value) for value in values):
            raise ValueError(f"the inverse mapping needs 8 finite parameters, got {values}")
        self.parameters = values

    @classmethod
    def from_homography(cls, homography: np.ndarray) -> InverseMapping:
        """Build from a 3x3 homography ``(U, V, 1) -> (X, Y, 1)`` (any scale)."""
        matrix = np.asarray(homography, dtype=float)
        if matrix.shape != (3, 3) or matrix[2, 2] == 0.0:
            raise ValueError("expected a 3x3 homography with H[2, 2] != 0")
        return cls((matrix / matrix[2, 2]).ravel()[:8])

    def homography(self) -> np.ndarray:
        """The mapping as a 3x3 matrix, shape (3, 3)."""
        return np.array([*self.parameters, 1.0]).reshape(3, 3)

    def __call__(self, U: float, V: float) -> tuple[float, float]:
        """Map image coordinates [px] to ``(X, Y)`` [m] at ball height, (5.3)/(5.4)."""
        N_XU, N_XV, N_X, N_YU, N_YV, N_Y, D_U, D_V = self.parameters
        denominator = D_U * U + D_V * V + 1.0
        return (N_XU * U + N_XV * V + N_X) / denominator, (N_YU * U + N_YV * V + N_Y) / denominator

    def map_points(self, U: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised (5.3)/(5.4): arrays of image coordinates, shape (n,), to metres."""
        N_XU, N_XV, N_X, N_YU, N_YV, N_Y, D_U, D_V = self.parameters
        denominator = D_U * U + D_V * V + 1.0
        return (N_XU * U + N_XV * V + N_X) / denominator, (N_YU * U + N_YV * V + N_Y) / denominator


def angles_from_positions(
    X_B: float, Y_B: float, x: float, y: float, l: float
) -> tuple[float, float]:
    """Pendulum angles from ball and cart positions (chapter 2, [Bro06]).

    Solves ``Y_B - y = l sin(vartheta)`` and ``X_B - x = l cos(vartheta) sin(psi)``;
    arguments outside ``[-1, 1]`` (a ball further than ``l`` from the pivot) are clipped.

    Returns
    -------
    psi, vartheta : float
        [rad].
    """
    sin_vartheta = min(1.0, max(-1.0, (Y_B - y) / l))
    vartheta = math.asin(sin_vartheta)
    sin_psi = min(1.0, max(-1.0, (X_B - x) / (l * math.cos(vartheta))))
    return math.asin(sin_psi), vartheta
