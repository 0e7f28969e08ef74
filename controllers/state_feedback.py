"""State feedback with a full-order estimator: regulation (4.2.1.2) and tracking (4.2.2.1).

Design (python-control, design time only): the LQR gain ``K`` of (4.46)/(4.47), the
estimator gain ``L`` of (4.48) and the reference gain ``K_r`` of (4.78).  Run time: the
pure law :class:`StateFeedbackLaw`, ``U = K_r R - K xhat`` (4.45)/(4.77), in plain floats.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pendulum3d.controllers.estimator import NOMINAL_PLANT, EstimatedLaw, design_estimator
from pendulum3d.controllers.linear_model import NominalPlant, plant_matrices

#: State weights of (4.46), 4.2.1.2 [Bro06]; state order of (4.42).
Q_DIAG = (30.0, 0.0, 1000.0, 0.0, 30.0, 0.0, 1000.0, 0.0)
#: Input weights as printed in 4.2.1.2.
R_DIAG_STATED = (0.0038, 0.0038)
#: Input weights that reproduce the printed (4.47): x uses 0.004 (its position gain is
#: sqrt(1000/0.004) = 500.00 exactly), y the stated 0.0038 (docs/thesis-reproduction.md).
R_DIAG_PRINTED_K = (0.004, 0.0038)
#: Estimator weights of (4.48), 4.2.1.2 [Bro06].
ESTIMATOR_Q_DIAG = (10.0, 10.0, 1000.0, 10.0, 10.0, 10.0, 1000.0, 10.0)
ESTIMATOR_R_DIAG = (0.01, 0.01, 0.01, 0.01)

#: Output matrix of (4.78): the cart positions x and y.
POSITION_C = np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0] * 6 + [1.0, 0.0]])


def lqr_gain(
    plant: NominalPlant = NOMINAL_PLANT,
    Q_diag: Sequence[float] = Q_DIAG,
    R_diag: Sequence[float] = R_DIAG_PRINTED_K,
) -> np.ndarray:
    """LQR gain of (4.46) for the linear model (4.42).

    Returns
    -------
    K : ndarray, shape (2, 8)
        ``U = -K X`` (4.45); rows (V_x, V_y) [V], columns in the state order of (4.42).
    """
    import control  # design time only: the FMUs import this module without python-control

    A, B, _ = plant_matrices(plant)
    K, _, _ = control.lqr(A, B, np.diag(Q_diag), np.diag(R_diag))
    return np.asarray(K)


def reference_gain(K: np.ndarray, plant: NominalPlant = NOMINAL_PLANT) -> np.ndarray:
    """Reference gain ``K_r = -(C (A - B K)^-1 B)^-1`` of (4.78), C selecting x and y.

    Parameters
    ----------
    K : array_like, shape (2, 8)
        Stabilising state-feedback gain.

    Returns
    -------
    K_r : ndarray, shape (2, 2)
        Unit DC gain from (r_x, r_y) [m] to the cart position (x, y) [m] for (4.77).
    """
    A, B, _ = plant_matrices(plant)
    return position_reference_gain(A, B, K, POSITION_C)


def position_reference_gain(A, B, K, C) -> np.ndarray:
    """``K_r = -(C (A - B K)^-1 B)^-1`` of (4.78) for any linear model.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n, 2)
    K : array_like, shape (2, n)
        Stabilising state-feedback gain.
    C : array_like, shape (2, n)
        Selects the cart positions x and y.

    Returns
    -------
    K_r : ndarray, shape (2, 2)
    """
    closed_loop = A - B @ np.asarray(K, dtype=float)
    return -np.linalg.inv(C @ np.linalg.solve(closed_loop, B))


def design_state_feedback(
    plant: NominalPlant = NOMINAL_PLANT,
    Q_diag: Sequence[float] = Q_DIAG,
    R_diag: Sequence[float] = R_DIAG_PRINTED_K,
    estimator_Q_diag: Sequence[float] = ESTIMATOR_Q_DIAG,
    estimator_R_diag: Sequence[float] = ESTIMATOR_R_DIAG,
) -> dict[str, np.ndarray]:
    """Gains of the regulator 4.2.1.2: LQR ``K`` (4.47) and estimator ``L`` (4.48).

    Returns
    -------
    dict
        ``K`` shape (2, 8) and ``L`` shape (8, 4) (the thesis prints ``L`` transposed).
    """
    return {
        "K": lqr_gain(plant, Q_diag, R_diag),
        "L": design_estimator(plant, estimator_Q_diag, estimator_R_diag),
    }


def design_state_feedback_tracking(
    plant: NominalPlant = NOMINAL_PLANT,
    Q_diag: Sequence[float] = Q_DIAG,
    R_diag: Sequence[float] = R_DIAG_PRINTED_K,
    estimator_Q_diag: Sequence[float] = ESTIMATOR_Q_DIAG,
    estimator_R_diag: Sequence[float] = ESTIMATOR_R_DIAG,
) -> dict[str, np.ndarray]:
    """Gains of the tracker 4.2.2.1: ``K``, ``L`` of the regulator and ``K_r`` (4.78).

    Parameters are those of :func:`design_state_feedback`.

    Returns
    -------
    dict
        ``K`` (2, 8), ``L`` (8, 4) and ``K_r`` (2, 2).
    """
    gains = design_state_feedback(plant, Q_diag, R_diag, estimator_Q_diag, estimator_R_diag)
    gains["K_r"] = reference_gain(gains["K"], plant)
    return gains


class StateFeedbackLaw(EstimatedLaw):
    """``U = K_r R - K xhat`` (4.45)/(4.77) with the estimator (4.48) on each axis.

    At every step the voltage is computed from the current estimate, then both axis
    estimators advance over the step with that voltage and the measurements held.

    Parameters
    ----------
    K : array_like, shape (2, 8)
        State-feedback gain, state order of (4.42).
    L : array_like, shape (8, 4)
        Estimator gain of :func:`controllers.estimator.design_estimator`.
    K_r : array_like, shape (2, 2), optional
        Reference gain (4.78); zero (regulation) if omitted.
    plant : NominalPlant
        Model of the estimator.
    """

    def __init__(self, K, L, K_r=None, plant: NominalPlant = NOMINAL_PLANT):
        K = np.asarray(K, dtype=float)
        K_r = np.zeros((2, 2)) if K_r is None else np.asarray(K_r, dtype=float)
        if K.shape != (2, 8) or K_r.shape != (2, 2):
            raise ValueError(f"K must be (2, 8) and K_r (2, 2), got {K.shape}, {K_r.shape}")
        # Plain floats: the products below run 1000 times per simulated second.
        self._K_x = tuple(float(v) for v in K[0])
        self._K_y = tuple(float(v) for v in K[1])
        self._K_r = tuple(float(v) for v in K_r.ravel())
        super().__init__(L, plant)

    def step(
        self, psi: float, vartheta: float, x: float, y: float, r_x: float, r_y: float, h: float
    ) -> tuple[float, float]:
        """Voltages (V_x, V_y) [V] to hold over the next ``h`` [s]; advances the estimates.

        Parameters are the measured angles [rad], cart positions [m] and the reference
        cart positions [m].
        """
        ex, ey = self._x_axis, self._y_axis
        a, b, c, d = ex.angle, ex.angle_rate, ex.position, ex.velocity
        e, f, g, k = ey.angle, ey.angle_rate, ey.position, ey.velocity
        K0, K1, r = self._K_x, self._K_y, self._K_r
        V_x = r[0] * r_x + r[1] * r_y - (
            K0[0] * a + K0[1] * b + K0[2] * c + K0[3] * d
            + K0[4] * e + K0[5] * f + K0[6] * g + K0[7] * k
        )  # fmt: skip
        V_y = r[2] * r_x + r[3] * r_y - (
            K1[0] * a + K1[1] * b + K1[2] * c + K1[3] * d
            + K1[4] * e + K1[5] * f + K1[6] * g + K1[7] * k
        )  # fmt: skip
        ex.update(V_x, psi, x, h)
        ey.update(V_y, vartheta, y, h)
        return V_x, V_y
