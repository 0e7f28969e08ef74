"""Metrics of a closed-loop run, computed from the recorded columns."""

from __future__ import annotations

import math

import numpy as np

DEG = 180.0 / math.pi
#: Length of the "last seconds" window used for regulation runs [s] (issues 2-4).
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


def compute_metrics(columns: dict[str, np.ndarray], window_start: float) -> dict[str, float]:
    """Angles, voltages, tracking and measurement errors of one run.

    Parameters
    ----------
    columns : dict
        Recorded columns (``time``, ``plant.psi``, ``camera.psi``, ``controller.V_x``,
        ``reference.r_x``, ...), each of shape (n,).
    window_start : float
        Start of the window of the settled metrics [s].

    Returns
    -------
    dict
        Angles in degrees (keys ending ``_deg``), positions in m, voltages in V.
    """
    time = columns["time"]
    psi, vartheta = columns["plant.psi"], columns["plant.vartheta"]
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
