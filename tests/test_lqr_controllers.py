"""The LQR family: state feedback (4.47)/(4.48), tracking gain (4.78), robust tracking (4.99)."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import scipy.linalg

from pendulum3d.controllers.estimator import (
    AxisEstimator,
    axis_estimators,
    axis_gain,
    design_estimator,
    rk4_transition,
)
from pendulum3d.controllers.linear_model import axis_matrices, plant_matrices
from pendulum3d.controllers.robust_tracking import (
    RobustTrackingLaw,
    augmented_matrices,
    design_robust_tracking,
)
from pendulum3d.controllers.state_feedback import (
    R_DIAG_STATED,
    StateFeedbackLaw,
    design_state_feedback,
    design_state_feedback_tracking,
    lqr_gain,
)
from pendulum3d.cosim.run import run_scenario
from pendulum3d.plant.model import PendulumModel, PendulumParameters
from tests.conftest import SCENARIOS

#: (4.47) as printed: K = -[...].
K_PRINTED = -np.array(
    [
        [873.46, 194.30, 500.00, 334.62, 0, 0, 0, 0],
        [0, 0, 0, 0, 819.44, 182.15, 512.99, 331.85],
    ]
)
#: (4.48) as printed (4x8, the transpose of our L).
L_PRINTED_T = np.array(
    [
        [34.44, 92.87, 0.006, 1.734, 0, 0, 0, 0],
        [0.006, 0.261, 316.23, 0.132, 0, 0, 0, 0],
        [0, 0, 0, 0, 34.42, 92.20, 0.002, 0.642],
        [0, 0, 0, 0, 0, 0, 316.23, 0.586],
    ]
)
#: (4.99) as printed.
K_X_PRINTED = np.array(
    [
        [-1429, -298.24, -972.34, -524.4, 0, 0, 0, 0],
        [0, 0, 0, 0, -1343.3, -277.6, -964.18, -510.34],
    ]
)
K_ETA_X_PRINTED = np.array([[1273.6, -502.36]])
K_ETA_Y_PRINTED = np.array([[1241, -522.4]])

#: Per-entry relative tolerance for the printed gains (the brief's must-show).
PRINTED_RTOL = 0.015


def assert_matches_printed(computed: np.ndarray, printed: np.ndarray, rtol: float) -> None:
    """Nonzero printed entries within ``rtol`` relative; printed zeros are zero."""
    assert computed.shape == printed.shape
    nonzero = printed != 0
    relative = np.abs(computed[nonzero] - printed[nonzero]) / np.abs(printed[nonzero])
    assert relative.max() < rtol, relative
    np.testing.assert_allclose(computed[~nonzero], 0.0, atol=1e-9)


# -- designs against the thesis --------------------------------------------------------------


def test_state_feedback_gain_reproduces_printed_4_47():
    assert_matches_printed(design_state_feedback()["K"], K_PRINTED, PRINTED_RTOL)


def test_stated_R_cannot_give_the_printed_x_position_gain():
    # LQR position gain is sqrt(q / r): the stated R = 0.0038 gives 512.99 on both axes,
    # the printed 500.00 on x needs R = 0.004 (docs/thesis-reproduction.md).
    K = lqr_gain(R_diag=R_DIAG_STATED)
    assert K[0, 2] == pytest.approx(-math.sqrt(1000 / 0.0038), rel=1e-9)
    assert K[1, 6] == pytest.approx(K_PRINTED[1, 6], rel=1e-4)
    assert abs(K[0, 2] - K_PRINTED[0, 2]) / 500.0 > 0.02
    assert design_state_feedback()["K"][0, 2] == pytest.approx(-500.0, rel=1e-9)


def test_estimator_gain_is_the_transpose_of_printed_4_48_where_reproducible():
    L = design_estimator()
    assert L.shape == (8, 4)
    printed = L_PRINTED_T.T
    # The dominant entries (angle -> angle, position -> position, angle -> angle rate).
    for (i, j), rtol in {
        (0, 0): 0.015,
        (2, 1): 0.015,
        (4, 2): 0.015,
        (5, 2): 0.015,
        (6, 3): 0.015,
        (7, 2): 0.015,
        (1, 0): 0.03,  # 90.33 vs the printed 92.87 (x axis does not fully reproduce)
    }.items():
        assert L[i, j] == pytest.approx(printed[i, j], rel=rtol), (i, j)
    # The printed y-axis 0.586 is ten times the computed 0.0586 (a misprint).
    assert L[7, 3] == pytest.approx(printed[7, 3] / 10, rel=0.015)
    # The axes are decoupled and the estimator error dynamics A - L C are stable.
    A, _, C = plant_matrices()
    np.testing.assert_allclose(L[:4, 2:], 0.0, atol=1e-9)
    np.testing.assert_allclose(L[4:, :2], 0.0, atol=1e-9)
    assert np.linalg.eigvals(A - L @ C).real.max() < -1.0


def test_reference_gain_is_the_position_gains_and_gives_unit_dc_gain():
    gains = design_state_feedback_tracking()
    K, K_r = gains["K"], gains["K_r"]
    # The thesis's statement K_r = [K_x(1,3) K_x(2,7)] (4.2.2.5), as a diagonal matrix.
    np.testing.assert_allclose(K_r, np.diag([K[0, 2], K[1, 6]]), rtol=1e-9, atol=1e-9)
    A, B, _ = plant_matrices()
    steady_state = -np.linalg.solve(A - B @ K, B @ K_r @ np.array([0.03, -0.02]))
    np.testing.assert_allclose(steady_state[[2, 6]], [0.03, -0.02], rtol=1e-9)
    np.testing.assert_allclose(steady_state[[0, 1, 3, 4, 5, 7]], 0.0, atol=1e-12)


def test_augmented_system_has_the_structure_of_4_98():
    A_bar, B_bar = augmented_matrices(omega=2.0)
    assert A_bar[1, 0] == -4.0 and A_bar[3, 2] == -4.0
    assert A_bar[0, 1] == 1.0 and A_bar[2, 3] == 1.0
    assert A_bar[1, 6] == 1.0 and A_bar[3, 10] == 1.0  # servo inputs e_x = x, e_y = y
    A, B, _ = plant_matrices()
    np.testing.assert_array_equal(A_bar[4:, 4:], A)
    np.testing.assert_array_equal(B_bar[4:], B)
    assert not B_bar[:4].any() and not A_bar[4:, :4].any()


def test_robust_tracking_gains_reproduce_printed_4_99():
    gains = design_robust_tracking()
    assert_matches_printed(gains["K_x"], K_X_PRINTED, PRINTED_RTOL)
    assert_matches_printed(gains["K_eta_x"], K_ETA_X_PRINTED, PRINTED_RTOL)
    assert_matches_printed(gains["K_eta_y"], K_ETA_Y_PRINTED, PRINTED_RTOL)
    assert gains["omega"] == 2.0


def test_robust_tracking_design_follows_omega():
    slow = design_robust_tracking(omega=0.5)
    fast = design_robust_tracking()
    assert not np.allclose(slow["K_eta_x"], fast["K_eta_x"], rtol=0.01)
    A_bar, B_bar = augmented_matrices(omega=0.5)
    K = np.zeros((2, 12))
    K[0, 0:2], K[1, 2:4], K[:, 4:] = slow["K_eta_x"], slow["K_eta_y"], slow["K_x"]
    assert np.linalg.eigvals(A_bar - B_bar @ K).real.max() < 0.0


# -- run-time pieces -------------------------------------------------------------------------


@pytest.mark.parametrize("h", [0.001, 0.008])
def test_rk4_transition_matches_the_matrix_exponential(h):
    A, B = axis_matrices(0.0714, 0.0241)
    L = axis_gain(design_estimator(), 0)
    F = A - L @ np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    G = np.hstack((B, L))
    Phi, Gamma = rk4_transition(F, G, h)
    augmented = np.zeros((7, 7))
    augmented[:4, :4], augmented[:4, 4:] = F, G
    exact = scipy.linalg.expm(augmented * h)
    np.testing.assert_allclose(Phi, exact[:4, :4], atol=1e-6)
    np.testing.assert_allclose(Gamma, exact[:4, 4:], atol=1e-6)


def test_estimator_converges_on_a_noiseless_linear_simulation():
    A, B = axis_matrices(0.04, 0.0239)
    h = 0.001
    exact = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 5))]]) * h)
    Phi, Gamma = exact[:4, :4], exact[:4, 4:]
    estimator = axis_estimators(design_estimator())[1]
    K_y = design_state_feedback()["K"][1, 4:]  # keeps the unstable plant bounded
    state = np.array([0.03, -0.1, 0.02, 0.05])  # vartheta, vartheta_dot, y, y_dot
    errors = []
    for k in range(6000):
        estimate = (estimator.angle, estimator.angle_rate, estimator.position, estimator.velocity)
        u = 0.5 * math.sin(3.0 * k * h) - K_y @ estimate
        estimator.update(u, state[0], state[2], h)
        state = Phi @ state + Gamma[:, 0] * u
        estimate = (estimator.angle, estimator.angle_rate, estimator.position, estimator.velocity)
        errors.append(np.abs(np.subtract(estimate, state)).max())
    assert errors[0] > 1e-3  # it starts wrong
    assert max(errors[-1000:]) < 1e-5  # and converges (slowest error pole about -2.3 1/s)


def test_estimator_reset_and_bad_input():
    A, B = axis_matrices(0.0714, 0.0241)
    estimator = AxisEstimator(A, B, axis_gain(design_estimator(), 0))
    estimator.update(1.0, 0.1, 0.0, 0.001)
    assert estimator.angle != 0.0
    estimator.reset()
    assert (estimator.angle, estimator.angle_rate, estimator.position) == (0.0, 0.0, 0.0)
    coupled = design_estimator()
    coupled[0, 3] = 1.0
    with pytest.raises(ValueError, match="couples"):
        axis_gain(coupled, 0)
    with pytest.raises(ValueError, match="8 and R_diag 4"):
        design_estimator(Q_diag=(1.0,) * 4)
    with pytest.raises(ValueError, match="positive"):
        rk4_transition(A, B, 0.0)
    with pytest.raises(ValueError, match=r"\(2, 8\)"):
        StateFeedbackLaw(np.zeros((2, 4)), design_estimator())


# -- closed loops on the nonlinear plant, direct calls ---------------------------------------


def camera_loop(law, stop_time, reference=lambda t: (0.0, 0.0), period=0.008, delay=0.008):
    """Plant stepped at 1 ms, angles sampled every ``period`` and delivered ``delay`` later.

    Returns time, plant states (n, 8) and the reference (n, 2).
    """
    h = 0.001
    plant = PendulumModel(PendulumParameters(), [math.radians(1.72), 0, 0, 0] * 2)  # 4.2.1.5
    steps, every, late = round(stop_time / h), round(period / h), round(delay / h)
    frames: list[tuple[int, float, float]] = []
    psi = vartheta = 0.0
    states, refs = np.zeros((steps, 8)), np.zeros((steps, 2))
    for k in range(steps):
        state = plant.state
        if k % every == 0:
            frames.append((k + late, state[0], state[4]))
        while frames and frames[0][0] <= k:
            _, psi, vartheta = frames.pop(0)
        r_x, r_y = reference(k * h)
        V_x, V_y = law.step(psi, vartheta, state[2], state[6], r_x, r_y, h)
        states[k], refs[k] = state, (r_x, r_y)
        plant.step(V_x, V_y, h)
    return np.arange(steps) * h, states, refs


def test_state_feedback_regulates_the_nonlinear_plant_with_camera_delay():
    gains = design_state_feedback()
    time, states, _ = camera_loop(StateFeedbackLaw(gains["K"], gains["L"]), 10.0)
    last = time > 5.0
    assert np.degrees(np.abs(states[last][:, [0, 4]]).max()) < 0.01
    assert np.abs(states[last][:, [2, 6]]).max() < 1e-4
    assert np.degrees(np.abs(states[:, 0]).max()) < 5.0


def test_robust_tracking_follows_the_circle_on_the_nonlinear_plant():
    gains = design_robust_tracking()
    law = RobustTrackingLaw(gains["K_x"], gains["K_eta_x"], gains["K_eta_y"], gains["L"])

    def circle(t):  # (4.94)/(4.95) from t = 0, omega = 2 rad/s, R = 0.05 m
        return 0.05 * math.cos(2.0 * t), 0.05 * math.sin(2.0 * t)

    time, states, refs = camera_loop(law, 25.0, circle)
    last = time > 15.0
    error = np.hypot(*(states[last][:, [2, 6]] - refs[last]).T)
    assert np.sqrt(np.mean(error**2)) < 1e-4
    # State feedback with K_r on the same circle lags far behind (4.2.2.5).
    tracking = design_state_feedback_tracking()
    law = StateFeedbackLaw(tracking["K"], tracking["L"], tracking["K_r"])
    time, states, refs = camera_loop(law, 25.0, circle)
    error = np.hypot(*(states[last][:, [2, 6]] - refs[last]).T)
    assert np.sqrt(np.mean(error**2)) > 0.02


# -- closed loops through the FMUs (master, camera in image mode, nonlinear plant) -----------


@functools.cache
def fmu_run(scenario: str, controller: str):
    """One run of a shipped scenario with ``controller``, shared by the tests below."""
    return run_scenario(SCENARIOS / f"{scenario}.yaml", controller=controller, write=False)


def test_state_feedback_regulation_through_the_fmus():
    result = fmu_run("regulation", "state_feedback")
    columns = result.columns
    last = columns["time"] >= columns["time"][-1] - 5.0
    assert not result.metrics["fell"]
    for angle in ("plant.psi", "plant.vartheta"):
        assert math.degrees(np.sqrt(np.mean(columns[angle][last] ** 2))) < 0.1
    for position in ("plant.x", "plant.y"):
        assert np.abs(columns[position][last]).max() < 2e-3
    assert result.metrics["max_abs_psi_deg"] < 5.0


def test_state_feedback_holds_the_pendulum_on_circle_ramp():
    result = fmu_run("circle_ramp", "state_feedback")
    assert not result.metrics["fell"]
    assert result.columns["time"][-1] == pytest.approx(120.0)


def circle_error(result) -> tuple[np.ndarray, np.ndarray]:
    """Time and distance of the cart from the reference [s, m]."""
    c = result.columns
    return c["time"], np.hypot(c["plant.x"] - c["reference.r_x"], c["plant.y"] - c["reference.r_y"])


def test_robust_tracking_follows_the_circle_through_the_fmus():
    result = fmu_run("circle_ramp", "robust_tracking")
    assert not result.metrics["fell"]
    time, error = circle_error(result)
    assert time[-1] == pytest.approx(120.0)
    assert np.sqrt(np.mean(error[time > 60.0] ** 2)) < 1e-3


def test_state_feedback_tracking_reaches_the_ramp_end_but_lags_on_the_circle():
    result = fmu_run("circle_ramp", "state_feedback_tracking")
    assert not result.metrics["fell"]
    time, error = circle_error(result)
    # K_r gives unit DC gain: at the end of the ramp the cart stands at (R, 0) = (0.05, 0).
    assert error[(time > 25.0) & (time < 30.0)].max() < 2e-3
    # On the circle at 2 rad/s it cannot follow (4.2.2.5): centimetres of error.
    assert np.sqrt(np.mean(error[time > 60.0] ** 2)) > 0.02
