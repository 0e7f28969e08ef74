"""Camera: pin-hole geometry, detection, calibration 5.1, timing and measurement accuracy."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from pendulum3d.camera.calibration import find_homography, pattern_coordinates
from pendulum3d.camera.config import CameraParameters, build_camera
from pendulum3d.camera.fit import fit_inverse_mapping
from pendulum3d.camera.geometry import CameraGeometry, InverseMapping, angles_from_positions
from pendulum3d.camera.model import CameraModel
from pendulum3d.camera.vision import ImageSensor

L = 0.5
DEG = math.pi / 180.0


def ball(psi_prime: float, vartheta_prime: float, x: float = 0.0, y: float = 0.0):
    """Ball in frame 0 (3.20) on a level table, angles measured from gravity."""
    return (
        x + L * math.cos(vartheta_prime) * math.sin(psi_prime),
        y + L * math.sin(vartheta_prime),
        L * math.cos(vartheta_prime) * math.cos(psi_prime),
    )


def run(model: CameraModel, h: float, stop: float, scene) -> np.ndarray:
    """Step ``model`` by ``h`` until ``stop``; ``scene(t)`` gives the inputs at ``t``.

    Returns rows ``(t + h, psi, vartheta, u, v, frames_lost)``.
    """
    rows = []
    for n in range(round(stop / h)):
        t = n * h
        model.step(t, h, *scene(t))
        rows.append((t + h, model.psi, model.vartheta, model.u, model.v, model.frames_lost))
    return np.array(rows)


# -- geometry --------------------------------------------------------------------------
def test_untilted_projection_scale_and_axes():
    geometry = CameraGeometry()  # 1200 px at 0.6 m: 0.5 mm per px in the ball plane
    u, v, depth = geometry.project(0.16, 0.0, L)
    assert u == pytest.approx(639.5) and v == pytest.approx(239.5) and depth == pytest.approx(0.6)
    u, v, _ = geometry.project(0.0, 0.12, L)
    assert u == pytest.approx(319.5) and v == pytest.approx(-0.5)  # +Y is up in the image


def test_tilted_camera_moves_the_nadir_by_f_tan_inclination():
    for theta, gamma in ((1.0 * DEG, 0.0), (0.0, -2.0 * DEG)):
        u, v, _ = CameraGeometry(theta=theta, gamma=gamma).project(0.0, 0.0, L)
        shift = math.hypot(u - 319.5, v - 239.5)
        assert shift == pytest.approx(1200.0 * math.tan(abs(theta + gamma)), rel=1e-9)


def test_project_points_matches_project():
    geometry = CameraGeometry(theta=0.7 * DEG, gamma=-1.1 * DEG, k1=-0.1)
    points = np.random.default_rng(3).uniform([-0.1, -0.08, 0.45], [0.1, 0.08, 0.5], (20, 3))
    pixels = geometry.project_points(points)
    for point, pixel in zip(points, pixels, strict=True):
        assert geometry.project(*point)[:2] == pytest.approx(tuple(pixel), abs=1e-9)


def test_inverse_mapping_round_trip_through_an_exact_homography():
    geometry = CameraGeometry(theta=1.5 * DEG, gamma=0.8 * DEG)  # no distortion
    plane = np.random.default_rng(4).uniform(-0.1, 0.1, (30, 2))
    pixels = geometry.project_points(np.column_stack([plane, np.full(30, L)]))
    homography, _ = cv2.findHomography(pixels, plane, 0)
    mapping = InverseMapping.from_homography(homography)
    X, Y = mapping.map_points(pixels[:, 0], pixels[:, 1])
    np.testing.assert_allclose(np.column_stack([X, Y]), plane, rtol=0, atol=1e-8)
    assert mapping(*pixels[0]) == pytest.approx(tuple(plane[0]), abs=1e-8)
    rescaled = InverseMapping.from_homography(3.0 * mapping.homography())
    assert rescaled.parameters == pytest.approx(mapping.parameters, rel=1e-12)


@pytest.mark.parametrize("optimized", [True, False])
def test_the_calibration_fit_runs_on_opencvs_baseline_code_and_leaves_the_switch(optimized):
    """find_homography is cv2.findHomography with the dispatch off (tests/test_cpu_dispatch.py
    checks the bits under emulated CPUs); the process's own setting is back afterwards."""
    geometry = CameraGeometry(theta=1.5 * DEG, gamma=0.8 * DEG)
    plane = np.random.default_rng(4).uniform(-0.1, 0.1, (30, 2))
    pixels = geometry.project_points(np.column_stack([plane, np.full(30, L)]))
    before = cv2.useOptimized()
    try:
        cv2.setUseOptimized(optimized)
        homography = find_homography(pixels, plane)
        assert cv2.useOptimized() is optimized
        cv2.setUseOptimized(False)
        baseline, _ = cv2.findHomography(pixels, plane, 0)
    finally:
        cv2.setUseOptimized(before)
    assert homography.tobytes() == baseline.tobytes()
    X, Y = InverseMapping.from_homography(homography).map_points(pixels[:, 0], pixels[:, 1])
    np.testing.assert_allclose(np.column_stack([X, Y]), plane, rtol=0, atol=1e-8)
    assert find_homography(np.zeros((4, 2)), plane[:4]) is None  # no mapping from one point


@pytest.mark.parametrize("bad", [(1.0,) * 7, (1.0,) * 7 + (math.nan,)])
def test_inverse_mapping_rejects_bad_parameters(bad):
    with pytest.raises(ValueError):
        InverseMapping(bad)


def test_angles_from_positions_inverts_the_bro06_relations():
    psi, vartheta, x, y = 3.0 * DEG, -4.0 * DEG, 0.02, -0.01
    X_B = x + L * math.cos(vartheta) * math.sin(psi)
    Y_B = y + L * math.sin(vartheta)
    assert angles_from_positions(X_B, Y_B, x, y, L) == pytest.approx((psi, vartheta), abs=1e-12)
    # A ball further than l from the pivot: clipped, not a math domain error.
    assert angles_from_positions(2.0, 2.0, 0.0, 0.0, L) == pytest.approx((math.pi / 2,) * 2)


# -- detection -------------------------------------------------------------------------
def test_detection_is_sub_pixel_on_noisy_blurred_frames():
    sensor = ImageSensor(noise_grey=2.0, blur_px=1.0)
    rng = np.random.default_rng(5)
    errors = []
    for _ in range(300):
        u, v = rng.uniform(100.0, 500.0), rng.uniform(100.0, 380.0)
        x0 = round(u) - 32 + int(rng.integers(-8, 9))
        y0 = round(v) - 32 + int(rng.integers(-8, 9))
        roi = sensor.render_ball(u, v, 15.0, x0, y0, tuple(rng.integers(0, 256, 2)))
        cu, cv, mass = sensor.centroid(roi)
        assert mass == pytest.approx(sensor.expected_mass(15.0), rel=0.05)
        errors.append((x0 + cu - u, y0 + cv - v))
    errors = np.array(errors)
    assert np.sqrt(np.mean(errors**2)) < 0.05  # px (0.5 mm per px: < 25 um)
    assert np.max(np.abs(errors)) < 0.15


def test_empty_roi_has_no_centroid():
    sensor = ImageSensor()
    roi = sensor.render_ball(500.0, 400.0, 15.0, 0, 0, (0, 0))
    assert sensor.centroid(roi)[2] == 0.0


# -- calibration (5.1) -----------------------------------------------------------------
def test_pattern_is_the_7x7_grid_of_table_5_1_in_its_order():
    X, Y = pattern_coordinates()
    assert X.size == 49
    assert (X[0], Y[0]) == pytest.approx((-0.075, 0.075))
    assert (X[6], Y[6]) == pytest.approx((0.075, 0.075))
    assert (X[24], Y[24]) == pytest.approx((0.0, 0.0))
    assert (X[48], Y[48]) == pytest.approx((0.075, -0.075))


def test_calibration_recovers_a_known_camera():
    """Ideal lens and pattern: the fit maps image points to the true ball-plane positions."""
    parameters = CameraParameters(
        theta=1.0 * DEG, gamma=-0.5 * DEG, k1=0.0, pattern_error=0.0, noise_grey=0.0
    )
    model, calibration = build_camera(parameters)
    assert max(calibration.mse()) < 1e-9  # m^2, i.e. errors of a few um
    geometry = model.geometry
    plane = np.random.default_rng(6).uniform(-0.1, 0.08, (25, 2))
    pixels = geometry.project_points(np.column_stack([plane, np.full(25, L)]))
    X, Y = calibration.mapping.map_points(pixels[:, 0], pixels[:, 1])
    # Within 0.1 px (50 um): what is left is the detector's bias on OpenCV's AA discs.
    np.testing.assert_allclose(np.column_stack([X, Y]), plane, rtol=0, atol=5e-5)


def test_calibration_mse_is_of_the_order_of_table_5_1_and_scipy_agrees_with_opencv():
    for seed in (1, 2, 3):
        _, calibration = build_camera(CameraParameters(seed=seed))
        mse_x, mse_y = calibration.mse()
        # Table 5.1: 5.53e-8 and 6.77e-8 m^2.
        assert 1.5e-8 < mse_x < 2e-7 and 1.5e-8 < mse_y < 2e-7
        fitted = fit_inverse_mapping(calibration.U, calibration.V, calibration.X, calibration.Y)
        X_cv, Y_cv = calibration.estimates()
        X_lsq, Y_lsq = calibration.estimates(fitted)
        np.testing.assert_allclose(X_lsq, X_cv, atol=1e-7)
        np.testing.assert_allclose(Y_lsq, Y_cv, atol=1e-7)
        assert sum(calibration.mse(fitted)) <= sum(calibration.mse()) * (1 + 1e-6)


def test_fit_rejects_too_few_points():
    with pytest.raises(ValueError):
        fit_inverse_mapping(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))


def test_translation_5_6_makes_angles_relative_to_gravity():
    """Table and camera inclined by 1 deg: the gravity-upright pendulum reads zero."""
    inclined = {"alpha": 1.0 * DEG, "beta": -0.8 * DEG, "theta": 1.0 * DEG, "gamma": 0.6 * DEG}
    model, calibration = build_camera(CameraParameters(mode="geometric", noise_px=0.0, **inclined))
    # (5.6)/(5.7): the ball perpendicular to the table is seen l sin(alpha) away.
    shift = math.hypot(calibration.u_p - calibration.u_b, calibration.v_p - calibration.v_b)
    expected = L * math.hypot(math.sin(1.0 * DEG), math.sin(0.8 * DEG)) / 0.0005
    assert shift == pytest.approx(expected, rel=0.02)
    model.step(0.0, 0.008, *ball(0.0, 0.0), 0.0, 0.0)
    assert abs(model.psi) < 0.01 * DEG and abs(model.vartheta) < 0.01 * DEG
    # Fitted without the translation, the same pendulum would read the table's tilt.
    untranslated = fit_inverse_mapping(calibration.u, calibration.v, calibration.X, calibration.Y)
    X_B, Y_B = untranslated(model.u, model.v)
    psi, vartheta = angles_from_positions(X_B, Y_B, 0.0, 0.0, L)
    assert psi == pytest.approx(-1.0 * DEG, abs=0.05 * DEG)
    assert vartheta == pytest.approx(-0.8 * DEG, abs=0.05 * DEG)


# -- timing ------------------------------------------------------------------
def step_scene(t: float):
    """The ball jumps from upright to psi' = 2 deg at 30.5 ms (cart at rest)."""
    return (*ball(2.0 * DEG if t >= 0.0305 else 0.0, 0.0), 0.0, 0.0)


@pytest.mark.parametrize("mode", ["image", "geometric"])
def test_step_shows_up_delay_after_the_first_sample_that_sees_it_at_1_and_8_ms(mode):
    parameters = CameraParameters(mode=mode)
    fine = run(build_camera(parameters)[0], 0.001, 0.2, step_scene)
    coarse = run(build_camera(parameters)[0], 0.008, 0.2, step_scene)
    np.testing.assert_array_equal(fine[7::8, 1:], coarse[:, 1:])  # same values, same noise
    # The first sample that sees the jump is k = 4 (32 ms), visible at 32 + 8 = 40 ms.
    psi = fine[:, 1]
    changed = np.flatnonzero(psi > 1.0 * DEG)
    assert fine[changed[0], 0] == pytest.approx(0.040)
    assert np.all(psi[: changed[0]] < 0.1 * DEG) and np.all(psi[changed[0] :] > 1.9 * DEG)
    # Held for one period: the output changes only when a sample becomes visible.
    change_times = fine[1:, 0][np.diff(fine[:, 3]) != 0.0]
    phase = np.round(change_times / 0.008, 9)
    np.testing.assert_array_equal(phase, np.round(phase))


def test_delay_longer_than_the_period_and_the_transfer_delay():
    parameters = CameraParameters(mode="geometric", delay=0.020, transfer_delay=0.001)
    fine = run(build_camera(parameters)[0], 0.001, 0.2, step_scene)
    changed = np.flatnonzero(fine[:, 1] > 1.0 * DEG)
    assert fine[changed[0], 0] == pytest.approx(0.032 + 0.020 + 0.001)
    # Every 8 ms a new sample: visible values change only at k * 8 ms + 21 ms.
    change_times = fine[1:, 0][np.diff(fine[:, 3]) != 0.0]
    phase = np.round((change_times - 0.021) / 0.008, 9)
    np.testing.assert_array_equal(phase, np.round(phase))


def test_same_seed_same_numbers_other_seed_other_noise():
    first = run(build_camera(CameraParameters(seed=7))[0], 0.008, 0.1, step_scene)
    again = run(build_camera(CameraParameters(seed=7))[0], 0.008, 0.1, step_scene)
    other = run(build_camera(CameraParameters(seed=8))[0], 0.008, 0.1, step_scene)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first[:, 3], other[:, 3])


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"mode": "sonar"}, "mode must be one of"),
        ({"period": 0.0}, "period must be > 0"),
        ({"delay": -0.001}, "delay and transfer_delay >= 0"),
        ({"transfer_delay": -0.001}, "delay and transfer_delay >= 0"),
    ],
)
def test_bad_parameters_raise(bad, message):
    with pytest.raises(ValueError, match=message):
        build_camera(CameraParameters(**bad))


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"mode": "image"}, "mode 'image' needs an ImageSensor"),
        ({"ball_radius": 0.0}, "ball_radius must be > 0 and noise_px >= 0"),
        ({"noise_px": -0.1}, "ball_radius must be > 0 and noise_px >= 0"),
        ({"period": 0.0}, "period must be > 0, delay and transfer_delay >= 0"),
        ({"transfer_delay": -0.001}, "period must be > 0, delay and transfer_delay >= 0"),
    ],
)
def test_bad_model_arguments_raise(bad, message):
    """Checked by the model itself, the whole message (a zero ball radius fails the
    calibration before, and the parameters' own checks come before the period's)."""
    model, calibration = build_camera(CameraParameters(mode="geometric"))
    with pytest.raises(ValueError) as error:
        CameraModel(model.geometry, calibration.mapping, None, **{"mode": "geometric", **bad})
    assert str(error.value) == message


def test_without_delay_a_sample_is_visible_at_once_and_a_late_start_samples_from_then():
    """delay 0: each sample is the output of the step that takes it.  A camera started at
    100.5 ms takes its first sample at 104 ms, the next whole period; until then it shows
    the upright angles and the principal point, with no frame lost."""
    parameters = CameraParameters(mode="geometric", delay=0.0)
    model = build_camera(parameters)[0]
    geometry = model.geometry
    late = build_camera(parameters, start_time=0.1005)[0]
    scene = ball(2.0 * DEG, 0.0)
    assert (late.psi, late.vartheta, late.u, late.v, late.frames_lost) == (
        0.0, 0.0, geometry.c_u, geometry.c_v, 0
    )  # fmt: skip
    late.step(0.1005, 0.0025, *scene, 0.0, 0.0)  # [100.5, 103) ms: no sample
    assert late.psi == 0.0 and (late.u, late.v) == (geometry.c_u, geometry.c_v)
    late.step(0.103, 0.001, *scene, 0.0, 0.0)  # [103, 104) ms: none either
    assert late.psi == 0.0
    late.step(0.104, 0.001, *scene, 0.0, 0.0)  # the sample at 104 ms, visible at once
    assert late.psi == pytest.approx(2.0 * DEG, abs=0.01 * DEG)
    model.step(0.0, 0.001, *scene, 0.0, 0.0)
    assert model.psi == pytest.approx(2.0 * DEG, abs=0.01 * DEG)


# -- lost ball -------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["image", "geometric"])
def test_lost_ball_is_counted_and_the_last_measurement_held(mode):
    model = build_camera(CameraParameters(mode=mode))[0]
    lost_at = []
    model.on_lost = lost_at.append

    def scene(t):  # the cart carries the upright ball out of the image and back
        x = 0.3 if 0.05 <= t < 0.1 else 0.0
        return (*ball(1.0 * DEG, 0.0, x=x), x, 0.0)

    rows = run(model, 0.001, 0.2, scene)
    time = rows[:, 0]
    assert lost_at == [7]  # frames 7..12 (56..96 ms) lost, reported once
    # Frame 6 (visible at 56 ms) is held until frame 13 is visible at 112 ms.
    held = rows[(time > 0.0555) & (time < 0.1115)]
    np.testing.assert_array_equal(held[:, 1:5], np.tile(held[0, 1:5], (len(held), 1)))
    assert held[0, 1] == pytest.approx(1.0 * DEG, abs=0.05 * DEG)
    np.testing.assert_array_equal(
        rows[np.isclose(time, [[0.063], [0.064], [0.2]]).any(0), 5], [0, 1, 6]
    )
    assert rows[-1, 1] == pytest.approx(1.0 * DEG, abs=0.05 * DEG)  # found again


# -- accuracy --------------------------------------------------------------------------
def test_image_mode_measures_a_regulation_like_trajectory_within_0_1_deg_rms():
    model = build_camera(CameraParameters())[0]

    def truth(t):
        psi = 1.72 * DEG * math.exp(-t) * math.cos(9.0 * t) + 0.3 * DEG * math.sin(2.0 * t)
        vartheta = -1.72 * DEG * math.exp(-t) * math.cos(7.0 * t)
        x, y = 0.01 * math.sin(1.3 * t), -0.008 * math.sin(0.9 * t)
        return psi, vartheta, x, y

    def scene(t):
        psi, vartheta, x, y = truth(t)
        return (*ball(psi, vartheta, x, y), x, y)

    rows = run(model, 0.008, 5.0, scene)
    # The output after the step ending at T is the sample taken at T - 8 ms.
    true = np.array([truth(T - 0.008)[:2] for T in rows[:, 0]])
    errors = rows[:, 1:3] - true
    rms = np.sqrt(np.mean(errors**2, axis=0))
    assert np.all(rms < 0.1 * DEG)
    assert model.frames_lost == 0


def test_a_jump_beyond_the_roi_is_reacquired_and_a_ball_cut_by_the_border_is_lost():
    model = build_camera(CameraParameters())[0]
    geometry = model.geometry
    # Frame 0 upright, frame 1 five centimetres (100 px) away, frame 2 half out of the image.
    edge_x = (geometry.width - 1 - geometry.c_u - 5.0) * geometry.metres_per_px
    positions = (0.0, 0.05, edge_x)
    for k, x in enumerate(positions):
        model.step(k * 0.008, 0.008, *ball(0.0, 0.0, x=x), x, 0.0)
        if k < 2:
            assert model.psi == pytest.approx(0.0, abs=0.02 * DEG)
            assert model.u == pytest.approx(geometry.project(x, 0.0, L)[0], abs=0.3)
    assert model.frames_lost == 1


def test_geometric_noise_has_the_requested_standard_deviation():
    model = build_camera(CameraParameters(mode="geometric", noise_px=0.5))[0]
    rows = run(model, 0.008, 8.0, lambda t: (*ball(0.0, 0.0), 0.0, 0.0))
    u_true = model.geometry.project(*ball(0.0, 0.0))[0]
    assert np.std(rows[:, 3]) == pytest.approx(0.5, rel=0.1)
    assert np.mean(rows[:, 3]) == pytest.approx(u_true, abs=0.05)
