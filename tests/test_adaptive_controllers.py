"""PID (4.2.1.1), feedback linearization (4.2.1.3, 4.2.2.4) and MRAC (4.2.1.4, 4.2.2.2)."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal
import yaml

from pendulum3d.controllers.feedback_linearization import (
    FeedbackLinearizationMracLaw,
    LinearizedAxis,
    OutputTrackingMrac,
    design_feedback_linearization,
    design_feedback_linearization_mrac,
    design_v_gain,
    itae_ramp_matrices,
    itae_step_matrices,
    sinc,
    state_dependent_matrices,
    transformation_matrix,
)
from pendulum3d.controllers.linear_model import NominalPlant
from pendulum3d.controllers.mrac import (
    MracAxis,
    MracTrackingLaw,
    canonical_transformation,
    design_mrac,
    design_mrac_tracking,
    lyapunov_matrix,
)
from pendulum3d.controllers.pid import PidAxis, compensator_matrices, design_pid
from pendulum3d.cosim.run import run_scenario
from tests.conftest import SCENARIOS
from tests.test_lqr_controllers import camera_loop

PLANT = NominalPlant()
AXES = ((PLANT.tau_x, PLANT.K_x), (PLANT.tau_y, PLANT.K_y))

#: (4.61)/(4.64), (4.72), (4.76) as printed.
K_V_PRINTED = np.array([[0.353, 2.352, 2.656, 0.003]])
K_PSI_X_PRINTED = np.array([[1147.10, 940.75, 213.19, 12.14]])
K_VARTHETA_Y_PRINTED = np.array([[1147.10, 1474.40, 324.87, 10.70]])


def relative_difference(computed, printed) -> np.ndarray:
    return np.abs(np.asarray(computed) - printed) / np.abs(printed)


# -- the linearization 4.1.1 / 4.2.1.3 ---------------------------------------------------------


def test_sinc_is_continuous_through_zero():
    assert sinc(0.0) == 1.0
    for angle in (1e-9, 9.9e-5, 1e-4, 1.01e-4, 0.03, -0.5):
        assert sinc(angle) == pytest.approx(math.sin(angle) / angle, rel=1e-15, abs=1e-15)


@pytest.mark.parametrize("angle", [0.0, 0.03, -0.2])
@pytest.mark.parametrize(("tau", "K"), AXES)
def test_transformation_from_4_7_is_the_printed_4_57(angle, tau, K):
    l, g = PLANT.l, PLANT.g
    A, b = state_dependent_matrices(angle, tau, K, l, g)
    beta = K * math.cos(angle) / (l * tau)
    a_kappa = K * g * sinc(angle) / (l * tau)
    printed = np.array(  # (4.57) / (4.62)
        [
            [0, 0, -beta, 0],
            [0, 0, 0, -beta],
            [-a_kappa, 0, K / tau, 0],
            [0, -a_kappa, 0, K / tau],
        ]
    )
    T = transformation_matrix(A, b)
    np.testing.assert_allclose(T, printed, rtol=1e-12, atol=1e-12)
    # The canonical form (4.10)-(4.12) with the coefficients of (4.56).
    a = g * sinc(angle) / l
    A_z = np.linalg.solve(T, A @ T)
    np.testing.assert_allclose(A_z[3], [0.0, a / tau, a, -1.0 / tau], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(A_z[:3], np.eye(4)[1:], atol=1e-9)
    np.testing.assert_allclose(np.linalg.solve(T, b).ravel(), [0, 0, 0, 1], atol=1e-12)


@pytest.mark.parametrize(("tau", "K"), AXES)
def test_linearizing_law_leaves_the_itae_model_4_59(tau, K):
    """With v = 0 the frozen-T closed loop is z' = A_itae z, at any state (4.17)."""
    l, g = PLANT.l, PLANT.g
    law = LinearizedAxis(tau, K, l, g, 5.8, (0.0, 0.0, 0.0, 0.0))
    A_itae, _ = itae_step_matrices(5.8)
    rng = np.random.default_rng(1)
    for _ in range(5):
        X = rng.uniform(-1, 1, 4) * (0.1, 0.5, 0.05, 0.2)
        A, b = state_dependent_matrices(X[0], tau, K, l, g)
        T = transformation_matrix(A, b)
        u = law.voltage(*X, 0.0)
        z = np.linalg.solve(T, X)
        z_dot = np.linalg.solve(T, A @ X + b.ravel() * u)
        np.testing.assert_allclose(z_dot, A_itae @ z, rtol=1e-9, atol=1e-9 * np.abs(z).max())
    # A positive angle needs a positive voltage (cart moves under the ball).
    assert law.voltage(0.01, 0.0, 0.0, 0.0, 0.0) > 0.0


def test_v_gain_is_the_lqr_of_the_stated_weights_not_the_printed_4_61():
    K_v = design_v_gain()
    A, B = itae_step_matrices(5.8)
    Q, R = np.diag([10.0, 1.0, 10.0, 1.0]), 1.0
    S = scipy.linalg.solve_continuous_are(A, B, Q, R)
    np.testing.assert_allclose(K_v, B.T @ S / R, rtol=1e-8)
    # docs/thesis-reproduction.md: the printed gain does not follow from these weights.
    assert relative_difference(K_v, K_V_PRINTED).max() > 0.5
    gains = design_feedback_linearization()
    np.testing.assert_array_equal(gains["K_v_x"], gains["K_v_y"])
    assert gains["L"].shape == (8, 4)


# -- MRAC 4.2.1.4 ---------------------------------------------------------------------------


def closed_form_P_4_67(w: float, q) -> np.ndarray:
    """(4.67) as printed."""
    q1, q2, q3, q4 = q
    p11 = 18587 * q1 / (8420 * w) + 370 * w * q2 / 1263 + 175 * w**3 * q3 / 1263
    p11 += 75 * w**5 * q4 / 421
    p12 = 9747 * q1 / (4210 * w**2) + 245 * q2 / 842 + 315 * w**2 * q3 / 842
    p12 += 405 * w**4 * q4 / 842
    p13 = 33923 * q1 / (25260 * w**3) + 175 * q2 / (1263 * w) + 75 * w * q3 / 421
    p13 += 590 * w**3 * q4 / 1263
    p14 = q1 / (2 * w**4)
    p22 = 81679 * q1 / (25260 * w**3) + 2767 * q2 / (1684 * w) + 6583 * w * q3 / 5052
    p22 += 7261 * w**3 * q4 / 5052
    p23 = 4403 * q1 / (2105 * w**4) + 833 * q2 / (842 * w**2) + 325 * q3 / 421
    p23 += 1377 * w**2 * q4 / 842
    p24 = 361 * q1 / (421 * w**5) + 370 * q2 / (1263 * w**3) + 175 * q3 / (1263 * w)
    p24 += 75 * w * q4 / 421
    p33 = 18067 * q1 / (12630 * w**5) + 1329 * q2 / (1684 * w**3) + 6329 * q3 / (5052 * w)
    p33 += 12227 * w * q4 / 5052
    p34 = 259 * q1 / (421 * w**6) + 245 * q2 / (842 * w**4) + 315 * q3 / (842 * w**2)
    p34 += 405 * q4 / 842
    p44 = 370 * q1 / (1263 * w**7) + 175 * q2 / (1263 * w**5) + 75 * q3 / (421 * w**3)
    p44 += 590 * q4 / (1263 * w)
    return np.array(
        [
            [p11, p12, p13, p14],
            [p12, p22, p23, p24],
            [p13, p23, p33, p34],
            [p14, p24, p34, p44],
        ]
    )


@pytest.mark.parametrize(("w", "q"), [(20.0, (1, 1, 1, 1)), (7.0, (3.0, 0.5, 2.0, 0.1))])
def test_lyapunov_P_matches_the_closed_form_4_67(w, q):
    """Exact agreement up to the solver's round-off (P spans 11 decades at 20 rad/s)."""
    A_m, _ = itae_step_matrices(w)
    np.testing.assert_allclose(lyapunov_matrix(A_m, q), closed_form_P_4_67(w, q), rtol=1e-6)


@pytest.mark.parametrize(("w", "q"), [(20.0, (1, 1)), (3.0, (2.0, 0.25))])
def test_lyapunov_P_matches_the_closed_form_4_84(w, q):
    q1, q2 = q
    printed = np.array(  # (4.84)
        [
            [281 * q1 / (160 * w) + 5 * w * q2 / 32, q1 / (2 * w**2)],
            [q1 / (2 * w**2), 5 * q1 / (32 * w**3) + 5 * q2 / (32 * w)],
        ]
    )
    A_m, _ = itae_ramp_matrices(w)
    np.testing.assert_allclose(lyapunov_matrix(A_m, q), printed, rtol=1e-12)


@pytest.mark.parametrize(("tau", "K"), AXES)
def test_canonical_form_is_the_printed_4_70_and_4_71(tau, K):
    l, g = PLANT.l, PLANT.g
    T, A_p = canonical_transformation(tau, K, l, g)
    printed_A_p = np.diag(np.ones(3), 1)
    printed_A_p[3] = [0.0, g / (l * tau), g / l, -1.0 / tau]  # (4.70)
    np.testing.assert_allclose(A_p, printed_A_p, atol=1e-9)
    printed_T = np.array(  # (4.71), with T[2, 2] = +K/tau (printed -K/tau, a typo)
        [
            [0, 0, -K / (l * tau), 0],
            [0, 0, 0, -K / (l * tau)],
            [-g * K / (l * tau), 0, K / tau, 0],
            [0, -g * K / (l * tau), 0, K / tau],
        ]
    )
    np.testing.assert_allclose(T, printed_T, rtol=1e-12)


def test_initial_mrac_gains_against_4_72_and_4_76():
    gains = design_mrac()
    # y axis (4.76): reproduces within 1.2 % per entry.
    assert relative_difference(gains["K_vartheta_y"], K_VARTHETA_Y_PRINTED).max() < 0.012
    # x axis (4.72): only the first entry, sqrt(5000 / 0.0038), follows.
    assert gains["K_psi_x"][0, 0] == pytest.approx(math.sqrt(5000 / 0.0038))
    assert relative_difference(gains["K_psi_x"], K_PSI_X_PRINTED)[0, 0] < 1e-4
    assert relative_difference(gains["K_psi_x"], K_PSI_X_PRINTED)[0, 1] > 0.05
    np.testing.assert_array_equal(gains["gamma"], [[1e3] * 4])
    assert gains["omega_n"] == 20.0


def test_mrac_axis_adapts_by_4_68():
    gains = design_mrac()
    T, _ = canonical_transformation(PLANT.tau_x, PLANT.K_x)
    gamma = np.array([1e3, 2e3, 3e3, 4e3])  # distinct rates: each gain its own
    axis = MracAxis(T, gains["P"], gamma, gains["K_psi_x"])
    X = np.array([0.02, -0.1, 0.01, 0.03])  # every z_i nonzero
    z = np.linalg.solve(T, X)
    assert np.abs(z).min() > 1e-4
    K_0 = gains["K_psi_x"].ravel()
    h = 0.001
    u = axis.step(*X, h)
    assert u == pytest.approx(-K_0 @ z)  # (4.69)
    e = -z  # reference model at rest
    K_dot = -(e @ gains["P"][:, 3]) * gamma * z  # (4.68)
    np.testing.assert_allclose(np.array(axis.K) - K_0, h * K_dot, rtol=1e-6, atol=1e-12)
    axis.reset()
    np.testing.assert_array_equal(axis.K, K_0)


# -- MRAC tracking 4.2.2.2 and output tracking 4.2.2.4 ----------------------------------------


def test_mrac_tracking_starts_from_the_state_feedback_tracker():
    gains = design_mrac_tracking()
    # U = K_r R - K X (4.77) written as (4.81): K_x = -K[x, x'], K_r = -K_x(1, 3).
    assert gains["K_x"][0, 0] == pytest.approx(500.0, rel=1e-9)  # sqrt(1000 / 0.004)
    assert gains["K_r_x"] == pytest.approx(-gains["K_x"][0, 0], rel=1e-9)
    assert gains["K_r_y"] == pytest.approx(-gains["K_y"][0, 0], rel=1e-9)
    assert gains["K_psi"][0, 0] > 0 and gains["K_vartheta"][0, 0] > 0
    np.testing.assert_array_equal(gains["gamma_cart"], [[3e4] * 3])
    np.testing.assert_array_equal(gains["gamma_angle"], [[2e4] * 3])


def test_output_tracking_reference_model_has_unit_dc_gain():
    A_m, B_m = itae_ramp_matrices(20.0)
    mrac = OutputTrackingMrac(20.0, (0.0,) * 4, (0.0,) * 4)
    h, r = 0.001, 0.05
    x_m = []
    for _ in range(2000):
        mrac.step(r, 0.0, h)
        x_m.append(mrac.model.x_m)
    system = scipy.signal.StateSpace(A_m, B_m, [[1.0, 0.0]], [[0.0]])
    t = h * np.arange(2001)
    _, expected, _ = scipy.signal.lsim(system, np.full(2001, r), t, interp=False)
    np.testing.assert_allclose(x_m, expected[1:], rtol=1e-6, atol=1e-9)
    assert x_m[-1] == pytest.approx(r, rel=1e-3)


def test_output_tracking_gains_follow_4_102():
    T_bar, T = (2.0, 3.0, 5.0, 7.0), (11.0, 13.0, 17.0, 19.0)
    mrac = OutputTrackingMrac(20.0, T_bar, T)
    mrac.model.x_m, mrac.model.x_m_dot, mrac.K_I = 0.01, 0.2, [1.0, 2.0, 3.0, 4.0]
    r, output, h = 0.03, 0.004, 0.001
    e = 0.01 - output
    w = np.array([0.01, 0.2, r, e])
    K = e * w * T_bar + np.array([1.0, 2.0, 3.0, 4.0])
    assert mrac.step(r, output, h) == pytest.approx(-(K @ w))  # sign: see the class doc
    np.testing.assert_allclose(mrac.K_I, [1.0, 2.0, 3.0, 4.0] + h * e * w * np.array(T))


def test_feedback_linearization_mrac_design_has_the_thesis_weights():
    gains = design_feedback_linearization_mrac()
    np.testing.assert_array_equal(gains["T_bar"], [[2e4] * 4])
    np.testing.assert_array_equal(gains["T"], [[3e4] * 4])
    assert (gains["omega_n"], gains["omega_m"]) == (5.8, 20.0)
    law = FeedbackLinearizationMracLaw(gains["L"])
    V = law.step(0.01, -0.01, 0.0, 0.0, 0.0, 0.0, 0.001)
    assert V[0] == 0.0 and V[1] == 0.0  # estimates start at rest
    V = law.step(0.01, -0.01, 0.0, 0.0, 0.0, 0.0, 0.001)
    assert V[0] > 0.0 > V[1]


# -- PID 4.2.1.1 ------------------------------------------------------------------------------


def pid_loop_poles(compensated: str, delay: float = 0.012) -> np.ndarray:
    """Closed-loop poles of one axis (x) of (4.42) with the PID of 4.2.1.5.

    ``compensated`` says where C(s) sits: "angle", "both", "position" or "none".
    """
    s = control.tf("s")
    l, g, tau, K = PLANT.l, PLANT.g, PLANT.tau_x, PLANT.K_x
    P_psi = -K * s / ((l * s**2 - g) * (tau * s + 1))  # (4.43) over V, simplified
    P_x = K / (s * (tau * s + 1))  # (3.37)
    G_angle = (-10 * s**2 - 1100 * s - 100) / s
    G_position = (-360 * s - 20) / s
    C = (s + 6) ** 2 / ((s + 1) * (s + 15))
    D = control.tf(*control.pade(delay, 5))
    c_angle = C if compensated in ("angle", "both") else 1
    c_position = C if compensated in ("position", "both") else 1
    loop = c_angle * G_angle * D * P_psi + c_position * G_position * P_x
    return control.feedback(1, control.minreal(loop, verbose=False)).poles()


def test_pid_structure_is_the_one_that_holds_with_the_camera_delay():
    assert pid_loop_poles("angle").real.max() < -0.05
    for other in ("both", "position", "none"):
        assert pid_loop_poles(other).real.max() > 0.1, other


def test_pid_design_and_compensator():
    gains = design_pid()
    assert [gains[k] for k in ("z_1", "z_2", "p_1", "p_2")] == [6.0, 6.0, 1.0, 15.0]
    assert [gains[f"{k}_angle"] for k in ("K_P", "K_D", "K_I")] == [-1100.0, -10.0, -100.0]
    assert [gains[f"{k}_position"] for k in ("K_P", "K_D", "K_I")] == [-360.0, 0.0, -20.0]
    F, G, (c_0, c_1) = compensator_matrices(6.0, 6.0, 1.0, 15.0)
    C = control.ss(F, G, [[c_0, c_1]], [[1.0]])
    for w in (0.0, 1.0, 10.0):
        expected = (1j * w + 6) ** 2 / ((1j * w + 1) * (1j * w + 15))
        assert complex(C(1j * w)) == pytest.approx(expected)


def test_pid_axis_signs_and_compensator_dc_gain():
    axis = PidAxis((6.0, 6.0, 1.0, 15.0), (-1100.0, -10.0, -100.0), (-360.0, 0.0, -20.0))
    assert axis.step(0.01, 0.0, 0.0, 0.0, 0.0, 0.001) == pytest.approx(11.0)
    axis.reset()
    assert axis.step(0.0, 0.0, 0.01, 0.0, 0.0, 0.001) == pytest.approx(3.6)
    # Without the integral, a constant angle settles to C(0) = 36/15 times K_P angle.
    axis = PidAxis((6.0, 6.0, 1.0, 15.0), (-1100.0, -10.0, 0.0), (-360.0, 0.0, -20.0))
    for _ in range(20000):
        V = axis.step(1e-3, 0.0, 0.0, 0.0, 0.0, 0.001)
    assert V == pytest.approx(36.0 / 15.0 * 1.1, rel=1e-6)


# -- closed loops through the FMUs (camera in the loop) ---------------------------------------


def scenario(name: str, controller: str, **overrides) -> dict:
    document = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())
    document["camera"]["mode"] = "geometric"
    document["controller"] = {"name": controller, **overrides}
    return document


@pytest.mark.parametrize("controller", ["pid", "feedback_linearization", "mrac"])
def test_regulators_keep_the_pendulum_up_and_the_cart_centred(controller, fmu_dir):
    result = run_scenario(scenario("regulation", controller), fmu_dir=fmu_dir, write=False)
    columns = result.columns
    last = columns["time"] >= columns["time"][-1] - 5.0
    assert not result.metrics["fell"]
    for angle in ("plant.psi", "plant.vartheta"):
        assert math.degrees(np.sqrt(np.mean(columns[angle][last] ** 2))) < 0.15
    for position in ("plant.x", "plant.y"):
        assert np.abs(columns[position][last]).max() < 3e-3
    # The angles stay small on the way (4.2.1.5's figures: a few degrees at most).
    assert result.metrics["max_abs_psi_deg"] < 5.0


@pytest.mark.parametrize("controller", ["mrac_tracking", "feedback_linearization_mrac"])
def test_trackers_hold_the_pendulum_on_the_circle(controller, fmu_dir):
    result = run_scenario(scenario("circle_ramp", controller), fmu_dir=fmu_dir, write=False)
    assert not result.metrics["fell"]
    assert result.columns["time"][-1] == pytest.approx(120.0)
    columns = result.columns
    # After the ramp (t = 25..30 s) the cart has reached (R, 0) = (0.05, 0) within 1 cm.
    ramp_end = (columns["time"] > 25.0) & (columns["time"] < 30.0)
    assert np.abs(columns["plant.x"][ramp_end] - 0.05).max() < 1e-2


def test_laws_reject_gains_of_the_wrong_size():
    gains = design_mrac()
    T, _ = canonical_transformation(PLANT.tau_x, PLANT.K_x)
    with pytest.raises(ValueError, match="expected 4 values"):
        MracAxis(T, gains["P"], (1e3, 1e3, 1e3), gains["K_psi_x"])
    with pytest.raises(ValueError):
        LinearizedAxis(PLANT.tau_x, PLANT.K_x, PLANT.l, PLANT.g, 5.8, (1.0, 2.0, 3.0))
    with pytest.raises(ValueError):
        PidAxis((6.0, 6.0, 1.0), (-1100.0, -10.0, -100.0), (-360.0, 0.0, -20.0))


def test_mrac_tracking_adapts_K_r_as_4_86_says_on_the_ramp():
    """On a ramp along x, K_r_x moves by the integral of (4.86),
    dK_r/dt = -(p12 e_x + p22 e_x') gamma r_x with e_x = x_m - x, evaluated here on the run's
    cart states and the reference model (4.82) simulated by scipy; K_r_y (r_y = 0) stays."""
    gains = design_mrac_tracking()
    law = MracTrackingLaw(
        gains["K_x"], gains["K_psi"], gains["K_r_x"], gains["K_y"], gains["K_vartheta"],
        gains["K_r_y"], gains["P"], gains["gamma_cart"], gains["gamma_angle"], gains["L"],
        gains["omega_n"],
    )  # fmt: skip
    time, states, refs = camera_loop(law, 6.0, lambda t: (min(0.01 * t, 0.05), 0.0))
    omega = 20.0  # 4.2.2.5, the unit-DC-gain ITAE model of (4.82)
    model = scipy.signal.StateSpace(
        [[0.0, 1.0], [-omega * omega, -3.2 * omega]],
        [[0.0], [omega * omega]],
        np.eye(2),
        np.zeros((2, 1)),
    )
    _, x_m, _ = scipy.signal.lsim(model, refs[:, 0], time)
    P, gamma = np.asarray(gains["P"]), float(np.ravel(gains["gamma_cart"])[0])
    e, e_dot = x_m[:, 0] - states[:, 2], x_m[:, 1] - states[:, 3]
    predicted = -np.sum((P[0, 1] * e + P[1, 1] * e_dot) * gamma * refs[:, 0]) * 0.001
    moved = law._x_law.K[4] - gains["K_r_x"]  # K_r is internal: the FMU has no output for it
    assert predicted > 1e-3  # the cart lags its model: (4.86) raises K_r here
    assert moved == pytest.approx(predicted, rel=0.05)
    assert law._y_law.K[4] == gains["K_r_y"]
