"""Grey-level frames of the ball rendered with OpenCV and the ball detected in them.

The sensor: 8-bit grey levels, a bright ball (``BALL_LEVEL``) on a dark background
(``BACKGROUND_LEVEL``), drawn anti-aliased at 1/16 px (``cv2`` ``shift`` = 4), blurred by a
Gaussian of ``blur_px`` (defocus) and disturbed by additive Gaussian grey-level noise of
standard deviation ``noise_grey``. The noise of a frame is a window of a noise field
precomputed once from the seed, at an offset drawn per frame; its pixels are indexed by
absolute image position, so a region of interest and the full frame of the same sample
carry the same noise.

Detection is an intensity-weighted centroid of ``max(I - DETECTION_LEVEL, 0)``
(``cv2.subtract`` then ``cv2.moments``): the weights vary continuously with the ball's
position, which gives sub-pixel accuracy.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

BACKGROUND_LEVEL = 40
BALL_LEVEL = 220
#: Half-way between background and ball: the centroid weights are ``I - DETECTION_LEVEL``.
DETECTION_LEVEL = (BACKGROUND_LEVEL + BALL_LEVEL) // 2
SHIFT_BITS = 4  # cv2 drawing with 4 fractional bits: positions quantised to 1/16 px
SUBPIXEL = 1 << SHIFT_BITS
#: Largest offset of the noise window in the noise field [px] (65536 distinct frames).
NOISE_OFFSETS = 256


class ImageSensor:
    """Renders ball frames (whole or a region of interest) and finds the ball in them.

    Parameters
    ----------
    width, height : int
        Sensor size [px].
    noise_grey : float
        Standard deviation of the additive grey-level noise [grey levels of 255].
    blur_px : float
        Standard deviation of the Gaussian blur [px]; 0 disables it.
    roi_size : int
        Side of the square region of interest [px]; must exceed the ball's diameter.
    seed : int
        Seed of the noise field.
    """

    def __init__(
        self,
        width: int = 640,
        height: int = 480,
        noise_grey: float = 2.0,
        blur_px: float = 1.0,
        roi_size: int = 64,
        seed: int = 1,
    ) -> None:
        if noise_grey < 0.0 or blur_px < 0.0 or roi_size < 8:
            raise ValueError("noise and blur must be >= 0 and the ROI at least 8 px")
        self.width, self.height, self.roi_size = int(width), int(height), int(roi_size)
        self.blur_px = float(blur_px)
        # Truncated at 2 sigma (95 % of the weight): half the cost of the 3-sigma 7x7 kernel.
        kernel = 2 * int(np.ceil(2.0 * blur_px)) + 1 if blur_px > 0.0 else 1
        self.blur_kernel = (kernel, kernel)
        #: How far blur and anti-aliasing spread the ball beyond its radius [px].
        self.spread_px = kernel // 2 + 1
        field = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(0,))).normal(
            0.0, noise_grey, (self.height + NOISE_OFFSETS, self.width + NOISE_OFFSETS)
        )
        field = np.rint(field)
        # Saturating cv2.add of the positive and cv2.subtract of the negative part: signed
        # noise on uint8 frames in two calls, without a wider intermediate image.
        self._noise_up = np.clip(field, 0, 255).astype(np.uint8)
        self._noise_down = np.clip(-field, 0, 255).astype(np.uint8)
        self.roi = np.empty((self.roi_size, self.roi_size), np.uint8)
        self._roi_scratch = np.empty_like(self.roi)
        self.frame = np.empty((self.height, self.width), np.uint8)
        self._frame_scratch = np.empty_like(self.frame)

    # -- rendering ----------------------------------------------------------------------
    def _finish(self, image: np.ndarray, scratch: np.ndarray, x0: int, y0: int, offset) -> None:
        """Blur ``image`` into ``scratch``, then add the frame's noise there."""
        rows, columns = image.shape
        if self.blur_px > 0.0:
            cv2.GaussianBlur(image, self.blur_kernel, self.blur_px, dst=scratch)
        else:
            scratch[:] = image
        oy, ox = offset[0] + y0, offset[1] + x0
        cv2.add(scratch, self._noise_up[oy : oy + rows, ox : ox + columns], dst=scratch)
        cv2.subtract(scratch, self._noise_down[oy : oy + rows, ox : ox + columns], dst=scratch)

    def render_ball(
        self, u: float, v: float, radius_px: float, x0: int, y0: int, offset
    ) -> np.ndarray:
        """Render the ROI whose top-left pixel is ``(x0, y0)``; returns the ROI (a buffer).

        Parameters
        ----------
        u, v : float
            Ball centre [px], full-image coordinates.
        radius_px : float
            Apparent ball radius [px].
        x0, y0 : int
            Top-left pixel of the ROI; the ROI must lie on the sensor.
        offset : tuple of int
            Offset ``(row, column)`` of this frame's noise window, each in
            ``[0, NOISE_OFFSETS)``.
        """
        image = self._roi_scratch
        image.fill(BACKGROUND_LEVEL)
        centre = (round((u - x0) * SUBPIXEL), round((v - y0) * SUBPIXEL))
        cv2.circle(
            image, centre, round(radius_px * SUBPIXEL), BALL_LEVEL, -1, cv2.LINE_AA, SHIFT_BITS
        )
        self._finish(image, self.roi, x0, y0, offset)
        return self.roi

    def render_frame(
        self, offset, discs=(), polygons=(), background: int = BACKGROUND_LEVEL
    ) -> np.ndarray:
        """Render a full frame of filled discs and polygons; returns the frame (a buffer).

        Parameters
        ----------
        offset : tuple of int
            Noise window offset, see :meth:`render_ball`.
        discs : iterable of tuple
            ``(u, v, radius_px, level)`` [px, px, px, grey level]: balls.
        polygons : iterable of tuple
            ``(points, level)`` with ``points`` of shape (n, 2) [px]: projected circles of
            the calibration pattern.
        background : int
            Grey level of the background.
        """
        image = self._frame_scratch
        image.fill(background)
        for u, v, radius_px, level in discs:
            centre = (round(u * SUBPIXEL), round(v * SUBPIXEL))
            radius = round(radius_px * SUBPIXEL)
            cv2.circle(image, centre, radius, level, -1, cv2.LINE_AA, SHIFT_BITS)
        for points, level in polygons:
            fixed_point = np.rint(np.asarray(points) * SUBPIXEL).astype(np.int32)
            cv2.fillPoly(image, [fixed_point], level, cv2.LINE_AA, SHIFT_BITS)
        self._finish(image, self.frame, 0, 0, offset)
        return self.frame

    # -- detection ----------------------------------------------------------------------
    def centroid(self, image: np.ndarray) -> tuple[float, float, float]:
        """Intensity-weighted centroid of the bright blob in ``image``.

        Returns
        -------
        u, v : float
            Centroid [px] in the coordinates of ``image`` (nan if nothing is bright).
        mass : float
            Sum of the weights ``max(I - DETECTION_LEVEL, 0)``.
        """
        weights = self._weights(image)
        cv2.subtract(image, DETECTION_LEVEL, dst=weights)
        moments = cv2.moments(weights)
        mass = moments["m00"]
        if mass <= 0.0:
            return float("nan"), float("nan"), 0.0
        return moments["m10"] / mass, moments["m01"] / mass, mass

    def _weights(self, image: np.ndarray) -> np.ndarray:
        # The scratch buffer of the image's size (ROI or frame): no allocation per sample.
        if image.shape == self._roi_scratch.shape:
            return self._roi_scratch
        if image.shape == self._frame_scratch.shape:
            return self._frame_scratch
        return np.empty_like(image)

    def expected_mass(self, radius_px: float) -> float:
        """Centroid mass of a fully visible ball of ``radius_px`` [px] (noise-free)."""
        return math.pi * radius_px * radius_px * (BALL_LEVEL - DETECTION_LEVEL)


def order_grid(centres: np.ndarray, rows: int, columns: int) -> np.ndarray:
    """Order blob centres of a slightly rotated grid row by row (top row first).

    Parameters
    ----------
    centres : numpy.ndarray, shape (rows * columns, 2)
        Unordered ``(u, v)`` [px].

    Returns
    -------
    numpy.ndarray, shape (rows * columns, 2)
        Rows of increasing ``v``, each of increasing ``u``.
    """
    by_v = centres[np.argsort(centres[:, 1])]
    ordered = [row[np.argsort(row[:, 0])] for row in by_v.reshape(rows, columns, 2)]
    return np.concatenate(ordered)


def detect_pattern(
    sensor: ImageSensor, frame: np.ndarray, rows: int, columns: int, window_px: int
) -> np.ndarray:
    """Find the centres of the dark circles of the calibration pattern in ``frame``.

    Coarse centres from ``cv2.connectedComponentsWithStats`` of the thresholded inverted
    frame, then each refined by :meth:`ImageSensor.centroid` in a ``window_px`` square.

    Returns
    -------
    numpy.ndarray, shape (rows * columns, 2)
        Sub-pixel ``(u, v)`` [px], ordered by :func:`order_grid`.

    Raises
    ------
    ValueError
        If not exactly ``rows * columns`` circles are found.
    """
    inverted = cv2.bitwise_not(frame)
    _, binary = cv2.threshold(inverted, DETECTION_LEVEL, 255, cv2.THRESH_BINARY)
    count, _, stats, coarse = cv2.connectedComponentsWithStats(binary)
    blobs = coarse[1:][stats[1:, cv2.CC_STAT_AREA] >= 10]
    if len(blobs) != rows * columns:
        raise ValueError(f"found {len(blobs)} pattern circles, expected {rows * columns}")
    half = window_px // 2
    refined = []
    for u, v in blobs:
        x0 = int(round(u)) - half
        y0 = int(round(v)) - half
        if x0 < 0 or y0 < 0 or x0 + window_px > frame.shape[1] or y0 + window_px > frame.shape[0]:
            raise ValueError("a pattern circle lies at the border of the image")
        window = np.ascontiguousarray(inverted[y0 : y0 + window_px, x0 : x0 + window_px])
        cu, cv, _ = sensor.centroid(window)
        refined.append((x0 + cu, y0 + cv))
    return order_grid(np.array(refined), rows, columns)
