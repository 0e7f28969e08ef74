"""Full-order state estimator (4.48) shared by the state-feedback and robust controllers.

The estimator gain ``L`` is designed once with python-control (LQE, i.e. the dual LQR of
4.2.1.2).  At run time each axis runs its own :class:`AxisEstimator` (the linear model
(4.42) is two decoupled axes), advanced over every step with transition matrices
precomputed with NumPy for that step size, so the hot path is plain float arithmetic.
"""

from __future__ import annotations

import math

import numpy as np

from pendulum3d.controllers.linear_model import NominalPlant, axis_matrices, plant_matrices

#: Output matrix of one axis: the measured (angle, cart position) of (4.42).
AXIS_C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])

#: The nominal plant the thesis designs with (a module-level default, see ruff B008).
NOMINAL_PLANT = NominalPlant()

#: Largest |eigenvalue| * substep for which the RK4 transition is used without splitting.
_RK4_SUBSTEP_LIMIT = 0.1


def design_estimator(
    plant: NominalPlant = NOMINAL_PLANT,
    Q_diag=(10, 10, 1000, 10, 10, 10, 1000, 10),  # 4.2.1.2, [Bro06]
    R_diag=(0.01,) * 4,  # 4.2.1.2, [Bro06]
) -> np.ndarray:
    """Estimator gain of the full-order estimator (4.48) by LQE.

    The process noise enters every state (G = I), so ``Q_diag`` weights the eight states
    of (4.42) and ``R_diag`` the four measured outputs (psi, x, vartheta, y).

    Parameters
    ----------
    plant : NominalPlant
        Model parameters of (4.42).
    Q_diag : sequence of 8 float
        Process-noise intensities, state order of (4.42).
    R_diag : sequence of 4 float
        Measurement-noise intensities of (psi, x, vartheta, y).

    Returns
    -------
    L : ndarray, shape (8, 4)
        Estimator gain; the thesis prints its transpose (4x8) as (4.48).
    """
    import control  # design time only: the FMUs import this module without python-control

    A, _, C = plant_matrices(plant)
    Q = np.diag(np.asarray(Q_diag, dtype=float))
    R = np.diag(np.asarray(R_diag, dtype=float))
    if Q.shape != (8, 8) or R.shape != (4, 4):
        raise ValueError(f"Q_diag needs 8 and R_diag 4 entries, got {Q.shape[0]}, {R.shape[0]}")
    L, _, _ = control.lqe(A, np.eye(8), C, Q, R)
    return np.asarray(L)


def rk4_transition(F: np.ndarray, G: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition matrices of ``z' = F z + G w`` over ``h`` with ``w`` held constant.

    One classical RK4 step of a linear system with a held input is exactly
    ``z+ = Phi z + Gamma w``; ``h`` is split into equal substeps so that
    ``|eig(F)| * substep <= 0.1`` (RK4 error there is below 1e-7 per step).

    Parameters
    ----------
    F : ndarray, shape (n, n)
    G : ndarray, shape (n, m)
    h : float
        Step size [s], > 0.

    Returns
    -------
    Phi : ndarray, shape (n, n)
    Gamma : ndarray, shape (n, m)
    """
    if not h > 0.0:
        raise ValueError(f"step size must be positive, got {h}")
    F = np.asarray(F, dtype=float)
    G = np.asarray(G, dtype=float)
    n = F.shape[0]
    spectral_radius = float(np.max(np.abs(np.linalg.eigvals(F)))) if n else 0.0
    substeps = max(1, math.ceil(spectral_radius * h / _RK4_SUBSTEP_LIMIT))
    k = h / substeps
    identity = np.eye(n)
    Fk = F * k
    Fk2 = Fk @ Fk
    Fk3 = Fk2 @ Fk
    phi = identity + Fk + Fk2 / 2.0 + Fk3 / 6.0 + Fk3 @ Fk / 24.0
    gamma = k * (identity + Fk / 2.0 + Fk2 / 6.0 + Fk3 / 24.0) @ G
    Phi, Gamma = identity, np.zeros_like(G)
    for _ in range(substeps):
        Phi, Gamma = phi @ Phi, phi @ Gamma + gamma
    return Phi, Gamma


class TransitionCache:
    """Transition rows ``[Phi | Gamma]`` of ``z' = F z + G w`` per step size, as plain floats.

    Computed once per distinct step size with :func:`rk4_transition`; the run-time users
    (estimators, servo-compensators) multiply them out in plain floats, which is faster
    than NumPy on vectors of 2 to 7 elements.

    Parameters
    ----------
    F : array_like, shape (n, n)
    G : array_like, shape (n, m)
    """

    def __init__(self, F, G):
        self._F = np.asarray(F, dtype=float)
        self._G = np.asarray(G, dtype=float)
        self._rows: dict[float, tuple[tuple[float, ...], ...]] = {}

    def rows(self, h: float) -> tuple[tuple[float, ...], ...]:
        """``n`` rows of ``n + m`` floats: ``z+ = Phi z + Gamma w`` over ``h`` [s]."""
        rows = self._rows.get(h)
        if rows is None:
            Phi, Gamma = rk4_transition(self._F, self._G, h)
            rows = tuple(tuple(float(v) for v in row) for row in np.hstack((Phi, Gamma)))
            self._rows[h] = rows
        return rows


def axis_gain(L: np.ndarray, axis: int) -> np.ndarray:
    """Block of the (8, 4) estimator gain that belongs to one axis.

    Parameters
    ----------
    L : array_like, shape (8, 4)
    axis : {0, 1}
        0 for x (psi, x), 1 for y (vartheta, y).

    Returns
    -------
    ndarray, shape (4, 2)

    Raises
    ------
    ValueError
        If ``L`` couples the axes: the decoupled estimators would ignore that coupling.
    """
    L = np.asarray(L, dtype=float)
    if L.shape != (8, 4):
        raise ValueError(f"L must have shape (8, 4), got {L.shape}")
    coupling = max(np.abs(L[:4, 2:]).max(), np.abs(L[4:, :2]).max())
    if coupling > 1e-9 * max(1.0, float(np.abs(L).max())):
        raise ValueError("L couples the x and y axes; the axis estimators cannot represent it")
    return L[4 * axis : 4 * axis + 4, 2 * axis : 2 * axis + 2]


def axis_estimators(
    L: np.ndarray, plant: NominalPlant = NOMINAL_PLANT
) -> tuple[AxisEstimator, AxisEstimator]:
    """The x-axis and y-axis estimators for the (8, 4) gain ``L`` of :func:`design_estimator`."""
    A_x, B_x = axis_matrices(plant.tau_x, plant.K_x, plant.l, plant.g)
    A_y, B_y = axis_matrices(plant.tau_y, plant.K_y, plant.l, plant.g)
    return AxisEstimator(A_x, B_x, axis_gain(L, 0)), AxisEstimator(A_y, B_y, axis_gain(L, 1))


class AxisState:
    """The state estimate of one axis of (4.42), as the control laws read it.

    Attributes
    ----------
    angle, angle_rate, position, velocity : float
        [rad, rad/s, m, m/s].
    """

    def reset(self) -> None:
        """Set the estimate to the upright equilibrium at the table centre."""
        self.angle = 0.0
        self.angle_rate = 0.0
        self.position = 0.0
        self.velocity = 0.0


class AxisEstimator(AxisState):
    """Full-order estimator of one axis (4.48), y = (angle, position).

    xhat' = A xhat + B u + L (y - C xhat).

    The state is (angle, angle rate, cart position, cart velocity) of (4.42).  Over each
    step ``h`` the input ``u`` and the measurement are held (zero-order hold) and the
    estimate advances by the RK4 transition matrices of :func:`rk4_transition`, computed
    once per distinct step size.

    Parameters
    ----------
    A : array_like, shape (4, 4)
        Axis model of (4.42) (:func:`controllers.linear_model.axis_matrices`).
    B : array_like, shape (4, 1)
        Input matrix for the motor voltage [V].
    L : array_like, shape (4, 2)
        Estimator gain for the outputs (angle [rad], cart position [m]).

    Attributes
    ----------
    angle, angle_rate, position, velocity : float
        Current estimate [rad, rad/s, m, m/s].
    """

    def __init__(self, A, B, L):
        A = np.asarray(A, dtype=float).reshape(4, 4)
        B = np.asarray(B, dtype=float).reshape(4, 1)
        L = np.asarray(L, dtype=float).reshape(4, 2)
        self._transitions = TransitionCache(A - L @ AXIS_C, np.hstack((B, L)))
        self._h = 0.0
        self._rows: tuple[tuple[float, ...], ...] = ()
        self.reset()

    def update(self, u: float, angle: float, position: float, h: float) -> None:
        """Advance the estimate by ``h`` [s] with ``u`` [V] and the measurement held.

        Parameters
        ----------
        u : float
            Motor voltage applied over the step [V].
        angle : float
            Measured pendulum angle (psi or vartheta) [rad].
        position : float
            Measured cart position [m].
        h : float
            Step size [s].
        """
        if h != self._h:
            self._rows, self._h = self._transitions.rows(h), h
        a, b, c, d = self.angle, self.angle_rate, self.position, self.velocity
        r0, r1, r2, r3 = self._rows
        self.angle = (
            r0[0] * a
            + r0[1] * b
            + r0[2] * c
            + r0[3] * d
            + r0[4] * u
            + r0[5] * angle
            + r0[6] * position
        )
        self.angle_rate = (
            r1[0] * a
            + r1[1] * b
            + r1[2] * c
            + r1[3] * d
            + r1[4] * u
            + r1[5] * angle
            + r1[6] * position
        )
        self.position = (
            r2[0] * a
            + r2[1] * b
            + r2[2] * c
            + r2[3] * d
            + r2[4] * u
            + r2[5] * angle
            + r2[6] * position
        )
        self.velocity = (
            r3[0] * a
            + r3[1] * b
            + r3[2] * c
            + r3[3] * d
            + r3[4] * u
            + r3[5] * angle
            + r3[6] * position
        )


class EstimatedLaw:
    """Base of the control laws fed by the two axis estimators of (4.48).

    Subclasses add their own resettable parts (adaptive gains, reference models,
    compensators) by extending :meth:`_parts`.

    Parameters
    ----------
    L : array_like, shape (8, 4)
        Estimator gain (4.48).
    plant : NominalPlant
        Model the estimators integrate.

    Attributes
    ----------
    delay_compensated : bool
        Whether :meth:`compensate_delay` replaced the estimators by predictors.
    """

    def __init__(self, L, plant: NominalPlant = NOMINAL_PLANT):
        self._x_axis, self._y_axis = axis_estimators(L, plant)
        self._plant = plant  # the model the prediction uses (compensate_delay)
        self.delay_compensated = False

    def compensate_delay(self, delay: float, period: float) -> None:
        """Filter the frames at their capture instant and predict to the present.

        From now on the law acts on the state predicted over the camera delay (thesis 6.2)
        by :class:`controllers.prediction.DelayCompensatedEstimator`: per axis a Kalman
        filter for one frame every ``period``, designed from the default weights of
        :func:`design_estimator` (the law's gain ``L`` is not used), corrected at each
        frame's capture instant; the estimates start again at the upright equilibrium and
        take the first frame's angle and cart position as measured.

        Parameters
        ----------
        delay, period : float
            Camera delay from capture to visible measurement and sampling period [s],
            whole multiples of the step the law is called with.
        """
        from pendulum3d.controllers.prediction import (  # it imports this module
            delay_compensated_estimators,
        )

        self._x_axis, self._y_axis = delay_compensated_estimators(self._plant, delay, period)
        self.delay_compensated = True

    def _parts(self) -> tuple:
        return (self._x_axis, self._y_axis)

    def reset(self) -> None:
        """Estimates (and the subclass's parts) back to their initial values."""
        for part in self._parts():
            part.reset()
