"""Model reference adaptive control with full state feedback: regulator 4.2.1.4, tracker 4.2.2.2.

Both are the Lyapunov MRAC of 4.1.2.1: a reference model ``x_m' = A_m x_m + B_m r``
(4.19), ``P`` from the Lyapunov equation ``P A_m + A_m^T P = -Q`` (4.26) and the adaptive
law ``K' = -Gamma (e^T P B_I) w`` (4.27) with ``e = x_m - x``.

* Regulator (4.65)-(4.76): per axis, the linear model in the controllable canonical form
  (4.70), ``z = T^-1 X`` with the transformation (4.71) (= (4.57) at angle 0), a fourth
  order ITAE reference model (omega_n = 20 rad/s), ``U = -K z`` (4.69) with ``K``
  adapted by (4.68); the initial ``K`` is the LQR gain on (4.70).
* Tracker (4.79)-(4.93): per axis, a second-order ITAE ramp model for the cart and one for
  the pendulum, ``V = K_r r + K_x (x, x') + K_psi (psi, psi')`` (4.81) with the gains
  adapted by (4.85)-(4.88).

The thesis does not give the ``q_i`` of (4.66)/(4.83): we use ``Q = I`` (q_i = 1), the
textbook choice; P then matches the printed closed forms (4.67)/(4.84), checked in the
tests.  The states come from the shared estimator (4.48).  Only the design functions use
SciPy / python-control; the laws run on plain floats.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from pendulum3d.controllers.estimator import (
    NOMINAL_PLANT,
    EstimatedLaw,
    design_estimator,
)
from pendulum3d.controllers.feedback_linearization import (
    OMEGA_N_REFERENCE,
    RampReferenceModel,
    itae_ramp_matrices,
    itae_step_matrices,
    state_dependent_matrices,
    transformation_matrix,
)
from pendulum3d.controllers.linear_model import NominalPlant, axis_matrices
from pendulum3d.controllers.state_feedback import design_state_feedback_tracking

#: LQR weights of the initial gains on (4.70), 4.2.1.4.
INITIAL_Q_DIAG = (5000.0, 0.0, 1.0, 0.0)
INITIAL_R = 0.0038
#: Adaptation rates [gamma_1 .. gamma_4] of (4.68)/(4.73), 4.2.1.5.
GAMMA_REGULATION = (1e3, 1e3, 1e3, 1e3)
#: [gamma, gamma_1, gamma_2] of (4.85)-(4.93) for the cart and the pendulum, 4.2.2.5.
GAMMA_CART = (3e4, 3e4, 3e4)
GAMMA_ANGLE = (2e4, 2e4, 2e4)
#: q_i of (4.66)/(4.83): not given in the thesis; Q = I.
Q_REGULATION = (1.0, 1.0, 1.0, 1.0)
Q_TRACKING = (1.0, 1.0)


def lyapunov_matrix(A_m: np.ndarray, q: Sequence[float]) -> np.ndarray:
    """``P`` of ``P A_m + A_m^T P = -diag(q)`` (4.26) with SciPy.

    Parameters
    ----------
    A_m : ndarray, shape (n, n)
        Hurwitz reference-model matrix.
    q : sequence of n float
        Positive diagonal of Q ((4.66)/(4.83) print it with the sign of (4.26) folded in).

    Returns
    -------
    P : ndarray, shape (n, n), symmetric positive definite
    """
    import scipy.linalg  # design time only

    P = scipy.linalg.solve_continuous_lyapunov(A_m.T, -np.diag(np.asarray(q, dtype=float)))
    return 0.5 * (P + P.T)


def canonical_transformation(tau: float, K: float, l: float = 0.5, g: float = 9.81):
    """Transformation (4.71)/(4.75) and the canonical form (4.70) of one linear axis.

    ``T`` is (4.7) for the linear axis of (4.42); the thesis's (4.71) prints the (3, 3)
    element as ``-K/tau``, but (4.7) (and (4.57) at angle 0) give ``+K/tau``.

    Returns
    -------
    T : ndarray, shape (4, 4)
        ``X = T z``.
    A_p : ndarray, shape (4, 4)
        ``T^-1 A T``, the companion matrix of (4.70).
    """
    A, B = axis_matrices(tau, K, l, g)
    T = transformation_matrix(*state_dependent_matrices(0.0, tau, K, l, g))
    if not np.allclose(T @ np.linalg.solve(T, B), B):
        raise ValueError("transformation is singular")
    A_p = np.linalg.solve(T, A @ T)
    return T, A_p


def design_mrac(
    plant: NominalPlant = NOMINAL_PLANT,
    omega_n: float = OMEGA_N_REFERENCE,
    gamma: Sequence[float] = GAMMA_REGULATION,
    q: Sequence[float] = Q_REGULATION,
    Q_diag: Sequence[float] = INITIAL_Q_DIAG,
    R: float = INITIAL_R,
) -> dict[str, np.ndarray | float]:
    """Design of the regulator 4.2.1.4.

    Returns
    -------
    dict
        ``K_psi_x``, ``K_vartheta_y`` shape (1, 4): initial gains by LQR on (4.70)
        (printed (4.72)/(4.76)); ``P`` (4, 4) of (4.26)/(4.67); ``gamma`` (1, 4);
        ``omega_n`` [rad/s] of the reference model (4.65); ``L`` (8, 4) estimator (4.48).
    """
    A_m, B_m = itae_step_matrices(omega_n)
    gains = {}
    for name, tau, K in (
        ("K_psi_x", plant.tau_x, plant.K_x),
        ("K_vartheta_y", plant.tau_y, plant.K_y),
    ):
        _, A_p = canonical_transformation(tau, K, plant.l, plant.g)
        import control  # design time only

        K_0, _, _ = control.lqr(A_p, B_m, np.diag(np.asarray(Q_diag, dtype=float)), R)
        gains[name] = np.asarray(K_0)
    return {
        **gains,
        "P": lyapunov_matrix(A_m, q),
        "gamma": np.asarray(gamma, dtype=float).reshape(1, 4),
        "omega_n": float(omega_n),
        "L": design_estimator(plant),
    }


def design_mrac_tracking(
    plant: NominalPlant = NOMINAL_PLANT,
    omega_n: float = OMEGA_N_REFERENCE,
    gamma_cart: Sequence[float] = GAMMA_CART,
    gamma_angle: Sequence[float] = GAMMA_ANGLE,
    q: Sequence[float] = Q_TRACKING,
) -> dict[str, np.ndarray | float]:
    """Design of the tracker 4.2.2.2.

    The thesis gives no initial gains for (4.81)/(4.89); we start from the state-feedback
    tracker 4.2.2.1 (``K`` (4.47), ``K_r`` (4.78)), so the adaptation starts from a
    stabilising controller.

    Returns
    -------
    dict
        Initial gains ``K_x``, ``K_psi``, ``K_y``, ``K_vartheta`` shape (1, 2) and
        ``K_r_x``, ``K_r_y`` (floats) of (4.81)/(4.89); ``P`` (2, 2) of (4.84);
        ``gamma_cart``, ``gamma_angle`` (1, 3) as [gamma, gamma_1, gamma_2];
        ``omega_n`` of (4.82); ``L`` (8, 4).
    """
    A_m, _ = itae_ramp_matrices(omega_n)
    tracker = design_state_feedback_tracking(plant)
    K, K_r = -tracker["K"], tracker["K_r"]  # U = K_r R - K X (4.77) in the signs of (4.81)
    return {
        "K_x": K[0:1, 2:4],
        "K_psi": K[0:1, 0:2],
        "K_r_x": float(K_r[0, 0]),
        "K_y": K[1:2, 6:8],
        "K_vartheta": K[1:2, 4:6],
        "K_r_y": float(K_r[1, 1]),
        "P": lyapunov_matrix(A_m, q),
        "gamma_cart": np.asarray(gamma_cart, dtype=float).reshape(1, 3),
        "gamma_angle": np.asarray(gamma_angle, dtype=float).reshape(1, 3),
        "omega_n": float(omega_n),
        "L": tracker["L"],
    }


def _floats(value, n: int) -> tuple[float, ...]:
    values = tuple(float(v) for v in np.ravel(np.asarray(value, dtype=float)))
    if len(values) != n:
        raise ValueError(f"expected {n} values, got {len(values)}")
    return values


class MracAxis:
    """Adaptive regulator of one axis: ``u = -K z`` (4.69) with ``K`` adapted by (4.68).

    The reference input is zero and the reference model starts at rest, so ``z_m`` stays
    zero and ``e = z_m - z = -z``; (4.68) becomes ``K_i' = (P_4 . z) gamma_i z_i`` with
    ``P_4`` the last column of P.  ``K`` is integrated by the forward Euler rule.

    Parameters
    ----------
    T : array_like, shape (4, 4)
        Transformation (4.71), ``X = T z``.
    P : array_like, shape (4, 4)
    gamma : sequence of 4 float
    K_0 : sequence of 4 float
        Initial gain (4.72)/(4.76).
    """

    def __init__(self, T: ArrayLike, P: ArrayLike, gamma: ArrayLike, K_0: ArrayLike):
        T_inv = np.linalg.inv(np.asarray(T, dtype=float))
        self._T_inv = tuple(tuple(float(v) for v in row) for row in T_inv)
        self._p = _floats(np.asarray(P, dtype=float)[:, 3], 4)
        self._gamma = _floats(gamma, 4)
        self._K_0 = _floats(K_0, 4)
        self.reset()

    def reset(self) -> None:
        """Gains back to their initial values."""
        self.K = list(self._K_0)

    def step(self, angle: float, rate: float, position: float, velocity: float, h: float):
        """Voltage [V] for the state; advances the gains over ``h`` [s]."""
        t0, t1, t2, t3 = self._T_inv
        z0 = t0[0] * angle + t0[1] * rate + t0[2] * position + t0[3] * velocity
        z1 = t1[0] * angle + t1[1] * rate + t1[2] * position + t1[3] * velocity
        z2 = t2[0] * angle + t2[1] * rate + t2[2] * position + t2[3] * velocity
        z3 = t3[0] * angle + t3[1] * rate + t3[2] * position + t3[3] * velocity
        K = self.K
        u = -(K[0] * z0 + K[1] * z1 + K[2] * z2 + K[3] * z3)  # (4.69)
        p = self._p
        gamma = self._gamma
        s = h * (p[0] * z0 + p[1] * z1 + p[2] * z2 + p[3] * z3)  # -h e^T P B_I, e = -z
        K[0] += s * gamma[0] * z0  # (4.68)
        K[1] += s * gamma[1] * z1
        K[2] += s * gamma[2] * z2
        K[3] += s * gamma[3] * z3
        return u


class MracLaw(EstimatedLaw):
    """Regulator 4.2.1.4 on both axes with the estimator (4.48).

    Parameters
    ----------
    K_psi_x, K_vartheta_y : array_like, shape (1, 4)
        Initial gains (4.72)/(4.76).
    P : array_like, shape (4, 4)
    gamma : array_like, 4 values
    L : array_like, shape (8, 4)
    plant : NominalPlant
    """

    def __init__(
        self,
        K_psi_x: ArrayLike,
        K_vartheta_y: ArrayLike,
        P: ArrayLike,
        gamma: ArrayLike,
        L: ArrayLike,
        plant: NominalPlant = NOMINAL_PLANT,
    ):
        super().__init__(L, plant)
        T_x, _ = canonical_transformation(plant.tau_x, plant.K_x, plant.l, plant.g)
        T_y, _ = canonical_transformation(plant.tau_y, plant.K_y, plant.l, plant.g)
        self._x_law = MracAxis(T_x, P, gamma, K_psi_x)
        self._y_law = MracAxis(T_y, P, gamma, K_vartheta_y)

    def _parts(self):
        return (self._x_axis, self._y_axis, self._x_law, self._y_law)

    def step(
        self, psi: float, vartheta: float, x: float, y: float, r_x: float, r_y: float, h: float
    ) -> tuple[float, float]:
        """Voltages (V_x, V_y) [V] over the next ``h`` [s]; the reference is ignored (r = 0)."""
        ex, ey = self._x_axis, self._y_axis
        V_x = self._x_law.step(ex.angle, ex.angle_rate, ex.position, ex.velocity, h)
        V_y = self._y_law.step(ey.angle, ey.angle_rate, ey.position, ey.velocity, h)
        ex.update(V_x, psi, x, h)
        ey.update(V_y, vartheta, y, h)
        return V_x, V_y


class MracTrackingAxis:
    """Adaptive tracker of one axis (4.81)-(4.88).

    ``V = K_r r + K_x (x, x') + K_psi (psi, psi')`` with the cart reference model (4.82)
    driven by ``r``.  The pendulum's reference ``r_psi`` is zero (upright) and its model
    starts at rest, so ``psi_m = 0``, ``e_psi = -psi`` and ``K_r_psi r_psi`` with its law
    (4.88) vanish identically.  Gains are integrated by the forward Euler rule.

    Parameters
    ----------
    P : array_like, shape (2, 2)
    gamma_cart, gamma_angle : sequence of 3 float
        ``[gamma, gamma_1, gamma_2]``.
    K_x, K_psi : sequence of 2 float
        Initial gains; ``K_r``: initial reference gain.
    omega_n : float
        Reference model (4.82) [rad/s].
    """

    def __init__(
        self,
        P: ArrayLike,
        gamma_cart: ArrayLike,
        gamma_angle: ArrayLike,
        K_x: ArrayLike,
        K_psi: ArrayLike,
        K_r: float,
        omega_n: float,
    ):
        P = np.asarray(P, dtype=float)
        self._p12, self._p22 = float(P[0, 1]), float(P[1, 1])
        self._gamma_cart = _floats(gamma_cart, 3)
        self._gamma_angle = _floats(gamma_angle, 3)
        self._initial = (*_floats(K_x, 2), *_floats(K_psi, 2), float(K_r))
        self.model = RampReferenceModel(omega_n)
        self.reset()

    def reset(self) -> None:
        """Gains back to their initial values, reference model at rest at the centre."""
        self.K = list(self._initial)  # K_x1, K_x2, K_psi1, K_psi2, K_r
        self.model.reset()

    def step(
        self, angle: float, rate: float, position: float, velocity: float, r: float, h: float
    ) -> float:
        """Voltage [V] for the state and reference ``r`` [m]; advances model and gains."""
        K = self.K
        u = K[4] * r + K[0] * position + K[1] * velocity + K[2] * angle + K[3] * rate  # (4.81)
        model = self.model
        x_m, x_m_dot = model.x_m, model.x_m_dot
        p12, p22 = self._p12, self._p22
        s_cart = -h * (p12 * (x_m - position) + p22 * (x_m_dot - velocity))
        s_angle = -h * (p12 * -angle + p22 * -rate)
        g, g1, g2 = self._gamma_cart
        K[0] += s_cart * g1 * position  # (4.85)
        K[1] += s_cart * g2 * velocity
        K[4] += s_cart * g * r  # (4.86)
        g, g1, g2 = self._gamma_angle
        K[2] += s_angle * g1 * angle  # (4.87)
        K[3] += s_angle * g2 * rate
        model.advance(r, h)
        return u


class MracTrackingLaw(EstimatedLaw):
    """Tracker 4.2.2.2 on both axes with the estimator (4.48).

    Parameters
    ----------
    K_x, K_psi, K_y, K_vartheta : array_like, 2 values
        Initial state gains of (4.81)/(4.89).
    K_r_x, K_r_y : float
        Initial reference gains.
    P : array_like, shape (2, 2)
    gamma_cart, gamma_angle : array_like, 3 values
    L : array_like, shape (8, 4)
    omega_n : float
    plant : NominalPlant
    """

    def __init__(
        self,
        K_x: ArrayLike,
        K_psi: ArrayLike,
        K_r_x: float,
        K_y: ArrayLike,
        K_vartheta: ArrayLike,
        K_r_y: float,
        P: ArrayLike,
        gamma_cart: ArrayLike,
        gamma_angle: ArrayLike,
        L: ArrayLike,
        omega_n: float = OMEGA_N_REFERENCE,
        plant: NominalPlant = NOMINAL_PLANT,
    ):
        super().__init__(L, plant)
        common = (P, gamma_cart, gamma_angle)
        self._x_law = MracTrackingAxis(*common, K_x, K_psi, K_r_x, omega_n)
        self._y_law = MracTrackingAxis(*common, K_y, K_vartheta, K_r_y, omega_n)

    def _parts(self):
        return (self._x_axis, self._y_axis, self._x_law, self._y_law)

    def step(
        self, psi: float, vartheta: float, x: float, y: float, r_x: float, r_y: float, h: float
    ) -> tuple[float, float]:
        """Voltages (V_x, V_y) [V] over the next ``h`` [s]; advances estimates and gains."""
        ex, ey = self._x_axis, self._y_axis
        V_x = self._x_law.step(ex.angle, ex.angle_rate, ex.position, ex.velocity, r_x, h)
        V_y = self._y_law.step(ey.angle, ey.angle_rate, ey.position, ey.velocity, r_y, h)
        ex.update(V_x, psi, x, h)
        ey.update(V_y, vartheta, y, h)
        return V_x, V_y
