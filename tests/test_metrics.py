"""metrics.json and the comparison table against values computed by hand on small
synthetic trajectories, and the plots' content (the lines hold the recorded columns)."""

from __future__ import annotations

import math

import matplotlib
import numpy as np
import pytest

from pendulum3d.cosim.metrics import comparison_metrics, compute_metrics
from pendulum3d.cosim.plots import plot_runs

DEG = math.pi / 180.0
MM = 1e-3


def five_samples() -> dict[str, np.ndarray]:
    """t = 0..4 s; the cart 3-4-5 mm off a reference at (1 mm, -2 mm), psi and vartheta in
    whole degrees, the camera 0.1 deg above the plant."""
    psi = np.array([2.0, -3.0, 1.0, 0.0, -1.0]) * DEG
    vartheta = np.array([0.0, 0.0, 0.0, 4.0, 0.0]) * DEG
    return {
        "time": np.arange(5.0),
        "plant.psi": psi,
        "plant.vartheta": vartheta,
        "plant.x": MM * (1.0 + np.array([3.0, 3.0, 0.0, 6.0, 0.0])),
        "plant.y": MM * (-2.0 + np.array([4.0, 4.0, 0.0, 8.0, 0.0])),
        "reference.r_x": np.full(5, 1.0 * MM),
        "reference.r_y": np.full(5, -2.0 * MM),
        "controller.V_x": np.array([1.0, -6.0, 2.0, 0.0, 0.0]),
        "controller.V_y": np.array([0.0, 0.0, 0.0, 0.0, -7.0]),
        "camera.psi": psi + 0.1 * DEG,
        "camera.vartheta": vartheta - 0.2 * DEG,
    }


def test_metrics_of_a_five_sample_trajectory_by_hand():
    metrics = compute_metrics(five_samples(), window_start=2.0)
    # distances from the reference 5, 5, 0, 10, 0 mm (3-4-5 and 6-8-10 triangles)
    assert metrics["rms_tracking_error_m"] == pytest.approx(MM * math.sqrt(150.0 / 5.0))
    # the window t >= 2 s: 0, 10, 0 mm; psi 1, 0, -1 deg; vartheta 0, 4, 0 deg
    assert metrics["window_start_s"] == 2.0
    assert metrics["rms_tracking_error_window_m"] == pytest.approx(MM * math.sqrt(100.0 / 3.0))
    assert metrics["max_tracking_error_window_m"] == pytest.approx(10.0 * MM)
    assert metrics["rms_psi_window_deg"] == pytest.approx(math.sqrt(2.0 / 3.0))
    assert metrics["rms_vartheta_window_deg"] == pytest.approx(math.sqrt(16.0 / 3.0))
    # the cart's distance from the centre in the window: (1, -2), (7, 6), (1, -2) mm
    assert metrics["max_cart_offset_window_m"] == pytest.approx(MM * math.hypot(7.0, 6.0))
    assert metrics["max_abs_psi_deg"] == pytest.approx(3.0)
    assert metrics["max_abs_vartheta_deg"] == pytest.approx(4.0)
    assert metrics["max_abs_V_x"] == 6.0 and metrics["max_abs_V_y"] == 7.0
    assert metrics["rms_measurement_error_psi_deg"] == pytest.approx(0.1)
    assert metrics["rms_measurement_error_vartheta_deg"] == pytest.approx(0.2)


def test_angle_metrics_are_taken_from_gravity_on_an_inclined_camera():
    """(3.19): the plant's psi includes the camera inclination theta; psi' = psi - theta."""
    columns = five_samples()
    theta, gamma = 0.5 * DEG, -1.0 * DEG
    columns["plant.psi"] = columns["plant.psi"] + theta
    columns["plant.vartheta"] = columns["plant.vartheta"] + gamma
    metrics = compute_metrics(columns, window_start=2.0, theta=theta, gamma=gamma)
    assert metrics["max_abs_psi_deg"] == pytest.approx(3.0)
    assert metrics["max_abs_vartheta_deg"] == pytest.approx(4.0)
    assert metrics["rms_psi_window_deg"] == pytest.approx(math.sqrt(2.0 / 3.0))
    # the camera measures from gravity: 0.1 deg above psi' (its column is psi' + 0.1 deg)
    columns["camera.psi"] = columns["plant.psi"] - theta + 0.1 * DEG
    metrics = compute_metrics(columns, window_start=2.0, theta=theta, gamma=gamma)
    assert metrics["rms_measurement_error_psi_deg"] == pytest.approx(0.1)


def test_an_empty_window_gives_none_not_nan():
    metrics = compute_metrics(five_samples(), window_start=10.0)
    assert metrics["rms_tracking_error_window_m"] is None
    assert metrics["rms_psi_window_deg"] is None
    assert metrics["max_abs_psi_deg"] == pytest.approx(3.0)


def known_step_response() -> dict[str, np.ndarray]:
    """10 ms samples over 6 s with overshoots and settling instants known by construction.

    psi: 1.72 deg until 1 s, a straight line to -0.5 deg at 2 s, held until 3 s, then
    0.01 deg (inside 2 % of 1.72 deg = 0.0344 deg): overshoot 0.5 deg, settled at 3 s.
    vartheta: -1 deg, up to +0.2 deg at 1.5 s, 0 from 2.5 s: overshoot 0.2 deg, settled at
    2.5 s.  x: 3 mm off its 10 mm reference until 4 s, 0.5 mm after (band 1 mm): settled at
    4 s; y: on its reference except 2 mm off at 5.5 s: settled at 5.51 s.
    """
    time = np.round(np.arange(601) * 0.01, 10)
    psi = np.interp(
        time, [0.0, 1.0, 2.0, 3.0 - 1e-9, 3.0, 6.0], [1.72, 1.72, -0.5, -0.5, 0.01, 0.01]
    )
    vartheta = np.interp(time, [0.0, 1.5, 2.5 - 1e-9, 2.5, 6.0], [-1.0, 0.2, 0.1, 0.0, 0.0])
    x = np.where(time < 4.0, 13.0, 10.5) * MM
    y = np.where(np.isclose(time, 5.5), 2.0, 0.0) * MM
    return {
        "time": time,
        "plant.psi": psi * DEG,
        "plant.vartheta": vartheta * DEG,
        "plant.x": x,
        "plant.y": y,
        "reference.r_x": np.full(time.size, 10.0 * MM),
        "reference.r_y": np.zeros(time.size),
        "controller.V_x": np.sin(time),
        "controller.V_y": -3.0 * np.cos(time),
    }


def test_comparison_overshoot_and_settling_times_on_a_known_trajectory():
    table = comparison_metrics(known_step_response(), window_start=3.0)
    assert table["max_abs_psi_deg"] == pytest.approx(1.72)
    assert table["max_abs_vartheta_deg"] == pytest.approx(1.0)
    assert table["overshoot_psi_deg"] == pytest.approx(0.5)
    assert table["overshoot_vartheta_deg"] == pytest.approx(0.2)
    assert table["settling_psi_s"] == pytest.approx(3.0)
    assert table["settling_vartheta_s"] == pytest.approx(2.5)
    assert table["settling_x_s"] == pytest.approx(4.0)
    assert table["settling_y_s"] == pytest.approx(5.51)
    assert table["max_abs_x_mm"] == pytest.approx(13.0)
    assert table["max_abs_y_mm"] == pytest.approx(2.0)
    assert table["max_abs_V_x"] == pytest.approx(1.0, abs=1e-4)  # sin peaks at pi/2
    assert table["max_abs_V_y"] == pytest.approx(3.0)
    # tracking error: 3 mm for t < 4 s (400 samples), 0.5 mm after (201), 2 mm once in y
    squares = 400 * 3.0**2 + 200 * 0.5**2 + (0.5**2 + 2.0**2)
    assert table["rms_tracking_error_mm"] == pytest.approx(math.sqrt(squares / 601))
    window = 100 * 3.0**2 + 200 * 0.5**2 + (0.5**2 + 2.0**2)  # t >= 3 s: 301 samples
    assert table["rms_tracking_error_window_mm"] == pytest.approx(math.sqrt(window / 301))


def test_a_signal_outside_its_band_at_the_end_has_no_settling_time():
    columns = known_step_response()
    columns["plant.x"][-1] = 20.0 * MM
    assert comparison_metrics(columns, window_start=3.0)["settling_x_s"] is None
    columns["plant.psi"][:] = 1.72 * DEG
    assert comparison_metrics(columns, window_start=3.0)["overshoot_psi_deg"] == 0.0


def test_from_an_initial_angle_of_zero_the_overshoot_is_below_zero():
    """As documented: an angle that starts at exactly 0 overshoots as a positive one does
    (up 0.3 deg first, then down to -0.2 deg: 0.2 deg)."""
    columns = known_step_response()
    time = columns["time"]
    columns["plant.psi"] = (
        np.interp(time, [0.0, 1.0, 2.0, 3.0, 6.0], [0.0, 0.3, -0.2, 0.0, 0.0]) * DEG
    )
    table = comparison_metrics(columns, window_start=3.0)
    assert table["overshoot_psi_deg"] == pytest.approx(0.2)


# -- the plots hold the recorded columns -------------------------------------------------------
def test_plots_draw_the_runs_columns_in_the_thesis_views(tmp_path, monkeypatch):
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kept = []
    monkeypatch.setattr(plt, "close", kept.append)  # keep the figures plot_runs closes
    first, second = known_step_response(), five_samples()
    written = plot_runs([("first", first), ("second", second)], tmp_path, title="demo")
    assert [path.name for path in written] == ["angles.png", "cart.png", "voltages.png", "xy.png"]
    assert all(path.stat().st_size > 0 for path in written)
    figures = {figure._suptitle.get_text(): figure for figure in kept}
    views = {
        "demo: inclination angles": (("plant.psi", "plant.vartheta"), 1.0 / DEG),
        "demo: cart position": (("plant.x", "plant.y"), 1.0),
        "demo: control signals": (("controller.V_x", "controller.V_y"), 1.0),
    }
    for title, (signals, scale) in views.items():
        axes = figures[title].axes
        assert axes[-1].get_xlabel() == "time [s]"
        for axis, signal in zip(axes, signals, strict=True):
            lines = {line.get_label(): line for line in axis.get_lines()}
            for label, columns in (("first", first), ("second", second)):
                np.testing.assert_array_equal(lines[label].get_xdata(), columns["time"])
                np.testing.assert_allclose(lines[label].get_ydata(), columns[signal] * scale)
    cart = figures["demo: cart position"].axes[0]
    reference = {line.get_label(): line for line in cart.get_lines()}["reference path"]
    np.testing.assert_array_equal(reference.get_ydata(), first["reference.r_x"])
    (plane,) = figures["demo: cart position on the xy-plane"].axes
    assert (plane.get_xlabel(), plane.get_ylabel()) == ("x [m]", "y [m]")
    lines = {line.get_label(): line for line in plane.get_lines()}
    np.testing.assert_array_equal(lines["second"].get_xdata(), second["plant.x"])
    np.testing.assert_array_equal(lines["second"].get_ydata(), second["plant.y"])
    monkeypatch.undo()
    for figure in kept:
        plt.close(figure)
