"""The non-linear least-squares fit of the 8 unknowns of (5.3)/(5.4) with SciPy (thesis 5.1).

Used by ``cosim calibrate`` and the tests to cross-check the ``cv2.findHomography`` fit of
:mod:`camera.calibration` (the FMU cannot import SciPy).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from pendulum3d.camera.geometry import InverseMapping


def fit_inverse_mapping(
    U: np.ndarray,
    V: np.ndarray,
    X: np.ndarray,
    Y: np.ndarray,
    initial: InverseMapping | None = None,
) -> InverseMapping:
    """Minimise the squared differences of measured and estimated ``X, Y`` (5.1).

    Parameters
    ----------
    U, V : numpy.ndarray, shape (n,)
        Translated image coordinates (5.6)/(5.7) [px], ``n >= 4``.
    X, Y : numpy.ndarray, shape (n,)
        Pattern coordinates [m].
    initial : InverseMapping, optional
        Initial guess; default the affine map of the linear least-squares fit.

    Returns
    -------
    InverseMapping
    """
    U, V, X, Y = (np.asarray(array, dtype=float) for array in (U, V, X, Y))
    if not U.shape == V.shape == X.shape == Y.shape or U.size < 4:
        raise ValueError("U, V, X, Y must be 1-D arrays of the same length >= 4")
    if initial is None:
        design = np.column_stack([U, V, np.ones_like(U)])
        row_x = np.linalg.lstsq(design, X, rcond=None)[0]
        row_y = np.linalg.lstsq(design, Y, rcond=None)[0]
        start = np.concatenate([row_x, row_y, [0.0, 0.0]])
    else:
        start = np.array(initial.parameters)
    # Scale the pixel coordinates to about +-1 so the 8 unknowns are of similar size.
    centre_u, centre_v = U.mean(), V.mean()
    scale = max(np.ptp(U), np.ptp(V)) / 2.0
    normalise = np.array([[scale, 0.0, centre_u], [0.0, scale, centre_v], [0.0, 0.0, 1.0]])
    to_normalised = np.array([*start, 1.0]).reshape(3, 3) @ normalise
    u_n, v_n = (U - centre_u) / scale, (V - centre_v) / scale

    def residuals(p: np.ndarray) -> np.ndarray:
        denominator = p[6] * u_n + p[7] * v_n + 1.0
        X_hat = (p[0] * u_n + p[1] * v_n + p[2]) / denominator  # (5.3)
        Y_hat = (p[3] * u_n + p[4] * v_n + p[5]) / denominator  # (5.4)
        return np.concatenate([X_hat - X, Y_hat - Y])

    p0 = (to_normalised / to_normalised[2, 2]).ravel()[:8]
    solution = least_squares(residuals, p0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    fitted = np.array([*solution.x, 1.0]).reshape(3, 3) @ np.linalg.inv(normalise)
    return InverseMapping.from_homography(fitted)
