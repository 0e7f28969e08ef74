"""Linear model-predictive control on the delay-augmented model (thesis 6.2).

Thesis 6.2 proposes predictive control against the camera's delay: the angles the
controller receives are those of the frame before (8 ms old), while the cart position is
current.  This controller, per axis (the linear model (4.42) is two decoupled axes):

* discretises the axis model (4.40)/(3.37) at the camera period ``T_s`` with the voltage
  held over the period (zero-order hold), by :func:`controllers.estimator.rk4_transition`;
* augments it with the camera's delay of ``D`` frames, the angles of the last ``D`` frames
  as extra states, so that the measurement of frame ``m`` is (angle of frame ``m - D``,
  cart position of frame ``m``) (:func:`augmented_axis_model`);
* estimates the augmented state with a steady-state Kalman filter, so that the prediction
  starts from the state at frame ``m``, not from where the camera saw the pendulum;
* minimises a quadratic cost over ``N`` frames, with the discrete Riccati solution as the
  terminal weight, subject to ``|V| <= V_max``: a condensed QP in the ``N`` voltages
  (:func:`condensed_qp`) solved by a primal active-set method (:func:`solve_box_qp`);
* tracks the reference: the cart path is extrapolated over the horizon with the model
  r''' = -omega^2 r' (rest, the ramp and the circle of Table 4.1), whose angular
  velocity and state are fitted to the last frames' references
  (:class:`ReferenceExtrapolation`); the cost weighs the deviation from the state and
  voltage that move the sampled axis exactly along it (:class:`ReferenceGains`, the
  discrete regulator equations).

The voltage is optimised once per frame and held until the next one: the angles, the only
new information the plant does not predict, arrive once per frame.

Design (SciPy, design time only): :func:`design_mpc`.  Run time: :class:`MpcLaw`, NumPy
for the ``N``-vectors and plain floats for the 5-state filters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pendulum3d.controllers.estimator import NOMINAL_PLANT, rk4_transition
from pendulum3d.controllers.linear_model import NominalPlant, axis_matrices
from pendulum3d.controllers.state_feedback import (
    ESTIMATOR_Q_DIAG,
    ESTIMATOR_R_DIAG,
    Q_DIAG,
    R_DIAG_STATED,
)

#: Controller sample time [s]: the camera period of thesis 6.2 (8 ms).
PERIOD = 0.008
#: Prediction horizon in frames (0.2 s, about one time constant sqrt(l/g) of the pendulum).
HORIZON = 25
#: Camera delay in frames: its 8 ms latency (6.2) is one period.
DELAY_FRAMES = 1
#: Voltage limit [V]: the 1-10 V range of the identification experiments (ch. 2, [Bro06]).
V_MAX = 10.0
#: Bound on the extrapolated reference acceleration [m/s^2]: 2.5 times the 0.2 m/s^2 of the
#: 5 cm circle at 2 rad/s (4.2.2.5); it keeps the kinks of Table 4.1's path from turning
#: into a spurious lean of the pendulum.
ACCELERATION_MAX = 0.5
#: Bound on the fitted angular velocity of the reference [rad/s]: 5 times the circle's
#: 2 rad/s (4.2.2.5).
OMEGA_MAX = 10.0
#: The fitted angular velocity is rounded to this [rad/s], so that the reference model is
#: rebuilt only when it changes: over the 0.2 s horizon the rounding moves the predicted
#: 5 cm circle by at most 0.05 m * 0.2 s * OMEGA_RESOLUTION / 2 = 5 um.
OMEGA_RESOLUTION = 1e-3

#: Indices in the axis state (angle, angle rate, cart position, cart velocity) of (4.42).
_ANGLE, _POSITION = 0, 2


def augmented_axis_model(
    Phi: np.ndarray, Gamma: np.ndarray, delay_frames: int = DELAY_FRAMES
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One axis sampled at the camera period, augmented with the camera's delay.

    The augmented state is ``xi_m = (z_m, angle_{m-1}, ..., angle_{m-D})``: the axis state
    ``z`` of (4.42) at frame ``m`` and the angles of the ``D`` frames before, so that

    ``xi_{m+1} = Phi_a xi_m + Gamma_a u_m``, ``y_m = C_a xi_m = (angle_{m-D}, position_m)``.

    Parameters
    ----------
    Phi : array_like, shape (4, 4)
        Transition of the axis state over one period, voltage held.
    Gamma : array_like, shape (4, 1)
        Input matrix over one period [per V].
    delay_frames : int
        Frames ``D >= 1`` between the capture of an angle and its use.

    Returns
    -------
    Phi_a : ndarray, shape (4 + D, 4 + D)
    Gamma_a : ndarray, shape (4 + D, 1)
    C_a : ndarray, shape (2, 4 + D)
        Rows: the delayed angle [rad], the current cart position [m].
    """
    if delay_frames < 1 or delay_frames != int(delay_frames):
        raise ValueError(f"delay_frames must be a whole number >= 1, got {delay_frames}")
    D = int(delay_frames)
    n = 4 + D
    Phi_a = np.zeros((n, n))
    Phi_a[:4, :4] = Phi
    Phi_a[4, _ANGLE] = 1.0
    for i in range(5, n):
        Phi_a[i, i - 1] = 1.0
    Gamma_a = np.zeros((n, 1))
    Gamma_a[:4] = np.asarray(Gamma, dtype=float).reshape(4, 1)
    C_a = np.zeros((2, n))
    C_a[0, n - 1] = 1.0
    C_a[1, _POSITION] = 1.0
    return Phi_a, Gamma_a, C_a


def exosystem_transition(omega: float, times: np.ndarray) -> np.ndarray:
    """Transition of the reference model ``r' = v``, ``v' = a``, ``a' = -omega^2 v``.

    The model holds the three paths of Table 4.1: rest, the ramp (``omega = 0``, a
    parabola) and the circle (a sinusoid about a fixed centre at ``omega``).

    Parameters
    ----------
    omega : float
        Angular velocity [rad/s], ``>= 0``.
    times : ndarray, shape (k,)
        [s], of either sign.

    Returns
    -------
    ndarray, shape (k, 3, 3)
        ``(r, v, a)(t) = E[i] (r, v, a)(t - times[i])``.
    """
    times = np.asarray(times, dtype=float)
    if omega > 0.0:
        cos, sin = np.cos(omega * times), np.sin(omega * times)
        s1 = sin / omega
        s2 = 2.0 * np.sin(0.5 * omega * times) ** 2 / omega**2  # (1 - cos) / omega^2
    else:
        cos, sin = np.ones_like(times), np.zeros_like(times)
        s1, s2 = times, 0.5 * times**2
    E = np.zeros((times.size, 3, 3))
    E[:, 0, 0] = 1.0
    E[:, 0, 1], E[:, 0, 2] = s1, s2
    E[:, 1, 1], E[:, 1, 2] = cos, s1
    E[:, 2, 1], E[:, 2, 2] = -omega * sin, cos
    return E


class ReferenceGains:
    """State and voltage that move one sampled axis exactly along the reference model.

    Solves the discrete regulator equations ``Pi E = Phi Pi + Gamma Psi``,
    ``C_x Pi = (1, 0, 0)``: from the reference state ``e = (r, v, a)`` the axis state
    ``Pi e`` and the held voltage ``Psi e`` keep the cart position at ``r`` at every
    sample (the cart's transfer function (3.37) has no zero at the model's eigenvalues
    1 and exp(+-j omega T_s), so the solution is unique).

    Parameters
    ----------
    Phi : array_like, shape (4, 4)
    Gamma : array_like, shape (4, 1)
        The axis over one period.
    """

    def __init__(self, Phi, Gamma):
        Phi = np.asarray(Phi, dtype=float)
        Gamma = np.asarray(Gamma, dtype=float).reshape(4, 1)
        self._system = np.zeros((15, 15))
        self._system[:12, :12] = -np.kron(np.eye(3), Phi)
        self._system[:12, 12:] = -np.kron(np.eye(3), Gamma)
        self._system[12:, :12] = np.kron(np.eye(3), np.eye(1, 4, _POSITION))
        self._rhs = np.zeros(15)
        self._rhs[12] = 1.0
        self._state_block = self._system[:12, :12].copy()

    def __call__(self, E: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``Pi`` shape (4, 3) and ``Psi`` shape (3,) for the one-period transition ``E``."""
        self._system[:12, :12] = self._state_block + np.kron(E.T, np.eye(4))
        solution = np.linalg.solve(self._system, self._rhs)
        return solution[:12].reshape(3, 4).T, solution[12:]


def condensed_qp(
    Phi: np.ndarray, Gamma: np.ndarray, Q: np.ndarray, R: float, P: np.ndarray, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """Hessian and gradient map of the MPC cost of one axis in its ``N`` voltages.

    With ``U = (u_0, ..., u_{N-1})`` the voltages held over the next ``N`` periods, the
    predicted states ``z_j = Phi^j z_0 + sum_{i<j} Phi^(j-1-i) Gamma u_i`` and a reference
    ``(zr_j, ur_j)`` that obeys the same model, the cost

    ``J = sum_{j=1}^{N-1} |z_j - zr_j|_Q^2 + |z_N - zr_N|_P^2 + sum_{j=0}^{N-1} R (u_j - ur_j)^2``

    is ``U' H U + 2 f' U + const`` with ``f = G (z_0 - zr_0) - H Ur``.

    Parameters
    ----------
    Phi : array_like, shape (4, 4)
    Gamma : array_like, shape (4, 1)
    Q : array_like, shape (4, 4)
        Stage state weight.
    R : float
        Voltage weight [1/V^2].
    P : array_like, shape (4, 4)
        Terminal weight (the discrete Riccati solution makes the unconstrained ``u_0`` the
        infinite-horizon LQR's).
    horizon : int
        ``N >= 1`` periods.

    Returns
    -------
    H : ndarray, shape (N, N)
        Symmetric positive definite.
    G : ndarray, shape (N, 4)
    """
    N = int(horizon)
    Phi = np.asarray(Phi, dtype=float)
    Gamma = np.asarray(Gamma, dtype=float).reshape(4, 1)
    powers = [np.eye(4)]
    for _ in range(N):
        powers.append(Phi @ powers[-1])
    S_z = np.vstack(powers[1:])  # (4N, 4): z_1..z_N from z_0
    S_u = np.zeros((4 * N, N))  # (4N, N): z_1..z_N from U
    for j in range(N):
        for i in range(j + 1):
            S_u[4 * j : 4 * j + 4, i] = (powers[j - i] @ Gamma)[:, 0]
    weights = np.kron(np.eye(N), np.asarray(Q, dtype=float))
    weights[-4:, -4:] = P
    H = S_u.T @ weights @ S_u + R * np.eye(N)
    return 0.5 * (H + H.T), S_u.T @ weights @ S_z


def solve_box_qp(
    H: np.ndarray,
    f: np.ndarray,
    bound: float,
    start: np.ndarray | None = None,
    iterations: int | None = None,
) -> np.ndarray:
    """``argmin 1/2 U' H U + f' U`` subject to ``-bound <= U_j <= bound`` (primal active set).

    Starts from ``start`` clipped to the box (default: the unconstrained minimiser) with the
    entries at or beyond the bounds fixed there, then alternates between the minimiser over the
    free entries (a step to it, stopped at the first bound it crosses, which joins the fixed
    set) and releasing the fixed entry with the most negative multiplier, until every
    multiplier is non-negative (Nocedal & Wright, Numerical Optimization, Alg. 16.3).

    Parameters
    ----------
    H : ndarray, shape (n, n)
        Symmetric positive definite.
    f : ndarray, shape (n,)
    bound : float
        ``> 0``.
    start : ndarray, shape (n,), optional
        A warm start, e.g. the previous solution shifted by one period.
    iterations : int, optional
        At most this many iterations (default ``10 n``; without degeneracy the method
        ends in finitely many, far fewer in practice), e.g. a real-time budget.

    Returns
    -------
    ndarray, shape (n,)
        The minimiser, or the last iterate when the iterations run out: every iterate lies
        in the box and costs no more than the one before (a step towards the minimiser
        over the free entries, of a convex cost), so a cut-short solve still gives
        admissible voltages no worse than its start.
    """
    n = f.shape[0]
    U = np.linalg.solve(H, -f) if start is None else np.array(start, dtype=float)
    np.clip(U, -bound, bound, out=U)
    side = np.where(U >= bound, 1.0, np.where(U <= -bound, -1.0, 0.0))  # fixed at +-bound
    tolerance = 1e-12 * (1.0 + float(np.abs(f).max()) + float(np.abs(H).max()) * bound)
    for _ in range(10 * n if iterations is None else iterations):
        free = side == 0.0
        target = U.copy()
        if free.any():
            rows = H[free]
            target[free] = np.linalg.solve(rows[:, free], -(f[free] + rows[:, ~free] @ U[~free]))
        step = target - U
        limit = np.where(step > 0.0, bound - U, -bound - U)
        moving = free & (np.abs(step) > 0.0)
        ratios = np.full(n, np.inf)
        ratios[moving] = limit[moving] / step[moving]
        blocking = int(np.argmin(ratios))
        if ratios[blocking] < 1.0:
            U += ratios[blocking] * step
            side[blocking] = 1.0 if step[blocking] > 0.0 else -1.0
            U[blocking] = side[blocking] * bound
            continue
        U = target
        multipliers = np.where(side != 0.0, -side * (H @ U + f), np.inf)
        released = int(np.argmin(multipliers))
        if multipliers[released] >= -tolerance:
            return U
        side[released] = 0.0
    return U


def design_mpc(
    plant: NominalPlant = NOMINAL_PLANT,
    Q_diag: Sequence[float] = Q_DIAG,
    R_diag: Sequence[float] = R_DIAG_STATED,
    horizon: int = HORIZON,
    period: float = PERIOD,
    delay_frames: int = DELAY_FRAMES,
    estimator_Q_diag: Sequence[float] = ESTIMATOR_Q_DIAG,
    estimator_R_diag: Sequence[float] = ESTIMATOR_R_DIAG,
) -> dict[str, np.ndarray | float]:
    """Terminal weights and Kalman gains of the MPC, and the weights the law condenses.

    Both axes are sampled at ``period`` with the voltage held.  The terminal weight of each
    axis is the discrete algebraic Riccati solution for ``Q``, ``R`` (so the unconstrained
    MPC is the infinite-horizon LQR); the Kalman gain is that of the steady-state filter on
    the delay-augmented model (:func:`augmented_axis_model`) with the continuous noise
    intensities of (4.48) sampled at ``period`` (``W = Q_e T_s``, ``V = R_e / T_s``).

    Parameters
    ----------
    plant : NominalPlant
        Model parameters of (4.42).
    Q_diag : sequence of 8 float
        State weights, state order of (4.42) (default: (4.46)'s, 4.2.1.2).
    R_diag : sequence of 2 float
        Voltage weights [1/V^2] (default: 0.0038 as stated in 4.2.1.2).
    horizon : int
        Prediction horizon ``N`` [periods].
    period : float
        Controller sample time ``T_s`` [s], the camera period.
    delay_frames : int
        Camera delay ``D`` in periods (the FMU is declared for ``D = 1``).
    estimator_Q_diag : sequence of 8 float
        Process-noise intensities of (4.48), state order of (4.42).
    estimator_R_diag : sequence of 4 float
        Measurement-noise intensities of (4.48) for (psi, x, vartheta, y).

    Returns
    -------
    dict
        ``P_x``, ``P_y`` shape (4, 4); ``L_x``, ``L_y`` shape (4 + D, 2), the filter gains
        on the innovations (delayed angle, position): ``xi += L (y - C_a xi)``;
        ``Q_diag`` (8,), ``R_diag`` (2,), ``horizon`` and ``period``.
    """
    import scipy.linalg  # design time only: the FMUs import this module without SciPy

    Q_diag = np.asarray(Q_diag, dtype=float)
    R_diag = np.asarray(R_diag, dtype=float)
    estimator_Q_diag = np.asarray(estimator_Q_diag, dtype=float)
    estimator_R_diag = np.asarray(estimator_R_diag, dtype=float)
    if Q_diag.shape != (8,) or R_diag.shape != (2,):
        raise ValueError(f"Q_diag needs 8 and R_diag 2 entries, got {Q_diag.size}, {R_diag.size}")
    if estimator_Q_diag.shape != (8,) or estimator_R_diag.shape != (4,):
        raise ValueError("estimator_Q_diag needs 8 and estimator_R_diag 4 entries")
    if not (R_diag > 0).all() or not (estimator_R_diag > 0).all():
        raise ValueError("R_diag and estimator_R_diag must be positive")
    if horizon < 1 or horizon != int(horizon):
        raise ValueError(f"horizon must be a whole number >= 1, got {horizon}")
    if not period > 0.0:
        raise ValueError(f"period must be positive, got {period}")
    result: dict[str, np.ndarray | float] = {}
    for axis, name, tau, K in ((0, "x", plant.tau_x, plant.K_x), (1, "y", plant.tau_y, plant.K_y)):
        A, B = axis_matrices(tau, K, plant.l, plant.g)
        Phi, Gamma = rk4_transition(A, B, period)
        states = slice(4 * axis, 4 * axis + 4)
        result[f"P_{name}"] = scipy.linalg.solve_discrete_are(
            Phi, Gamma, np.diag(Q_diag[states]), np.array([[R_diag[axis]]])
        )
        Phi_a, _, C_a = augmented_axis_model(Phi, Gamma, delay_frames)
        W = np.zeros_like(Phi_a)
        W[:4, :4] = np.diag(estimator_Q_diag[states]) * period
        V = np.diag(estimator_R_diag[2 * axis : 2 * axis + 2]) / period
        prior = scipy.linalg.solve_discrete_are(Phi_a.T, C_a.T, W, V)
        result[f"L_{name}"] = prior @ C_a.T @ np.linalg.inv(C_a @ prior @ C_a.T + V)
    result["Q_diag"] = Q_diag
    result["R_diag"] = R_diag
    result["horizon"] = float(horizon)
    result["period"] = float(period)
    return result


def _transition_terms(omega: float, t: float) -> tuple[float, float]:
    """``sin(omega t) / omega`` and ``(1 - cos(omega t)) / omega^2`` (``t``, ``t^2 / 2`` at 0)."""
    if omega > 0.0:
        return math.sin(omega * t) / omega, 2.0 * (math.sin(0.5 * omega * t) / omega) ** 2
    return t, 0.5 * t * t


class ReferenceExtrapolation:
    """Angular velocity and state ``(r, v, a)`` of both axes' reference, once per frame.

    The reference model of :func:`exosystem_transition` makes the differences
    ``d_k = r_k - r_{k-1}`` of consecutive frames obey
    ``d_{k+1} + d_{k-1} = 2 cos(omega T) d_k``; ``cos(omega T)`` is fitted to the last three
    differences of both axes by least squares (1 at rest and on the ramp), bounded to
    ``0 <= omega <= omega_max`` and rounded to :data:`OMEGA_RESOLUTION`.  Then each axis's
    ``(v, a)`` at the current frame follow from its last three references; ``a`` is bounded
    by ``acceleration_max`` (the kinks of Table 4.1's path), ``v`` then matches the last
    difference.

    Parameters
    ----------
    period : float
        ``T`` [s].
    omega_max : float
        [rad/s], ``>= 0``.
    acceleration_max : float
        [m/s^2], ``>= 0``.
    """

    def __init__(
        self,
        period: float,
        omega_max: float = OMEGA_MAX,
        acceleration_max: float = ACCELERATION_MAX,
    ):
        if not period > 0.0 or not omega_max >= 0.0 or not acceleration_max >= 0.0:
            raise ValueError("period must be > 0, omega_max and acceleration_max >= 0")
        self._period = period
        self._cos_min = math.cos(min(omega_max * period, math.pi))
        self._acceleration_max = acceleration_max
        self.reset()

    def reset(self) -> None:
        """Forget the history: the next reference is taken as at rest."""
        self._x: tuple[float, float, float] | None = None  # r_{m-1}, r_{m-2}, r_{m-3}
        self._y: tuple[float, float, float] | None = None

    def update(
        self, r_x: float, r_y: float
    ) -> tuple[float, tuple[float, float, float], tuple[float, float, float]]:
        """``omega`` [rad/s] and ``(r, v, a)`` [m, m/s, m/s^2] of x and y at this frame."""
        if self._x is None or self._y is None:
            self._x, self._y = (r_x, r_x, r_x), (r_y, r_y, r_y)
        x1, x2, x3 = self._x
        y1, y2, y3 = self._y
        dx1, dy1 = x1 - x2, y1 - y2
        denominator = 2.0 * (dx1 * dx1 + dy1 * dy1)
        cos = 1.0
        if denominator > 0.0:
            cos = ((r_x - x1 + x2 - x3) * dx1 + (r_y - y1 + y2 - y3) * dy1) / denominator
        T = self._period
        omega = math.acos(min(max(cos, self._cos_min), 1.0)) / T
        omega = round(omega / OMEGA_RESOLUTION) * OMEGA_RESOLUTION
        terms = (*_transition_terms(omega, T), *_transition_terms(omega, 2.0 * T))
        self._x, self._y = (r_x, x1, x2), (r_y, y1, y2)
        return omega, self._fit(r_x, x1, x2, terms), self._fit(r_y, y1, y2, terms)

    def _fit(self, r: float, r1: float, r2: float, terms) -> tuple[float, float, float]:
        # r - r_{-k} = v s1(kT) - a s2(kT) for k = 1, 2, solved for (v, a).
        s1, s2, S1, S2 = terms
        d1, d2 = r - r1, r - r2
        a_max = self._acceleration_max
        a = min(max((s1 * d2 - S1 * d1) / (s2 * S1 - s1 * S2), -a_max), a_max)
        return r, (d1 + a * s2) / s1, a


class MpcAxis:
    """Kalman filter and constrained MPC of one axis, once per frame.

    Parameters
    ----------
    A : array_like, shape (4, 4)
    B : array_like, shape (4, 1)
        Axis model of (4.42) (:func:`controllers.linear_model.axis_matrices`).
    Q : array_like, shape (4,)
        Diagonal stage weight of (angle, angle rate, position, velocity).
    R : float
        Voltage weight [1/V^2].
    P : array_like, shape (4, 4)
        Terminal weight.
    L : array_like, shape (4 + D, 2)
        Kalman gain on the delay-augmented model; its rows fix the delay ``D``.
    horizon : int
        ``N`` periods.
    period : float
        ``T_s`` [s].
    V_max : float
        Voltage limit [V], ``> 0``.

    Attributes
    ----------
    H : ndarray, shape (N, N)
    G : ndarray, shape (N, 4)
        The condensed QP of :func:`condensed_qp`.
    estimate : list of float
        The prior estimate of the augmented state for the next frame.
    """

    def __init__(self, A, B, Q, R, P, L, horizon: int, period: float, V_max: float):
        L = np.asarray(L, dtype=float)
        if L.ndim != 2 or L.shape[1] != 2 or L.shape[0] < 5:
            raise ValueError(f"L must have shape (4 + D, 2) with D >= 1, got {L.shape}")
        if not V_max > 0.0:
            raise ValueError(f"V_max must be positive, got {V_max}")
        Phi, Gamma = rk4_transition(A, B, period)
        self.H, self.G = condensed_qp(Phi, Gamma, np.diag(np.ravel(Q)), float(R), P, horizon)
        self._feedback = -np.linalg.solve(self.H, self.G)  # (N, 4) on z_0 - zr_0
        self._reference_gains = ReferenceGains(Phi, Gamma)
        self._gain = np.zeros((self.H.shape[0], 7))
        self._gain[:, :4] = self._feedback
        self._reference_map = np.zeros((4, 3))
        self._input_map = np.zeros((self.H.shape[0], 3))
        self._w = np.zeros(7)
        self._U = np.zeros(self.H.shape[0])
        # Plain floats for the filter: a few dozen products per frame.
        self._L = tuple(tuple(float(v) for v in row) for row in L)
        self._Phi = tuple(tuple(float(v) for v in row) for row in Phi)
        self._Gamma = tuple(float(v) for v in np.ravel(Gamma))
        self._n = L.shape[0]
        self._V_max = V_max
        self.reset()

    def reset(self) -> None:
        """Estimate upright at the table centre, no previous solution."""
        self.estimate = [0.0] * self._n
        self._constrained: np.ndarray | None = None  # the last frame's QP solution

    def set_reference_model(self, E: np.ndarray) -> None:
        """Use the reference model with transitions ``E[j]`` over ``j`` periods.

        Parameters
        ----------
        E : ndarray, shape (N + 1, 3, 3)
            :func:`exosystem_transition` at ``0, T_s, ..., N T_s``.
        """
        Pi, Psi = self._reference_gains(E[1])
        self._reference_map = Pi
        self._input_map = np.einsum("k,jkl->jl", Psi, E[:-1])  # ur_j = Psi E^j e
        # U = Ur + feedback (z - Pi e) = feedback z + (input map - feedback Pi) e
        self._gain[:, 4:] = self._input_map - self._feedback @ Pi

    def optimal_inputs(self, w: np.ndarray) -> np.ndarray:
        """The ``N`` voltages minimising the cost for ``w = (z_0, e)`` within ``V_max``.

        Parameters
        ----------
        w : ndarray, shape (7,)
            State estimate (angle [rad], angle rate [rad/s], position [m], velocity [m/s])
            and reference state e = (r [m], v [m/s], a [m/s^2]) at this frame.

        Returns
        -------
        ndarray, shape (N,)
            [V]; a view of an internal buffer when no limit is active.  When one is, the QP
            is warm started from the previous frame's QP solution shifted by one period.
        """
        U = np.dot(self._gain, w, out=self._U)
        bound = self._V_max
        if U.max() <= bound and U.min() >= -bound:
            self._constrained = None
            return U
        e = w[4:]
        f = self.G @ (w[:4] - self._reference_map @ e) - self.H @ (self._input_map @ e)
        previous = self._constrained
        start = U if previous is None else np.append(previous[1:], previous[-1])
        self._constrained = solve_box_qp(self.H, f, bound, start)
        return self._constrained

    def frame(self, angle: float, position: float, reference: tuple[float, float, float]) -> float:
        """Voltage [V] to hold over the coming period; advances the filter.

        Parameters
        ----------
        angle : float
            Angle measured by the camera ``D`` frames ago [rad].
        position : float
            Cart position now [m].
        reference : tuple of float
            Reference state ``(r, v, a)`` [m, m/s, m/s^2] now.
        """
        xi, L, n = self.estimate, self._L, self._n
        e_angle = angle - xi[n - 1]
        e_position = position - xi[_POSITION]
        for i in range(n):
            xi[i] += L[i][0] * e_angle + L[i][1] * e_position
        z0, z1, z2, z3 = xi[0], xi[1], xi[2], xi[3]
        w = self._w
        w[0], w[1], w[2], w[3] = z0, z1, z2, z3
        w[4], w[5], w[6] = reference
        u = float(self.optimal_inputs(w)[0])
        xi[n - 1 : 4 : -1] = xi[n - 2 : 3 : -1]  # older angles shift by one frame
        xi[4] = z0
        Phi, Gamma = self._Phi, self._Gamma
        for i in range(4):
            row = Phi[i]
            xi[i] = row[0] * z0 + row[1] * z1 + row[2] * z2 + row[3] * z3 + Gamma[i] * u
        return u


class MpcLaw:
    """Delay-compensating MPC of both axes, optimised once per camera frame.

    Every ``period`` (counted from :meth:`reset`, when the master's camera delivers a new
    frame) the reference is extrapolated, each axis's Kalman filter takes the new angle and
    the cart position, and the QP gives the voltage held until the next frame.

    Parameters
    ----------
    P_x, P_y : array_like, shape (4, 4)
        Terminal weights (:func:`design_mpc`).
    L_x, L_y : array_like, shape (4 + D, 2)
        Kalman gains on the delay-augmented model.
    Q_diag : array_like, shape (8,)
        State weights, state order of (4.42).
    R_diag : array_like, shape (2,)
        Voltage weights [1/V^2].
    horizon : float
        ``N``, a whole number of periods.
    period : float
        ``T_s`` [s], a whole multiple of the step size the law is called with.
    V_max : float
        Voltage limit [V].
    omega_max, acceleration_max : float
        Bounds of the reference extrapolation (:class:`ReferenceExtrapolation`).
    plant : NominalPlant
        The model predicted.
    """

    def __init__(
        self,
        P_x,
        P_y,
        L_x,
        L_y,
        Q_diag,
        R_diag,
        horizon: float = HORIZON,
        period: float = PERIOD,
        V_max: float = V_MAX,
        omega_max: float = OMEGA_MAX,
        acceleration_max: float = ACCELERATION_MAX,
        plant: NominalPlant = NOMINAL_PLANT,
    ):
        Q = np.ravel(np.asarray(Q_diag, dtype=float))
        R = np.ravel(np.asarray(R_diag, dtype=float))
        if Q.shape != (8,) or R.shape != (2,):
            raise ValueError(f"Q_diag must have 8 and R_diag 2 entries, got {Q.size}, {R.size}")
        N = round(horizon)
        if N < 1 or abs(N - horizon) > 1e-9:
            raise ValueError(f"horizon must be a whole number >= 1, got {horizon}")
        self._axes = (
            MpcAxis(*axis_matrices(plant.tau_x, plant.K_x, plant.l, plant.g),
                    Q[:4], R[0], P_x, L_x, N, period, V_max),
            MpcAxis(*axis_matrices(plant.tau_y, plant.K_y, plant.l, plant.g),
                    Q[4:], R[1], P_y, L_y, N, period, V_max),
        )  # fmt: skip
        self._reference = ReferenceExtrapolation(period, omega_max, acceleration_max)
        self._delay_frames = np.shape(L_x)[0] - 4  # the augmented model's delay states
        self._horizon_times = period * np.arange(N + 1)
        self._omega = math.nan
        self._period = period
        self._h = 0.0
        self._steps_per_frame = 0
        self.reset()

    def compensate_delay(self, delay: float, period: float) -> None:
        """Check that the camera is the one the model predicts over (thesis 6.2).

        The model already holds the camera's sampling and delay (the angle it measures is
        ``delay_frames`` frames old, :func:`augmented_axis_model`), so the law always acts on
        the state predicted to the present and the controllers' ``predict`` adds nothing;
        a camera of another period or delay is refused instead of mispredicted.

        Parameters
        ----------
        delay, period : float
            The camera's delay from capture to measurement and its sampling period [s].
        """
        frames = delay / self._period
        if abs(period - self._period) > 1e-12 or abs(frames - self._delay_frames) > 1e-9:
            raise ValueError(
                f"the mpc model predicts over a camera of period {self._period:g} s and delay "
                f"{self._delay_frames * self._period:g} s, not {period:g} s and {delay:g} s "
                "(set controller.period and controller.design.delay_frames)"
            )

    def reset(self) -> None:
        """Filters and the reference history back to their initial values; a frame is due."""
        for axis in self._axes:
            axis.reset()
        self._reference.reset()
        self._countdown = 0
        self.V_x = self.V_y = 0.0

    def step(
        self, psi: float, vartheta: float, x: float, y: float, r_x: float, r_y: float, h: float
    ) -> tuple[float, float]:
        """Voltages (V_x, V_y) [V] to hold over the next ``h`` [s].

        Parameters are the measured angles [rad], cart positions [m] and the reference
        cart positions [m].
        """
        if self._countdown == 0:
            if h != self._h:
                steps = round(self._period / h)
                if steps < 1 or abs(steps * h - self._period) > 1e-9:
                    raise ValueError(f"period {self._period} s is no multiple of the step {h} s")
                self._h, self._steps_per_frame = h, steps
            self._countdown = self._steps_per_frame
            omega, e_x, e_y = self._reference.update(r_x, r_y)
            x_axis, y_axis = self._axes
            if omega != self._omega:
                E = exosystem_transition(omega, self._horizon_times)
                x_axis.set_reference_model(E)
                y_axis.set_reference_model(E)
                self._omega = omega
            self.V_x = x_axis.frame(psi, x, e_x)
            self.V_y = y_axis.frame(vartheta, y, e_y)
        self._countdown -= 1
        return self.V_x, self.V_y
