"""Universal tracking: a Davison servo-compensator (4.1.3) for the whole Table 4.1 reference.

The robust tracker of 4.2.2.3 models only the circle at one angular velocity, so it
cannot hold the ramp's end point (R, 0) and fails on the circle of varying omega
(4.2.2.5).  Here each cart axis gets the servo-compensator ``eta' = A~ eta + B~ e`` (4.34)
whose internal model holds both modes of Table 4.1, a constant and the circle's
frequency: the characteristic polynomial ``s (s^2 + omega^2)`` in the controllable
canonical form of 4.1.3's remark,

    A~ = [[0, 1, 0], [0, 0, 1], [0, -omega^2, 0]],   B~ = [0, 0, 1]^T,

driven by the position error ``e = y - y_ref`` (4.33).  ``omega`` is scheduled on the
reference's own angular velocity about the table centre, the rate of its polar angle
``(r_x r_y' - r_y r_x') / (r_x^2 + r_y^2)``, taken from the one-step turn of the
reference and low-pass filtered: 0 on the hold and the ramp, omega on the circle.  The
LQR gains of the 14-state augmented system ((4.98) with these servo-compensators) are
designed on a uniform grid of omega and interpolated linearly at run time, together with
reference gains from the circle's steady state (the regulator equations; at omega = 0
the K_r of (4.78)), so that the servo-compensators only correct what the nominal model
misses (camera bias, nonlinearity) instead of building up the whole circle.

The constant mode is the null space of ``A~`` at every omega, so the servo state that
holds the cart at (R, 0) stays an equilibrium when omega switches to the circle's: the
switch between the phases moves only the gains, continuously with the filtered omega.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pendulum3d.controllers.estimator import NOMINAL_PLANT, EstimatedLaw, design_estimator
from pendulum3d.controllers.linear_model import NominalPlant, axis_matrices
from pendulum3d.controllers.robust_tracking import servo_augmented
from pendulum3d.controllers.state_feedback import ESTIMATOR_Q_DIAG, ESTIMATOR_R_DIAG

#: Number of angular velocities of the gain schedule, 0 to ``omega_max`` evenly.
N_OMEGA = 17
#: Largest scheduled angular velocity [rad/s]: twice the circle of 4.2.2.5.
OMEGA_MAX = 4.0
#: State weights for the state order (eta_x, eta_x', eta_x'', eta_y, eta_y', eta_y'',
#: psi, psi_dot, x, x_dot, vartheta, ..., y_dot).  eta' is the servo state of
#: (4.96)/(4.97) (eta' = e / (s^2 + omega^2)), eta one more integral (the constant mode).
#: 4.2.2.3's servo weight 1e4 on both would, at omega = 0 where the internal model is a
#: triple integrator, drive the start from 1.72 deg (4.2.1.5) to 1.8 (x) and 2.0 (y)
#: times robust_tracking's peak voltages; 5e3 and 1e3 keep them below 1.35 times.  The
#: plant states keep 4.2.2.3's weights.
Q_DIAG = (1e3, 5e3, 0.0, 1e3, 5e3, 0.0) + tuple(1e3 * q for q in (1, 0, 1, 0, 1, 0, 1, 0))
#: Input weights of 4.2.2.3.
R_DIAG = (0.0038, 0.0038)
#: Time constant of the low-pass filter on the reference's angular velocity [s].
OMEGA_FILTER_TIME = 0.2

#: Servo states per axis.
SERVO_ORDER = 3
#: Augmented states: the servo states of both axes, then the plant state of (4.42).
N_STATES = 2 * SERVO_ORDER + 8


def servo_matrices(omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Servo-compensator of one axis with the internal model ``s (s^2 + omega^2)`` (4.34).

    Parameters
    ----------
    omega : float
        Angular velocity of the circle mode [rad/s]; 0 gives a triple integrator.

    Returns
    -------
    A_tilde : ndarray, shape (3, 3)
        Controllable canonical form (4.1.3, remark).
    B_tilde : ndarray, shape (3, 1)
    """
    A_tilde = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, -(omega**2), 0.0]])
    return A_tilde, np.array([[0.0], [0.0], [1.0]])


def augmented_matrices(
    plant: NominalPlant = NOMINAL_PLANT, omega: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """``A_bar`` (14, 14), ``B_bar`` (14, 2) of (4.35)/(4.36) with the servo-compensators
    of x and y (:func:`controllers.robust_tracking.servo_augmented`), state order of
    :data:`Q_DIAG`."""
    return servo_augmented(*servo_matrices(omega), plant)


def omega_grid(omega_max: float = OMEGA_MAX) -> np.ndarray:
    """The scheduled angular velocities [rad/s], shape (N_OMEGA,): 0 to ``omega_max``."""
    return np.linspace(0.0, omega_max, N_OMEGA)


def axis_gains(K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split an augmented gain (2, 14) into the rows of the two decoupled axes.

    Returns
    -------
    K_x, K_y : ndarray, shape (7,)
        ``(eta, eta', eta'', angle, angle rate, position, velocity)`` of each axis.

    Raises
    ------
    ValueError
        If the gain couples the axes (non-diagonal weights).
    """
    columns = (
        [np.arange(0, SERVO_ORDER), 2 * SERVO_ORDER + np.arange(0, 4)],
        [np.arange(SERVO_ORDER, 2 * SERVO_ORDER), 2 * SERVO_ORDER + np.arange(4, 8)],
    )
    own = [np.concatenate(c) for c in columns]
    K = np.asarray(K, dtype=float)
    coupling = max(np.abs(np.delete(K[0], own[0])).max(), np.abs(np.delete(K[1], own[1])).max())
    if coupling > 1e-9 * np.abs(K).max():
        raise ValueError("the gain couples the x and y axes; the schedule keeps them apart")
    return K[0, own[0]], K[1, own[1]]


def circle_steady_state(
    A: np.ndarray, B: np.ndarray, omega: float
) -> tuple[np.ndarray, np.ndarray]:
    """Steady state of one axis on the circle: the regulator equations of the exosystem.

    On a circle about the centre at ``omega`` an axis's reference and its derivative over
    omega, ``w = (r, r' / omega)``, obey ``w' = S w`` with ``S = omega [[0, 1], [-1, 0]]``
    (4.94)/(4.95); the plant follows it with zero error from ``x = Pi w``, ``u = Gamma w``
    where ``A Pi + B Gamma = Pi S`` and ``C Pi = [1, 0]`` (C the cart position).  At
    omega = 0 this is the cart standing at r with the pendulum upright, ``Gamma = 0``.

    Parameters
    ----------
    A : array_like, shape (4, 4)
    B : array_like, shape (4, 1)
        Axis model of (4.42).
    omega : float
        [rad/s]

    Returns
    -------
    Pi : ndarray, shape (4, 2)
    Gamma : ndarray, shape (2,)
        [V/m]
    """
    S = omega * np.array([[0.0, 1.0], [-1.0, 0.0]])
    position = np.array([[0.0, 0.0, 1.0, 0.0]])
    # Unknowns (Pi column by column, Gamma): 8 equations of the dynamics, 2 of the output.
    dynamics = np.hstack((np.kron(np.eye(2), A) - np.kron(S.T, np.eye(4)), np.kron(np.eye(2), B)))
    output = np.hstack((np.kron(np.eye(2), position), np.zeros((2, 2))))
    solution = np.linalg.solve(np.vstack((dynamics, output)), [0.0] * 8 + [1.0, 0.0])
    return solution[:8].reshape(2, 4).T, solution[8:]


def design_universal_tracking(
    plant: NominalPlant = NOMINAL_PLANT,
    omega_max: float = OMEGA_MAX,
    Q_diag: Sequence[float] = Q_DIAG,
    R_diag: Sequence[float] = R_DIAG,
    estimator_Q_diag: Sequence[float] = ESTIMATOR_Q_DIAG,
    estimator_R_diag: Sequence[float] = ESTIMATOR_R_DIAG,
) -> dict[str, np.ndarray | float]:
    """Gain schedule of the universal tracker: LQR on (4.98) and reference gains per omega.

    Parameters
    ----------
    plant : NominalPlant
    omega_max : float
        Largest scheduled angular velocity [rad/s], > 0.
    Q_diag : sequence of 14 float
        State weights, state order of :data:`Q_DIAG`.
    R_diag : sequence of 2 float
        Input weights of (V_x, V_y).
    estimator_Q_diag, estimator_R_diag : sequence of float
        Weights of the estimator (4.48).

    Returns
    -------
    dict
        ``K_table_x`` and ``K_table_y`` (N_OMEGA, 7): row i is the gain of the x (y) axis
        at ``omega_grid(omega_max)[i]`` on (eta, eta', eta'', angle, angle rate, position,
        velocity); ``K_r_table_x`` and ``K_r_table_y`` (N_OMEGA, 2): the reference gains
        ``Gamma + K_x Pi`` of :func:`circle_steady_state` on ``(r, r' / omega)`` of the
        axis [V/m] (at omega = 0 the position gain, the K_r of (4.78));
        ``omega_max`` [rad/s]; ``L`` (8, 4).
    """
    import control  # design time only: the FMUs import this module without python-control

    if not omega_max > 0.0:
        raise ValueError(f"omega_max must be positive, got {omega_max}")
    Q, R = np.diag(np.asarray(Q_diag, dtype=float)), np.diag(np.asarray(R_diag, dtype=float))
    if Q.shape != (N_STATES, N_STATES) or R.shape != (2, 2):
        raise ValueError(f"Q_diag needs {N_STATES} and R_diag 2 entries, got {len(Q)}, {len(R)}")
    axes = (
        axis_matrices(plant.tau_x, plant.K_x, plant.l, plant.g),
        axis_matrices(plant.tau_y, plant.K_y, plant.l, plant.g),
    )
    gains: tuple[list, list] = ([], [])
    reference_gains: tuple[list, list] = ([], [])
    for omega in omega_grid(omega_max):
        K, _, _ = control.lqr(*augmented_matrices(plant, float(omega)), Q, R)
        for axis, K_axis in enumerate(axis_gains(K)):
            Pi, Gamma = circle_steady_state(*axes[axis], float(omega))
            gains[axis].append(K_axis)
            reference_gains[axis].append(Gamma + K_axis[SERVO_ORDER:] @ Pi)
    return {
        "K_table_x": np.array(gains[0]),
        "K_table_y": np.array(gains[1]),
        "K_r_table_x": np.array(reference_gains[0]),
        "K_r_table_y": np.array(reference_gains[1]),
        "omega_max": float(omega_max),
        "L": design_estimator(plant, estimator_Q_diag, estimator_R_diag),
    }


def servo_transition(omega: float, h: float) -> tuple[float, float, float]:
    """Exact step of the servo-compensator of :func:`servo_matrices` with ``e`` held.

    Over ``h`` with ``e`` constant, ``(eta, eta', eta'')`` of ``s (s^2 + omega^2)`` advance
    by ``exp(A~ h)`` and its input integral, whose entries are ``1``,
    ``s1 = sin(omega h) / omega``, ``s2 = (1 - cos(omega h)) / omega^2`` and
    ``s3 = (h - s1) / omega^2``:

        eta+   = eta + s1 eta' + s2 eta'' + s3 e
        eta'+  = (1 - omega^2 s2) eta' + s1 eta'' + s2 e
        eta''+ = -omega^2 s1 eta' + (1 - omega^2 s2) eta'' + s1 e

    Parameters
    ----------
    omega : float
        Angular velocity of the internal model [rad/s], >= 0.
    h : float
        Step size [s].

    Returns
    -------
    s1, s2, s3 : float
        [s, s^2, s^3]; by their Taylor series where ``omega h`` is small (exact to
        rounding there, and at omega = 0 the triple integrator h, h^2/2, h^3/6).
    """
    q = (omega * h) ** 2
    if q < 1e-2:  # the series' next terms are below q^4/9! < 3e-14 relative
        s1 = h * (1.0 - q / 6.0 * (1.0 - q / 20.0 * (1.0 - q / 42.0)))
        s2 = h * h * (0.5 - q / 24.0 * (1.0 - q / 30.0 * (1.0 - q / 56.0)))
        s3 = h * h * h * (1.0 / 6.0 - q / 120.0 * (1.0 - q / 42.0 * (1.0 - q / 72.0)))
        return s1, s2, s3
    s1 = math.sin(omega * h) / omega
    s2 = (1.0 - math.cos(omega * h)) / omega**2
    return s1, s2, (h - s1) / omega**2


class UniversalTrackingLaw(EstimatedLaw):
    """``u = -K_x xhat - K_eta eta + K_r w`` (4.37), the gains scheduled on the reference's omega.

    At every step: the reference's angular velocity is updated from its turn since the
    last step, ``atan2(r_prev x r, r_prev . r) / h`` (limited to ``omega_max``), through
    a first-order low-pass of time constant ``omega_filter_time``; the gains at that
    omega are interpolated linearly in the tables; the voltages come from the current
    estimate and servo states and from the reference ``w = (r, r' / omega)`` of each
    axis on a circle about the centre, ``(r_x, -r_y)`` and ``(r_y, r_x)`` (the second
    entries' signs flipped for a clockwise turn); then the estimators advance with those
    voltages and the measurements, and the servo states by :func:`servo_transition` at
    that omega with the position errors ``x - r_x``, ``y - r_y`` (4.33), all held over
    the step.

    Filtering omega rather than r' keeps the estimate unbiased on a circle: the polar
    rate of a low-passed r' is ``omega / (1 + (omega T)^2)``, that of the turn omega.

    Parameters
    ----------
    K_table_x, K_table_y : array_like, shape (N_OMEGA, 7)
        Feedback gain schedule of :func:`design_universal_tracking`.
    K_r_table_x, K_r_table_y : array_like, shape (N_OMEGA, 2)
        Reference gain schedule of :func:`design_universal_tracking` [V/m].
    omega_max : float
        Angular velocity of the last table row [rad/s]; the rows are evenly spaced from 0.
    L : array_like, shape (8, 4)
        Estimator gain (4.48).
    omega_filter_time : float
        Time constant of the angular velocity's low-pass [s], > 0.
    plant : NominalPlant
        Model of the estimator.

    Attributes
    ----------
    omega : float
        Filtered angular velocity of the reference [rad/s] (signed).
    """

    def __init__(
        self,
        K_table_x,
        K_table_y,
        K_r_table_x,
        K_r_table_y,
        omega_max: float,
        L,
        omega_filter_time: float = OMEGA_FILTER_TIME,
        plant: NominalPlant = NOMINAL_PLANT,
    ):
        # One table per axis: the 7 feedback gains, then the 2 reference gains of a row.
        tables = [
            np.hstack((np.asarray(K, dtype=float), np.asarray(K_r, dtype=float)))
            for K, K_r in ((K_table_x, K_r_table_x), (K_table_y, K_r_table_y))
        ]
        if any(table.shape != (N_OMEGA, 9) for table in tables):
            raise ValueError(
                f"K_table_x, K_table_y must be ({N_OMEGA}, 7) and K_r_table_x, K_r_table_y "
                f"({N_OMEGA}, 2), got {tables[0].shape}, {tables[1].shape} together"
            )
        if not (omega_max > 0.0 and omega_filter_time > 0.0):
            raise ValueError(
                f"omega_max and omega_filter_time must be positive, got "
                f"{omega_max}, {omega_filter_time}"
            )
        # Rows and row-to-row slopes as plain floats: the products below run 1000 times
        # per simulated second.
        self._rows_x, self._rows_y = ([tuple(map(float, row)) for row in t] for t in tables)
        self._slopes_x, self._slopes_y = (
            [tuple(map(float, row)) for row in np.diff(t, axis=0)] for t in tables
        )
        self.omega_max = float(omega_max)
        self._per_omega = (N_OMEGA - 1) / self.omega_max
        self._filter_time = float(omega_filter_time)
        super().__init__(L, plant)
        self._h = 0.0
        self._filter_gain = 0.0
        self._servo_omega = math.nan
        self._servo = (0.0, 0.0, 0.0)
        self.reset()

    def reset(self) -> None:
        """Zero the servo states and omega, start the estimates at the upright equilibrium."""
        super().reset()
        self.eta_x = self.eta_x_dot = self.eta_x_ddot = 0.0
        self.eta_y = self.eta_y_dot = self.eta_y_ddot = 0.0
        self.omega = 0.0
        self._r_x = self._r_y = 0.0

    def gains(self, omega: float) -> tuple[np.ndarray, np.ndarray]:
        """Interpolated gains ``(K_x, K_y)``, each shape (9,), at ``|omega|`` [rad/s].

        Order of each: the feedback gains on (eta, eta', eta'', angle, angle rate,
        position, velocity), then the reference gains on (r, r' / omega) of the axis.
        """
        grid = omega_grid(self.omega_max)
        w = min(abs(omega), self.omega_max)
        return tuple(
            np.array([np.interp(w, grid, column) for column in np.transpose(rows)])
            for rows in (self._rows_x, self._rows_y)
        )

    def step(
        self, psi: float, vartheta: float, x: float, y: float, r_x: float, r_y: float, h: float
    ) -> tuple[float, float]:
        """Voltages (V_x, V_y) [V] to hold over the next ``h`` [s]; advances the states.

        Parameters are the measured angles [rad], cart positions [m] and the reference
        cart positions [m].
        """
        if h != self._h:
            self._filter_gain, self._h = -math.expm1(-h / self._filter_time), h
            self._servo_omega = math.nan  # the servo transition is recomputed for this h
        # The reference's turn since the last step: omega = (r_x r_y' - r_y r_x') / |r|^2.
        turn = math.atan2(self._r_x * r_y - self._r_y * r_x, self._r_x * r_x + self._r_y * r_y)
        self._r_x, self._r_y = r_x, r_y
        limit = self.omega_max
        omega_raw = max(-limit, min(limit, turn / h))
        self.omega += self._filter_gain * (omega_raw - self.omega)
        w = abs(self.omega)
        position = w * self._per_omega
        i = min(int(position), N_OMEGA - 2)
        f = position - i
        ex, ey = self._x_axis, self._y_axis
        a, b, c, d = ex.angle, ex.angle_rate, ex.position, ex.velocity
        e, g, k, m = ey.angle, ey.angle_rate, ey.position, ey.velocity
        n0, n1, n2 = self.eta_x, self.eta_x_dot, self.eta_x_ddot
        p0, p1, p2 = self.eta_y, self.eta_y_dot, self.eta_y_ddot
        # (r, r' / omega) of each axis on a circle about the centre (4.94)/(4.95).
        turn_sign = 1.0 if self.omega >= 0.0 else -1.0
        q_x, q_y = -turn_sign * r_y, turn_sign * r_x
        Kx, Dx, Ky, Dy = self._rows_x[i], self._slopes_x[i], self._rows_y[i], self._slopes_y[i]
        V_x = (
            Kx[7] * r_x + Kx[8] * q_x
            - Kx[0] * n0 - Kx[1] * n1 - Kx[2] * n2 - Kx[3] * a - Kx[4] * b - Kx[5] * c - Kx[6] * d
            + f * (
                Dx[7] * r_x + Dx[8] * q_x
                - Dx[0] * n0 - Dx[1] * n1 - Dx[2] * n2 - Dx[3] * a - Dx[4] * b - Dx[5] * c
                - Dx[6] * d
            )
        )  # fmt: skip
        V_y = (
            Ky[7] * r_y + Ky[8] * q_y
            - Ky[0] * p0 - Ky[1] * p1 - Ky[2] * p2 - Ky[3] * e - Ky[4] * g - Ky[5] * k - Ky[6] * m
            + f * (
                Dy[7] * r_y + Dy[8] * q_y
                - Dy[0] * p0 - Dy[1] * p1 - Dy[2] * p2 - Dy[3] * e - Dy[4] * g - Dy[5] * k
                - Dy[6] * m
            )
        )  # fmt: skip
        ex.update(V_x, psi, x, h)
        ey.update(V_y, vartheta, y, h)
        if w != self._servo_omega:  # constant on the hold and the ramp (omega = 0)
            self._servo, self._servo_omega = servo_transition(w, h), w
        s1, s2, s3 = self._servo
        w2 = w * w
        cos_wh = 1.0 - w2 * s2
        e_x, e_y = x - r_x, y - r_y  # (4.33)
        self.eta_x = n0 + s1 * n1 + s2 * n2 + s3 * e_x
        self.eta_x_dot = cos_wh * n1 + s1 * n2 + s2 * e_x
        self.eta_x_ddot = -w2 * s1 * n1 + cos_wh * n2 + s1 * e_x
        self.eta_y = p0 + s1 * p1 + s2 * p2 + s3 * e_y
        self.eta_y_dot = cos_wh * p1 + s1 * p2 + s2 * e_y
        self.eta_y_ddot = -w2 * s1 * p1 + cos_wh * p2 + s1 * e_y
        return V_x, V_y
