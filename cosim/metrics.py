"""Metrics of a closed-loop run, computed from the recorded columns."""

from __future__ import annotations

import math

import numpy as np

DEG = 180.0 / math.pi
#: Length of the "last seconds" window used for regulation runs [s].
REGULATION_WINDOW = 5.0


def default_window_start(stop_time: float, problem: str) -> float:
    """Start of the window for the settled metrics: the last 5 s for regulation, the
    second half of the run (t > 60 s of the 120 s circle runs) for tracking."""
    if problem == "regulation":
        return max(0.0, stop_time - REGULATION_WINDOW)
    return 0.5 * stop_time


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values * values))) if values.size else math.nan


def _max_abs(values: np.ndarray) -> float:
    return float(np.max(np.abs(values))) if values.size else math.nan


def gravity_angles(columns: dict[str, np.ndarray], theta: float = 0.0, gamma: float = 0.0):
    """The pendulum's angles from gravity, psi' = psi - theta and vartheta' = vartheta - gamma.

    The plant's psi and vartheta include the camera inclinations theta and gamma (3.19).

    Returns
    -------
    psi, vartheta : ndarray, shape (n,)
        [rad]
    """
    return columns["plant.psi"] - theta, columns["plant.vartheta"] - gamma


def compute_metrics(
    columns: dict[str, np.ndarray], window_start: float, theta: float = 0.0, gamma: float = 0.0
) -> dict[str, float]:
    """Angles, voltages, tracking and measurement errors of one run.

    Parameters
    ----------
    columns : dict
        Recorded columns (``time``, ``plant.psi``, ``camera.psi``, ``controller.V_x``,
        ``reference.r_x``, ...), each of shape (n,).
    window_start : float
        Start of the window of the settled metrics [s].
    theta, gamma : float
        Camera inclinations of the plant [rad]: angle metrics are taken from gravity.

    Returns
    -------
    dict
        Angles in degrees (keys ending ``_deg``), positions in m, voltages in V.
    """
    time = columns["time"]
    psi, vartheta = gravity_angles(columns, theta, gamma)
    error_x = columns["plant.x"] - columns["reference.r_x"]
    error_y = columns["plant.y"] - columns["reference.r_y"]
    distance = np.hypot(error_x, error_y)
    window = time >= window_start - 1e-9
    metrics = {
        "max_abs_psi_deg": _max_abs(psi) * DEG,
        "max_abs_vartheta_deg": _max_abs(vartheta) * DEG,
        "max_abs_V_x": _max_abs(columns["controller.V_x"]),
        "max_abs_V_y": _max_abs(columns["controller.V_y"]),
        "rms_tracking_error_m": _rms(distance),
        "window_start_s": float(window_start),
        "rms_psi_window_deg": _rms(psi[window]) * DEG,
        "rms_vartheta_window_deg": _rms(vartheta[window]) * DEG,
        "rms_tracking_error_window_m": _rms(distance[window]),
        "max_tracking_error_window_m": _max_abs(distance[window]),
        "max_cart_offset_window_m": _max_abs(
            np.hypot(columns["plant.x"], columns["plant.y"])[window]
        ),
    }
    if "camera.psi" in columns:
        metrics["rms_measurement_error_psi_deg"] = _rms(columns["camera.psi"] - psi) * DEG
        metrics["rms_measurement_error_vartheta_deg"] = (
            _rms(columns["camera.vartheta"] - vartheta) * DEG
        )
    return {
        key: (None if isinstance(v, float) and math.isnan(v) else v) for key, v in metrics.items()
    }


#: Bands for the settling times of the comparison table: 2 % of the initial angle
#: (4.2.1.5 starts from 1.72 deg) and 1 mm for the cart.
ANGLE_BAND_FRACTION = 0.02
CART_BAND = 0.001


def _settling_time(time: np.ndarray, error: np.ndarray, band: float) -> float | None:
    """Last time |error| leaves the band (None if it is still outside at the end)."""
    outside = np.flatnonzero(np.abs(error) > band)
    if outside.size == 0:
        return 0.0
    if outside[-1] == error.size - 1:
        return None
    return float(time[outside[-1] + 1])


def comparison_metrics(
    columns: dict[str, np.ndarray], window_start: float, theta: float = 0.0, gamma: float = 0.0
) -> dict:
    """The per-controller figures of the thesis's comparisons (4.2.1.5, 4.2.2.5).

    Returns
    -------
    dict
        ``overshoot_<angle>_deg``: largest excursion past zero opposite to the initial
        angle; ``settling_<signal>_s``: last time outside the band (2 % of the initial
        angle, 1 mm for the cart); ``max_abs_x_mm``, ``max_abs_y_mm``; peak voltages; RMS
        tracking errors (whole run and from ``window_start``).
    """
    time = columns["time"]
    base = compute_metrics(columns, window_start, theta, gamma)
    angles = dict(zip(("psi", "vartheta"), gravity_angles(columns, theta, gamma), strict=True))
    table = {
        "max_abs_psi_deg": base["max_abs_psi_deg"],
        "max_abs_vartheta_deg": base["max_abs_vartheta_deg"],
    }
    for angle in ("psi", "vartheta"):
        values = angles[angle]
        initial = values[0] if values.size else 0.0
        sign = 1.0 if initial >= 0 else -1.0
        table[f"overshoot_{angle}_deg"] = float(max(0.0, -np.min(sign * values))) * DEG
        band = ANGLE_BAND_FRACTION * abs(initial) if initial else ANGLE_BAND_FRACTION * 1e-2
        table[f"settling_{angle}_s"] = _settling_time(time, values, band)
    for axis in ("x", "y"):
        error = columns[f"plant.{axis}"] - columns[f"reference.r_{axis}"]
        table[f"max_abs_{axis}_mm"] = 1e3 * float(np.max(np.abs(columns[f"plant.{axis}"])))
        table[f"settling_{axis}_s"] = _settling_time(time, error, CART_BAND)
    table["max_abs_V_x"] = base["max_abs_V_x"]
    table["max_abs_V_y"] = base["max_abs_V_y"]
    table["rms_tracking_error_mm"] = 1e3 * base["rms_tracking_error_m"]
    table["rms_tracking_error_window_mm"] = (
        None
        if base["rms_tracking_error_window_m"] is None
        else 1e3 * base["rms_tracking_error_window_m"]
    )
    return table
