"""Robust tracking (Davison servo-compensator) of 4.1.3 and 4.2.2.3.

Each cart axis gets a servo-compensator ``eta' = A~ eta + B~ e`` (4.34) with
``A~ = [[0, 1], [-omega^2, 0]]`` (4.96)/(4.97), the internal model of the circle
(4.94)/(4.95), driven by the position error ``e = y - y_ref`` (4.33).  The LQR gain of
the 12-state augmented system (4.98) gives ``u = -K_x xhat - K_eta eta`` (4.37), with the
plant state estimated by the full-order estimator (4.48).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pendulum3d.controllers.estimator import (
    NOMINAL_PLANT,
    EstimatedLaw,
    TransitionCache,
    design_estimator,
)
from pendulum3d.controllers.linear_model import NominalPlant, plant_matrices
from pendulum3d.controllers.state_feedback import ESTIMATOR_Q_DIAG, ESTIMATOR_R_DIAG, POSITION_C

#: State weights of 4.2.2.3 for the state order of (4.98):
#: (eta_x, eta_x_dot, eta_y, eta_y_dot, psi, psi_dot, x, x_dot, vartheta, ..., y_dot).
Q_DIAG = tuple(1e3 * q for q in (10, 0, 10, 0, 1, 0, 1, 0, 1, 0, 1, 0))
#: Input weights of 4.2.2.3.
R_DIAG = (0.0038, 0.0038)
#: Angular velocity of the circle the servo-compensators are designed for [rad/s] (4.2.2.5).
OMEGA = 2.0


def servo_matrices(omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Servo-compensator of one axis in controllable canonical form (4.34), (4.96).

    Returns
    -------
    A_tilde : ndarray, shape (2, 2)
    B_tilde : ndarray, shape (2, 1)
    """
    return np.array([[0.0, 1.0], [-(omega**2), 0.0]]), np.array([[0.0], [1.0]])


def servo_augmented(
    A_tilde: np.ndarray, B_tilde: np.ndarray, plant: NominalPlant = NOMINAL_PLANT
) -> tuple[np.ndarray, np.ndarray]:
    """``A_bar``, ``B_bar`` of (4.35)/(4.36): a servo-compensator on x and on y, then (4.42).

    Parameters
    ----------
    A_tilde : array_like, shape (q, q)
    B_tilde : array_like, shape (q, 1)
        Servo-compensator of one axis (4.34), driven by that axis's cart position.
    plant : NominalPlant

    Returns
    -------
    A_bar : ndarray, shape (2 q + 8, 2 q + 8)
        ``[[A~ (x2, block diagonal), B~ C], [0, A]]``, no disturbance: the servo states
        of x, then of y, then the plant state of (4.42).
    B_bar : ndarray, shape (2 q + 8, 2)
    """
    A, B, _ = plant_matrices(plant)
    order = A_tilde.shape[0]
    servo_states = 2 * order
    A_bar = np.zeros((servo_states + 8, servo_states + 8))
    B_bar = np.zeros((servo_states + 8, 2))
    for axis in (0, 1):
        servo = slice(order * axis, order * (axis + 1))
        A_bar[servo, servo] = A_tilde
        A_bar[servo, servo_states:] = B_tilde @ POSITION_C[axis : axis + 1]
    A_bar[servo_states:, servo_states:] = A
    B_bar[servo_states:] = B
    return A_bar, B_bar


def augmented_matrices(
    plant: NominalPlant = NOMINAL_PLANT, omega: float = OMEGA
) -> tuple[np.ndarray, np.ndarray]:
    """``A_bar`` (12, 12), ``B_bar`` (12, 2) of (4.98): :func:`servo_augmented` with the
    servo-compensator (4.96)/(4.97) of the circle at ``omega`` [rad/s]."""
    return servo_augmented(*servo_matrices(omega), plant)


def design_robust_tracking(
    plant: NominalPlant = NOMINAL_PLANT,
    omega: float = OMEGA,
    Q_diag: Sequence[float] = Q_DIAG,
    R_diag: Sequence[float] = R_DIAG,
    estimator_Q_diag: Sequence[float] = ESTIMATOR_Q_DIAG,
    estimator_R_diag: Sequence[float] = ESTIMATOR_R_DIAG,
) -> dict[str, np.ndarray | float]:
    """Gains (4.99) of the robust tracking controller by LQR on (4.98), and ``L`` (4.48).

    Parameters
    ----------
    plant : NominalPlant
    omega : float
        Angular velocity of the reference circle [rad/s] (4.94)-(4.97).
    Q_diag : sequence of 12 float
        State weights in the state order of (4.98).
    R_diag : sequence of 2 float
        Input weights of (V_x, V_y).
    estimator_Q_diag, estimator_R_diag : sequence of float
        Weights of the estimator (4.48).

    Returns
    -------
    dict
        ``K_x`` (2, 8) on the plant state, ``K_eta_x`` and ``K_eta_y`` (1, 2) on
        (eta, eta_dot) of each axis, ``L`` (8, 4) and ``omega`` [rad/s].
    """
    import control  # design time only: the FMUs import this module without python-control

    A_bar, B_bar = augmented_matrices(plant, omega)
    K, _, _ = control.lqr(A_bar, B_bar, np.diag(Q_diag), np.diag(R_diag))
    K = np.asarray(K)
    return {
        "K_x": K[:, 4:],
        "K_eta_x": K[0:1, 0:2],
        "K_eta_y": K[1:2, 2:4],
        "L": design_estimator(plant, estimator_Q_diag, estimator_R_diag),
        "omega": float(omega),
    }


class RobustTrackingLaw(EstimatedLaw):
    """``u = -K_x xhat - K_eta eta`` (4.37) with servo-compensators and estimators.

    At every step the voltages come from the current estimate and servo states; then the
    estimators advance with those voltages and the measurements, and the servo states
    with the position errors ``x - r_x``, ``y - r_y`` (4.33), all held over the step.

    Parameters
    ----------
    K_x : array_like, shape (2, 8)
        Gain on the estimated plant state, state order of (4.42).
    K_eta_x, K_eta_y : array_like, shape (1, 2)
        Gains on the servo states (eta, eta_dot) of each axis.
    L : array_like, shape (8, 4)
        Estimator gain (4.48).
    omega : float
        Angular velocity of the servo-compensators' internal model [rad/s].
    plant : NominalPlant
        Model of the estimator.
    """

    def __init__(
        self, K_x, K_eta_x, K_eta_y, L, omega: float = OMEGA, plant: NominalPlant = NOMINAL_PLANT
    ):
        K_x = np.asarray(K_x, dtype=float)
        K_eta = np.vstack((np.ravel(K_eta_x), np.ravel(K_eta_y))).astype(float)
        if K_x.shape != (2, 8) or K_eta.shape != (2, 2):
            raise ValueError(
                f"K_x must be (2, 8) and K_eta_x, K_eta_y (1, 2), got {K_x.shape}, {K_eta.shape}"
            )
        # Plain floats: the products below run 1000 times per simulated second.
        self._K_x = tuple(float(v) for v in K_x[0])
        self._K_y = tuple(float(v) for v in K_x[1])
        self._K_eta = tuple(float(v) for v in K_eta.ravel())
        super().__init__(L, plant)
        self._servo = TransitionCache(*servo_matrices(omega))
        self._h = 0.0
        self._servo_rows: tuple[tuple[float, ...], ...] = ()
        self.reset()

    def reset(self) -> None:
        """Zero the servo states and start the estimates at the upright equilibrium."""
        super().reset()
        self.eta_x = self.eta_x_dot = self.eta_y = self.eta_y_dot = 0.0

    def step(
        self, psi: float, vartheta: float, x: float, y: float, r_x: float, r_y: float, h: float
    ) -> tuple[float, float]:
        """Voltages (V_x, V_y) [V] to hold over the next ``h`` [s]; advances the states.

        Parameters are the measured angles [rad], cart positions [m] and the reference
        cart positions [m].
        """
        if h != self._h:
            self._servo_rows, self._h = self._servo.rows(h), h
        ex, ey = self._x_axis, self._y_axis
        a, b, c, d = ex.angle, ex.angle_rate, ex.position, ex.velocity
        e, f, g, k = ey.angle, ey.angle_rate, ey.position, ey.velocity
        K0, K1, Ke = self._K_x, self._K_y, self._K_eta
        eta_x, eta_x_dot, eta_y, eta_y_dot = self.eta_x, self.eta_x_dot, self.eta_y, self.eta_y_dot
        V_x = -(
            K0[0] * a + K0[1] * b + K0[2] * c + K0[3] * d
            + K0[4] * e + K0[5] * f + K0[6] * g + K0[7] * k
            + Ke[0] * eta_x + Ke[1] * eta_x_dot
        )  # fmt: skip
        V_y = -(
            K1[0] * a + K1[1] * b + K1[2] * c + K1[3] * d
            + K1[4] * e + K1[5] * f + K1[6] * g + K1[7] * k
            + Ke[2] * eta_y + Ke[3] * eta_y_dot
        )  # fmt: skip
        ex.update(V_x, psi, x, h)
        ey.update(V_y, vartheta, y, h)
        (p00, p01, g0), (p10, p11, g1) = self._servo_rows
        e_x, e_y = x - r_x, y - r_y  # (4.33)
        self.eta_x = p00 * eta_x + p01 * eta_x_dot + g0 * e_x
        self.eta_x_dot = p10 * eta_x + p11 * eta_x_dot + g1 * e_x
        self.eta_y = p00 * eta_y + p01 * eta_y_dot + g0 * e_y
        self.eta_y_dot = p10 * eta_y + p11 * eta_y_dot + g1 * e_y
        return V_x, V_y
