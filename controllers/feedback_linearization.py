"""Approximate feedback linearization (4.1.1, 4.2.1.3) and its MRAC output tracker (4.2.2.4).

Each axis is the planar pendulum (4.52)/(4.53) on the velocity-driven cart (3.37)/(3.38).
Written as ``X' = A(X) X + b(X) u`` (4.3) with the state ``X = (angle, rate, cart
position, cart velocity)``, the state transformation ``X = T(X) z`` (4.7), printed as
(4.57)/(4.62), brings it into the controllable canonical form (4.10); the linearizing law
``u = -F(X) z + v`` (4.4)/(4.16), printed as (4.60)/(4.63), then leaves the ITAE model
(4.59) ``z' = A_z z + B_z v``.  The new input is

* ``v = -K_v z`` by LQR on (4.59) for the regulator (4.2.1.3), or
* the MRAC output tracker (4.28)-(4.32), (4.100)-(4.104), for the tracker (4.2.2.4); it
  tracks ``x + l angle / cos(angle)`` (the ball's horizontal position to first order)
  rather than the cart position (see :class:`OutputTrackingMrac`), and its
  adaptation weights are scaled down in the FMU (:data:`ADAPTATION_SCALE`).

Notes on the printed equations (checked here by computing T from (4.7)):

* the signs in (4.55) disagree with (4.54) and with A(x), b(x) printed below it;
  A(x), b(x) (and (4.40)) are right and used;
* (4.60)'s F is (4.16) with the coefficients of (4.56): a_0 = 0,
  a_1 = -g sin(psi)/(l tau psi), a_2 = -g sin(psi)/(l psi), a_3 = 1/tau;
* the printed (4.61)/(4.64) do not follow from the stated weights (docs/thesis-reproduction.md):
  the gains are computed from the stated weights and the difference is recorded in
  docs/thesis-reproduction.md (part B).

Only the design functions use python-control; the laws run on plain floats.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from pendulum3d.controllers.estimator import (
    NOMINAL_PLANT,
    EstimatedLaw,
    TransitionCache,
    design_estimator,
)
from pendulum3d.controllers.linear_model import NominalPlant

#: ITAE coefficients of s^4 + 2.1 w s^3 + 3.4 w^2 s^2 + 2.7 w^3 s + w^4 (4.58).
ITAE_STEP_COEFFICIENTS = (1.0, 2.7, 3.4, 2.1)
#: ITAE coefficient of s^2 + 3.2 w s + w^2, zero steady-state ramp error (4.82)/(4.100).
ITAE_RAMP_COEFFICIENT = 3.2

#: omega_n of the linearised model (4.58), 4.2.1.5 [rad/s].
OMEGA_N_LINEARIZED = 5.8
#: omega_n of the output tracker's reference model, 4.2.2.5 [rad/s].
OMEGA_N_REFERENCE = 20.0
#: LQR weights of v on (4.59), 4.2.1.3.
V_Q_DIAG = (10.0, 1.0, 10.0, 1.0)
V_R = 1.0
#: Proportional and integral adaptation weights T-bar and T of (4.102)/(4.104), 4.2.2.5.
T_BAR_DIAG = (2e4, 2e4, 2e4, 2e4)
T_DIAG = (3e4, 3e4, 3e4, 3e4)
#: Factor on T-bar and T in the FMU.  With the thesis's rates (factor 1) the pendulum is
#: lost on the 2 rad/s circle (y axis: at ~33 s with the camera, ~36 s even with ideal
#: measurements); 0.3 is the largest factor tried that holds with the camera's 8 ms
#: sampling + 8 ms delay, 0.2 leaves a margin (docs/thesis-reproduction.md (part B)).
ADAPTATION_SCALE = 0.2

#: Below this |angle| [rad] sin(a)/a is evaluated by its series (exact to double precision).
_SINC_SERIES_LIMIT = 1e-4


def sinc(angle: float) -> float:
    """``sin(angle) / angle`` with the removable singularity at 0 filled in."""
    if abs(angle) < _SINC_SERIES_LIMIT:
        square = angle * angle
        return 1.0 - square / 6.0 + square * square / 120.0
    return math.sin(angle) / angle


def itae_step_lambdas(omega_n: float) -> tuple[float, float, float, float]:
    """Coefficients ``(lambda_0, .., lambda_3)`` of the ITAE polynomial (4.58).

    ``s^4 + lambda_3 s^3 + lambda_2 s^2 + lambda_1 s + lambda_0`` with
    ``lambda_k = c_k omega_n^(4-k)``, omega_n in rad/s.
    """
    c0, c1, c2, c3 = ITAE_STEP_COEFFICIENTS
    return (c0 * omega_n**4, c1 * omega_n**3, c2 * omega_n**2, c3 * omega_n)


def itae_step_matrices(omega_n: float) -> tuple[np.ndarray, np.ndarray]:
    """Companion form (4.17) of the ITAE polynomial (4.58): (4.59) and (4.65).

    Returns
    -------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 1)
    """
    A = np.diag(np.ones(3), 1)
    A[3, :] = [-value for value in itae_step_lambdas(omega_n)]
    B = np.array([[0.0], [0.0], [0.0], [1.0]])
    return A, B


def itae_ramp_matrices(omega_n: float) -> tuple[np.ndarray, np.ndarray]:
    """Second-order ITAE reference model for a zero steady-state ramp error, (4.82)/(4.100).

    ``A_m = [[0, 1], [-omega_n^2, -3.2 omega_n]]``.  The thesis prints
    ``B_m = [0, 1]^T`` with ``C_m = [1, 0]``, a DC gain of ``1/omega_n^2`` (1/400 at
    20 rad/s): the model's cart would stay within 0.13 mm of the centre on the 5 cm
    circle, while the thesis's figures show the cart following the reference.  We use
    ``B_m = [0, omega_n^2]^T``, the unit-DC-gain model the ITAE form stands for.

    Returns
    -------
    A_m : ndarray, shape (2, 2)
    B_m : ndarray, shape (2, 1)
    """
    A_m = np.array([[0.0, 1.0], [-(omega_n**2), -ITAE_RAMP_COEFFICIENT * omega_n]])
    B_m = np.array([[0.0], [omega_n**2]])
    return A_m, B_m


class RampReferenceModel:
    """The reference model (4.82)/(4.100) of :func:`itae_ramp_matrices`, advanced exactly.

    ``x_m, x_m_dot`` [m, m/s] follow ``x_m'' = -omega_n^2 x_m - 3.2 omega_n x_m' +
    omega_n^2 r`` with ``r`` held over each step (its exact zero-order-hold transition).
    """

    def __init__(self, omega_n: float):
        self._transitions = TransitionCache(*itae_ramp_matrices(omega_n))
        self._h = 0.0
        self._rows = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))  # rows of [Phi | Gamma] for h
        self.reset()

    def reset(self) -> None:
        """At rest at the centre."""
        self.x_m = 0.0
        self.x_m_dot = 0.0

    def advance(self, r: float, h: float) -> None:
        """Advance over ``h`` [s] with the reference ``r`` [m] held."""
        if h != self._h:
            self._rows, self._h = self._transitions.rows(h), h
        (p00, p01, g0), (p10, p11, g1) = self._rows
        x_m, x_m_dot = self.x_m, self.x_m_dot
        self.x_m = p00 * x_m + p01 * x_m_dot + g0 * r
        self.x_m_dot = p10 * x_m + p11 * x_m_dot + g1 * r


def state_dependent_matrices(
    angle: float, tau: float, K: float, l: float = 0.5, g: float = 9.81
) -> tuple[np.ndarray, np.ndarray]:
    """``A(X)``, ``b(X)`` of (4.3) for one axis (printed below (4.55)).

    Parameters
    ----------
    angle : float
        Pendulum angle psi or vartheta [rad].
    tau, K : float
        Motor and cart time constant [s] and DC gain [m/(V s)] (3.37)/(3.38).

    Returns
    -------
    A : ndarray, shape (4, 4)
    b : ndarray, shape (4, 1)
    """
    a = g * sinc(angle) / l
    cosine = math.cos(angle)
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [a, 0.0, 0.0, cosine / (l * tau)],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, -1.0 / tau],
        ]
    )
    b = np.array([[0.0], [-K * cosine / (l * tau)], [0.0], [K / tau]])
    return A, b


def transformation_matrix(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """State transformation ``T = [b, A b, .., A^(n-1) b] W(a)`` of (4.7).

    ``W`` is the Hankel matrix of the characteristic-polynomial coefficients
    ``a_1 .. a_(n-1), 1`` of ``A`` (4.13).

    Parameters
    ----------
    A : ndarray, shape (n, n)
    b : ndarray, shape (n, 1)

    Returns
    -------
    T : ndarray, shape (n, n)
        ``X = T z`` with ``z`` in the controllable canonical form (4.10)-(4.12).
    """
    n = A.shape[0]
    controllability = np.hstack([np.linalg.matrix_power(A, k) @ b for k in range(n)])
    a = np.poly(A)[::-1]  # a_0, a_1, .., a_(n-1), 1
    W = np.array([[a[i + j + 1] if i + j + 1 <= n else 0.0 for j in range(n)] for i in range(n)])
    return controllability @ W


def design_v_gain(
    omega_n: float = OMEGA_N_LINEARIZED, Q_diag: Sequence[float] = V_Q_DIAG, R: float = V_R
) -> np.ndarray:
    """LQR gain of the new input ``v = -K_v z`` on the ITAE model (4.59), 4.2.1.3.

    Returns
    -------
    K_v : ndarray, shape (1, 4)
        Printed as (4.61)/(4.64) (both axes share it: (4.59) is the same on both).
    """
    A, B = itae_step_matrices(omega_n)
    import control  # design time only: the FMUs need NumPy alone at run time

    K_v, _, _ = control.lqr(A, B, np.diag(np.asarray(Q_diag, dtype=float)), R)
    return np.asarray(K_v)


def design_feedback_linearization(
    plant: NominalPlant = NOMINAL_PLANT,
    omega_n: float = OMEGA_N_LINEARIZED,
    Q_diag: Sequence[float] = V_Q_DIAG,
    R: float = V_R,
) -> dict[str, np.ndarray | float]:
    """Design of the regulator 4.2.1.3.

    Returns
    -------
    dict
        ``K_v_x``, ``K_v_y`` shape (1, 4): the LQR gains of v, printed (4.61)/(4.64) as
        K_x, K_y (renamed: K_x, K_y are the motor gains of (3.37)/(3.38));
        ``omega_n`` [rad/s] of (4.58); ``L`` shape (8, 4), the shared estimator (4.48).
    """
    K_v = design_v_gain(omega_n, Q_diag, R)
    return {
        "K_v_x": K_v,
        "K_v_y": K_v.copy(),
        "omega_n": float(omega_n),
        "L": design_estimator(plant),
    }


def design_feedback_linearization_mrac(
    plant: NominalPlant = NOMINAL_PLANT,
    omega_n: float = OMEGA_N_LINEARIZED,
    omega_m: float = OMEGA_N_REFERENCE,
    T_bar_diag: Sequence[float] = T_BAR_DIAG,
    T_diag: Sequence[float] = T_DIAG,
) -> dict[str, np.ndarray | float]:
    """Design of the tracker 4.2.2.4: the linearization (4.60)/(4.63) and the MRAC weights.

    Returns
    -------
    dict
        ``omega_n`` of (4.58), ``omega_m`` of the reference model (4.100) [rad/s],
        ``T_bar`` and ``T`` shape (1, 4) (diagonals of (4.102)/(4.104)), ``L`` (8, 4).
    """
    return {
        "omega_n": float(omega_n),
        "omega_m": float(omega_m),
        "T_bar": np.asarray(T_bar_diag, dtype=float).reshape(1, 4),
        "T": np.asarray(T_diag, dtype=float).reshape(1, 4),
        "L": design_estimator(plant),
    }


class LinearizedAxis:
    """Linearizing law ``u = -F(X) z + v`` of one axis, (4.57)/(4.60) or (4.62)/(4.63).

    ``z = T(X)^-1 X`` is evaluated in closed form: with ``beta = K cos(angle)/(l tau)``,
    ``kappa = K / tau`` and ``a = g sin(angle)/(l angle)``, (4.57) reads
    ``angle = -beta z_3``, ``rate = -beta z_4``, ``position = -a kappa z_1 + kappa z_3``,
    ``velocity = -a kappa z_2 + kappa z_4``.

    Parameters
    ----------
    tau, K : float
        Motor and cart time constant [s] and DC gain [m/(V s)].
    l, g : float
        Pendulum length [m], gravity [m/s^2].
    omega_n : float
        omega_n of the ITAE model (4.58) [rad/s].
    K_v : sequence of 4 float
        Feedback ``v = -K_v z`` added to the law (zeros: the caller supplies v).
    """

    def __init__(self, tau: float, K: float, l: float, g: float, omega_n: float, K_v: ArrayLike):
        lambda_0, lambda_1, lambda_2, lambda_3 = itae_step_lambdas(omega_n)
        k_0, k_1, k_2, k_3 = (float(value) for value in K_v)
        # Constant parts of F (4.60) plus K_v, folded once.
        self._f0 = lambda_0 + k_0
        self._f1 = lambda_1 + k_1
        self._f2 = lambda_2 + k_2
        self._f3 = lambda_3 - 1.0 / tau + k_3
        self._mu = 1.0 / tau
        self._kappa = K / tau
        self._beta_0 = K / (l * tau)
        self._g_over_l = g / l
        self._l = l

    def ball_position(self, angle: float, position: float) -> float:
        """Tracked output ``-a kappa z_1 = position + l angle / cos(angle)`` [m]."""
        return position + self._l * angle / math.cos(angle)

    def voltage(
        self, angle: float, rate: float, position: float, velocity: float, v: float
    ) -> float:
        """Motor voltage ``u = -(F(X) + K_v) z + v`` [V] for the state and new input v."""
        a = self._g_over_l * sinc(angle)
        beta = self._beta_0 * math.cos(angle)
        kappa = self._kappa
        z3 = -angle / beta
        z4 = -rate / beta
        z1 = (kappa * z3 - position) / (a * kappa)
        z2 = (kappa * z4 - velocity) / (a * kappa)
        return v - (
            self._f0 * z1 + (a * self._mu + self._f1) * z2 + (a + self._f2) * z3 + self._f3 * z4
        )


class FeedbackLinearizationLaw(EstimatedLaw):
    """Regulator 4.2.1.3: ``V = -(F(X) + K_v) T(X)^-1 X`` per axis on the estimated state.

    Parameters
    ----------
    K_v_x, K_v_y : array_like, shape (1, 4)
        LQR gains of v on (4.59) for x and y ((4.61)/(4.64)).
    L : array_like, shape (8, 4)
        Estimator gain (4.48).
    omega_n : float
        omega_n of (4.58) [rad/s].
    plant : NominalPlant
        Model of the linearization and of the estimator.
    """

    def __init__(
        self,
        K_v_x: ArrayLike,
        K_v_y: ArrayLike,
        L: ArrayLike,
        omega_n: float = OMEGA_N_LINEARIZED,
        plant: NominalPlant = NOMINAL_PLANT,
    ):
        p = plant
        self._x_law = LinearizedAxis(
            p.tau_x, p.K_x, p.l, p.g, omega_n, np.ravel(np.asarray(K_v_x, dtype=float))
        )
        self._y_law = LinearizedAxis(
            p.tau_y, p.K_y, p.l, p.g, omega_n, np.ravel(np.asarray(K_v_y, dtype=float))
        )
        super().__init__(L, plant)

    def step(
        self, psi: float, vartheta: float, x: float, y: float, r_x: float, r_y: float, h: float
    ) -> tuple[float, float]:
        """Voltages (V_x, V_y) [V] over the next ``h`` [s]; the reference is ignored (r = 0)."""
        ex, ey = self._x_axis, self._y_axis
        V_x = self._x_law.voltage(ex.angle, ex.angle_rate, ex.position, ex.velocity, 0.0)
        V_y = self._y_law.voltage(ey.angle, ey.angle_rate, ey.position, ey.velocity, 0.0)
        ex.update(V_x, psi, x, h)
        ey.update(V_y, vartheta, y, h)
        return V_x, V_y


class OutputTrackingMrac:
    """MRAC for output tracking (4.28)-(4.32) of one cart position, (4.101)/(4.102).

    ``v = s (K(t) . w)`` with ``w = (x_m, x_m', r, e)``, ``e = x_m - x`` and
    ``K = e w T-bar + K_I``, ``K_I' = e w T`` (diagonal T-bar, T).  The reference model
    (4.100) is advanced by RK4 transition matrices cached by step size; K_I by the
    forward Euler rule over each step.

    The tracked output is not the cart position itself.  On the linearised axis (4.59)
    the cart position is ``x = kappa (z_3 - a z_1)``: from v to x the transfer function
    ``kappa (s^2 - a) / p(s)`` has the unstable zero ``sqrt(a) = sqrt(g/l)``, so the
    axis is not ASPR as (4.2.2.4) assumes, and the law (4.101)/(4.102) on ``e = x_m - x``
    is unstable with either sign (measured: see docs/thesis-reproduction.md (part B)).
    We track ``y = -a kappa z_1 = x + l angle / cos(angle)`` instead (the horizontal ball
    position to first order; equal to x at rest), whose transfer function
    ``-a kappa / p(s)`` has no zeros; its gain is negative, hence ``s = -1``.

    Parameters
    ----------
    omega_m : float
        omega_n of the reference model (4.100) [rad/s].
    T_bar, T : sequence of 4 float
        Diagonals of T-bar and T.
    """

    def __init__(self, omega_m: float, T_bar: ArrayLike, T: ArrayLike):
        self.model = RampReferenceModel(omega_m)
        self._T_bar = tuple(float(value) for value in T_bar)
        self._T = tuple(float(value) for value in T)
        self.reset()

    def reset(self) -> None:
        """Reference model at rest at the centre, integral gains zero."""
        self.model.reset()
        self.K_I = [0.0, 0.0, 0.0, 0.0]

    def step(self, r: float, output: float, h: float) -> float:
        """New input v for reference ``r`` [m] and tracked output [m]; advances over ``h``."""
        model = self.model
        x_m, x_m_dot = model.x_m, model.x_m_dot
        e = x_m - output
        t0, t1, t2, t3 = self._T_bar
        K_I = self.K_I
        # K(t) w with K = e w T-bar + K_I, (4.30)/(4.31): e w_i^2 T-bar_i + K_I,i w_i.
        v = -(  # s = -1
            (e * x_m * t0 + K_I[0]) * x_m
            + (e * x_m_dot * t1 + K_I[1]) * x_m_dot
            + (e * r * t2 + K_I[2]) * r
            + (e * e * t3 + K_I[3]) * e
        )
        T0, T1, T2, T3 = self._T
        eh = e * h
        K_I[0] += eh * x_m * T0  # (4.32)
        K_I[1] += eh * x_m_dot * T1
        K_I[2] += eh * r * T2
        K_I[3] += eh * e * T3
        model.advance(r, h)
        return v


class FeedbackLinearizationMracLaw(EstimatedLaw):
    """Tracker 4.2.2.4: linearizing law (4.60)/(4.63) with v from the MRAC (4.101)-(4.104).

    Parameters
    ----------
    L : array_like, shape (8, 4)
        Estimator gain (4.48).
    omega_n, omega_m : float
        omega_n of the linearised model (4.58) and of the reference model (4.100) [rad/s].
    T_bar, T : sequence of 4 float
        Diagonals of the adaptation weights of (4.102)/(4.104).
    plant : NominalPlant
    """

    def __init__(
        self,
        L: ArrayLike,
        omega_n: float = OMEGA_N_LINEARIZED,
        omega_m: float = OMEGA_N_REFERENCE,
        T_bar: ArrayLike = T_BAR_DIAG,
        T: ArrayLike = T_DIAG,
        plant: NominalPlant = NOMINAL_PLANT,
    ):
        p = plant
        T_bar = np.ravel(np.asarray(T_bar, dtype=float))
        T = np.ravel(np.asarray(T, dtype=float))
        no_feedback = (0.0, 0.0, 0.0, 0.0)
        self._x_law = LinearizedAxis(p.tau_x, p.K_x, p.l, p.g, omega_n, no_feedback)
        self._y_law = LinearizedAxis(p.tau_y, p.K_y, p.l, p.g, omega_n, no_feedback)
        self._x_mrac = OutputTrackingMrac(omega_m, T_bar, T)
        self._y_mrac = OutputTrackingMrac(omega_m, T_bar, T)
        super().__init__(L, plant)

    def _parts(self) -> tuple:
        return (*super()._parts(), self._x_mrac, self._y_mrac)  # models and gains

    def step(
        self, psi: float, vartheta: float, x: float, y: float, r_x: float, r_y: float, h: float
    ) -> tuple[float, float]:
        """Voltages (V_x, V_y) [V] over the next ``h`` [s]; advances estimates and gains."""
        ex, ey = self._x_axis, self._y_axis
        v_x = self._x_mrac.step(r_x, self._x_law.ball_position(ex.angle, ex.position), h)
        v_y = self._y_mrac.step(r_y, self._y_law.ball_position(ey.angle, ey.position), h)
        V_x = self._x_law.voltage(ex.angle, ex.angle_rate, ex.position, ex.velocity, v_x)
        V_y = self._y_law.voltage(ey.angle, ey.angle_rate, ey.position, ey.velocity, v_y)
        ex.update(V_x, psi, x, h)
        ey.update(V_y, vartheta, y, h)
        return V_x, V_y
