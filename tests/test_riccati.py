"""Every LQR-based gain against an independent Riccati solve (scipy.linalg) of the weights
the thesis states, written here from its text, on (4.42) written here from its print.

The designs use python-control (``control.lqr``/``lqe``); these tests solve the algebraic
Riccati equations with SciPy instead, K = R^-1 B^T P, and hold the design to 1e-6.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from pendulum3d.controllers.estimator import design_estimator
from pendulum3d.controllers.feedback_linearization import design_v_gain, itae_step_matrices
from pendulum3d.controllers.mrac import canonical_transformation, design_mrac
from pendulum3d.controllers.robust_tracking import augmented_matrices, design_robust_tracking
from pendulum3d.controllers.state_feedback import (
    design_state_feedback,
    design_state_feedback_tracking,
)

#: Nominal plant of 4.2.1.5 / 3.3 [Bro06]: l [m], g [m/s^2], tau [s], K [m/(V s)].
L_ROD, G = 0.5, 9.81
TAU_X, K_X, TAU_Y, K_Y = 0.0714, 0.0241, 0.04, 0.0239
RTOL = 1e-6


def printed_4_42() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A, B, C of (4.42) as printed, state (psi, psi', x, x', vartheta, vartheta', y, y')."""
    l, g = L_ROD, G
    A = np.zeros((8, 8))
    B = np.zeros((8, 2))
    for offset, column, tau, K in ((0, 0, TAU_X, K_X), (4, 1, TAU_Y, K_Y)):
        A[offset, offset + 1] = 1.0
        A[offset + 1, offset] = g / l
        A[offset + 1, offset + 3] = 1.0 / (l * tau)
        A[offset + 2, offset + 3] = 1.0
        A[offset + 3, offset + 3] = -1.0 / tau
        B[offset + 1, column] = -K / (l * tau)
        B[offset + 3, column] = K / tau
    C = np.zeros((4, 8))
    C[[0, 1, 2, 3], [0, 2, 4, 6]] = 1.0
    return A, B, C


def riccati_gain(A, B, Q_diag, R_diag) -> np.ndarray:
    """K = R^-1 B^T P with P from the continuous algebraic Riccati equation."""
    Q, R = np.diag(np.asarray(Q_diag, float)), np.diag(np.atleast_1d(np.asarray(R_diag, float)))
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


#: 4.2.1.2 [Bro06]: Q weights the angles by 30 and the cart positions by 1000; R 0.0038 on y
#: and 0.004 on x (the value that gives the printed 500.00, docs/thesis-reproduction.md).
STATE_FEEDBACK_Q = (30, 0, 1000, 0, 30, 0, 1000, 0)
STATE_FEEDBACK_R = (0.004, 0.0038)


def test_state_feedback_gain_4_47_is_the_riccati_solution():
    A, B, _ = printed_4_42()
    expected = riccati_gain(A, B, STATE_FEEDBACK_Q, STATE_FEEDBACK_R)
    np.testing.assert_allclose(design_state_feedback()["K"], expected, rtol=RTOL, atol=1e-9)
    np.testing.assert_allclose(
        design_state_feedback_tracking()["K"], expected, rtol=RTOL, atol=1e-9
    )


def test_estimator_gain_4_48_is_the_dual_riccati_solution():
    """L = P C^T R^-1, P of the filter Riccati equation (A^T, C^T), G = I."""
    A, _, C = printed_4_42()
    Q = np.diag([10.0, 10.0, 1000.0, 10.0, 10.0, 10.0, 1000.0, 10.0])
    R = np.diag([0.01] * 4)
    P = scipy.linalg.solve_continuous_are(A.T, C.T, Q, R)
    np.testing.assert_allclose(design_estimator(), P @ C.T @ np.linalg.inv(R), rtol=RTOL)


def test_robust_tracking_gains_4_99_are_the_riccati_solution():
    """4.2.2.3: Q = 1e3 diag(10, 0, 10, 0, 1, 0, 1, 0, 1, 0, 1, 0), R = 0.0038 I, on (4.98)."""
    A_bar, B_bar = augmented_matrices(omega=2.0)
    A, B, _ = printed_4_42()
    np.testing.assert_allclose(A_bar[4:, 4:], A, rtol=1e-12)
    np.testing.assert_allclose(B_bar[4:], B, rtol=1e-12)
    Q = 1e3 * np.array([10, 0, 10, 0, 1, 0, 1, 0, 1, 0, 1, 0], dtype=float)
    K = riccati_gain(A_bar, B_bar, Q, (0.0038, 0.0038))
    gains = design_robust_tracking()
    np.testing.assert_allclose(gains["K_x"], K[:, 4:], rtol=RTOL)
    np.testing.assert_allclose(gains["K_eta_x"], K[0:1, 0:2], rtol=RTOL)
    np.testing.assert_allclose(gains["K_eta_y"], K[1:2, 2:4], rtol=RTOL)
    np.testing.assert_allclose(K[0, 2:4], 0.0, atol=1e-6)  # the x voltage ignores eta_y


def test_feedback_linearization_v_gain_4_61_is_the_riccati_solution():
    """4.2.1.3: v = -K_v z on the ITAE model (4.59) at omega_n = 5.8, Q = diag(10, 1, 10, 1),
    R = 1."""
    A, B = itae_step_matrices(5.8)
    expected = riccati_gain(A, B, (10, 1, 10, 1), (1.0,))
    np.testing.assert_allclose(design_v_gain(), expected, rtol=RTOL)


@pytest.mark.parametrize("name, tau, K", [("K_psi_x", TAU_X, K_X), ("K_vartheta_y", TAU_Y, K_Y)])
def test_mrac_initial_gains_4_72_are_the_riccati_solution(name, tau, K):
    """4.2.1.4: the initial gains by LQR on the canonical form (4.70), Q = diag(5000, 0, 1, 0),
    R = 0.0038, input of the ITAE reference model (4.65) at 20 rad/s."""
    _, A_p = canonical_transformation(tau, K, L_ROD, G)
    _, B_m = itae_step_matrices(20.0)
    expected = riccati_gain(A_p, B_m, (5000, 0, 1, 0), (0.0038,))
    np.testing.assert_allclose(design_mrac()[name], expected, rtol=RTOL)
