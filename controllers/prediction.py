"""Compensation of the camera's delay by state prediction (thesis 6.2).

The camera measures the angles every ``period`` and each measurement reaches the
controller ``delay`` after its capture (camera/model.py), so at time ``t`` the held
measurement is the frame captured at ``floor((t - delay) / period) * period``.  Seen at
the delayed time ``tau = t - delay`` that is an undelayed sample-and-hold.  The
prediction stage therefore

1. runs a Kalman filter of each axis at ``tau`` (:class:`SampledKalmanEstimator`): it
   advances with the input of ``tau`` (kept in a fixed-size history) and, once per frame,
   at the frame's capture instant, corrects with the frame and the cart position of that
   instant (also kept) by the steady-state gain for measurements every ``period``
   (:func:`sampled_kalman_gain`, designed from the noise intensities of (4.48));
2. brings its estimate from ``tau`` to the present with the design model (4.42) and the
   inputs applied since:
   ``x(t) = Phi^N xhat(tau) + sum_k Phi^(N-1-k) Gamma u(tau + k h)``, ``N = delay / h``,
   with ``Phi``, ``Gamma`` the exact zero-order-hold transition over one step ``h``.

This is the state predictor of finite-spectrum assignment (Manitius and Olbrot 1979), the
state-space form of the Smith predictor: on the linear model with exact parameters the
loop has the poles of the undelayed loop whatever the delay.  The sum is evaluated as
written (a finite impulse response over the last ``N`` inputs), not by the recursion
``x+ = Phi x + Gamma u + ...``, which would integrate rounding errors through the unstable
pendulum pole ``sqrt(g/l)``.

Every law of :mod:`controllers` uses the estimator (4.48) on the linear model (4.42), the
nonlinear (4.2.1.3, 4.2.2.4) and adaptive (4.2.1.4, 4.2.2.2) laws included, so one
predictor on that model serves all of them (:meth:`controllers.estimator.EstimatedLaw.
compensate_delay`): the laws receive the predicted state in place of the estimate.
"""

from __future__ import annotations

import inspect
import math
from collections import deque
from operator import mul

import numpy as np

from pendulum3d.controllers.estimator import AXIS_C, NOMINAL_PLANT, AxisState, design_estimator
from pendulum3d.controllers.linear_model import NominalPlant, axis_matrices

__all__ = [
    "ESTIMATOR_WEIGHTS",
    "DelayCompensatedEstimator",
    "SampledKalmanEstimator",
    "delay_compensated_estimators",
    "delay_steps",
    "sampled_kalman_gain",
    "sampled_noise",
    "zero_order_hold",
]

#: Norm of ``M h / 2^s`` below which the Taylor series of ``exp`` is summed (then squared).
_TAYLOR_NORM = 0.5
#: Terms of that series: 0.5^19 / 19! < 1e-22, below double precision.
_TAYLOR_TERMS = 18
#: Relative tolerance on ``delay / h`` being a whole number.
_WHOLE_TOLERANCE = 1e-9
#: The noise intensities (4.48) is designed with, which the frame gain is designed from.
ESTIMATOR_WEIGHTS = {
    name: parameter.default
    for name, parameter in inspect.signature(design_estimator).parameters.items()
    if name in ("Q_diag", "R_diag")
}
#: Riccati iterations allowed, and the relative change at which ``P`` has converged.
_RICCATI_ITERATIONS = 100_000
_RICCATI_TOLERANCE = 1e-14


def _expm(M: np.ndarray) -> np.ndarray:
    """Matrix exponential of a square ``M`` by scaling and squaring of its Taylor series."""
    norm = float(np.max(np.sum(np.abs(M), axis=1)))  # infinity norm
    squarings = max(0, math.ceil(math.log2(norm / _TAYLOR_NORM))) if norm > 0.0 else 0
    M = M / 2.0**squarings
    term = np.eye(M.shape[0])
    exponential = term.copy()
    for k in range(1, _TAYLOR_TERMS + 1):
        term = term @ M / k
        exponential += term
    for _ in range(squarings):
        exponential = exponential @ exponential
    return exponential


def zero_order_hold(F: np.ndarray, G: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact transition of ``z' = F z + G w`` over ``h`` with ``w`` held (zero-order hold).

    ``exp([[F, G], [0, 0]] h) = [[Phi, Gamma], [0, I]]``, the matrix exponential by
    scaling and squaring of its Taylor series (NumPy only: the FMUs have no SciPy).

    Parameters
    ----------
    F : array_like, shape (n, n)
    G : array_like, shape (n, m)
    h : float
        Step [s], >= 0.

    Returns
    -------
    Phi : ndarray, shape (n, n)
    Gamma : ndarray, shape (n, m)
    """
    if not h >= 0.0:
        raise ValueError(f"step must be >= 0, got {h}")
    F = np.asarray(F, dtype=float)
    G = np.asarray(G, dtype=float).reshape(F.shape[0], -1)
    n, m = G.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = F * h, G * h
    exponential = _expm(M)
    return exponential[:n, :n], exponential[:n, n:]


def sampled_noise(F: np.ndarray, Q: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition and process-noise covariance of ``z' = F z + w`` sampled every ``T``.

    ``Phi = exp(F T)``, ``Q_T = int_0^T exp(F s) Q exp(F s)^T ds`` for white ``w`` of
    intensity ``Q`` (Van Loan 1978: ``exp([[-F, Q], [0, F^T]] T)``).

    Parameters
    ----------
    F, Q : array_like, shape (n, n)
    T : float
        Sampling period [s], > 0.

    Returns
    -------
    Phi, Q_T : ndarray, shape (n, n)
    """
    F = np.asarray(F, dtype=float)
    n = F.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -F * T, np.asarray(Q, dtype=float) * T, F.T * T
    exponential = _expm(M)
    Phi = exponential[n:, n:].T
    Q_T = Phi @ exponential[:n, n:]
    return Phi, (Q_T + Q_T.T) / 2.0


def sampled_kalman_gain(
    A: np.ndarray, Q: np.ndarray, R: np.ndarray, T: float, C: np.ndarray = AXIS_C
) -> np.ndarray:
    """Steady-state Kalman gain of one axis measured every ``T`` (filtered form).

    The continuous design (4.48) weighs process noise of intensity ``Q`` against
    measurement noise of intensity ``R``; sampled every ``T`` that is the process noise
    ``Q_T`` of :func:`sampled_noise` per period and the measurement-noise covariance
    ``R / T`` (white noise averaged over ``T``).  The prior covariance ``P`` solves the
    discrete Riccati equation ``P = Phi (P - P C^T (C P C^T + R/T)^-1 C P) Phi^T + Q_T``,
    iterated from ``Q_T`` (NumPy only, for the FMUs); the gain is
    ``K = P C^T (C P C^T + R/T)^-1``: ``x+ = x- + K (y - C x-)``.

    Parameters
    ----------
    A : array_like, shape (n, n)
    Q : array_like, shape (n, n)
        Process-noise intensity.
    R : array_like, shape (p, p)
        Measurement-noise intensity.
    T : float
        Measurement period [s].
    C : array_like, shape (p, n)

    Returns
    -------
    K : ndarray, shape (n, p)
    """
    Phi, Q_T = sampled_noise(A, Q, T)
    C = np.asarray(C, dtype=float)
    R_T = np.asarray(R, dtype=float) / T
    P = Q_T
    for _ in range(_RICCATI_ITERATIONS):
        K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R_T)
        posterior = P - K @ C @ P
        following = Phi @ posterior @ Phi.T + Q_T
        following = (following + following.T) / 2.0
        if np.max(np.abs(following - P)) <= _RICCATI_TOLERANCE * np.max(np.abs(P)):
            return following @ C.T @ np.linalg.inv(C @ following @ C.T + R_T)
        P = following
    raise ValueError(f"the sampled Riccati equation did not converge for period {T} s")


def delay_steps(delay: float, h: float, name: str = "camera_delay") -> int:
    """``delay / h`` as a whole number of steps.

    Raises
    ------
    ValueError
        If ``delay`` is negative or not a whole multiple of ``h``; ``name`` names it.
    """
    if delay < 0.0 or not h > 0.0:
        raise ValueError(f"need {name} >= 0 and step > 0, got {delay} and {h}")
    steps = round(delay / h)
    if abs(delay / h - steps) > _WHOLE_TOLERANCE * max(1.0, steps):
        raise ValueError(
            f"the prediction needs {name} = {delay:g} s to be a whole multiple of the step {h:g} s"
        )
    return steps


def _floats(matrix: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in matrix)


class SampledKalmanEstimator(AxisState):
    """Kalman filter of one axis for a measurement taken every camera period (6.2).

    The estimator (4.48) applies its continuous gain at every step to the held camera
    angle, as if the angle of the last frame were still the present one.  Run at the
    capture instant (:class:`DelayCompensatedEstimator`), this filter instead corrects
    the estimate once per frame, at the instant the frame was taken, with the gain of
    :func:`sampled_kalman_gain` for the design weights of (4.48), and between frames
    advances it with the exact zero-order-hold model and the input.

    Parameters
    ----------
    A : array_like, shape (4, 4)
        Axis model of (4.42).
    B : array_like, shape (4, 1)
        Input matrix for the motor voltage [V].
    K : array_like, shape (4, 2)
        Gain for the outputs (angle [rad], cart position [m]) at a frame.

    Attributes
    ----------
    angle, angle_rate, position, velocity : float
        Current estimate [rad, rad/s, m, m/s].
    """

    def __init__(self, A, B, K):
        self._A = np.asarray(A, dtype=float).reshape(4, 4)
        self._B = np.asarray(B, dtype=float).reshape(4, 1)
        self._gain = _floats(np.asarray(K, dtype=float).reshape(4, 2))
        self._h = 0.0
        self._rows: tuple[tuple[float, ...], ...] = ()  # [Phi | Gamma] over h
        self.reset()

    def start(self, angle: float, position: float) -> None:
        """Take the first frame [rad, m] as the measured states (their prior is unknown)."""
        self.angle, self.position = angle, position

    def correct(self, angle: float, position: float) -> None:
        """Correct the estimate with the frame taken now: ``x += K (y - C x)`` [rad, m]."""
        e_angle, e_position = angle - self.angle, position - self.position
        (k00, k01), (k10, k11), (k20, k21), (k30, k31) = self._gain
        self.angle += k00 * e_angle + k01 * e_position
        self.angle_rate += k10 * e_angle + k11 * e_position
        self.position += k20 * e_angle + k21 * e_position
        self.velocity += k30 * e_angle + k31 * e_position

    def update(self, u: float, h: float) -> None:
        """Advance by ``h`` [s] with ``u`` [V] held (the frames enter by :meth:`correct`)."""
        if h != self._h:
            Phi, Gamma = zero_order_hold(self._A, self._B, h)
            self._rows, self._h = _floats(np.hstack((Phi, Gamma))), h
        a, b, c, d = self.angle, self.angle_rate, self.position, self.velocity
        r0, r1, r2, r3 = self._rows
        self.angle = r0[0] * a + r0[1] * b + r0[2] * c + r0[3] * d + r0[4] * u
        self.angle_rate = r1[0] * a + r1[1] * b + r1[2] * c + r1[3] * d + r1[4] * u
        self.position = r2[0] * a + r2[1] * b + r2[2] * c + r2[3] * d + r2[4] * u
        self.velocity = r3[0] * a + r3[1] * b + r3[2] * c + r3[3] * d + r3[4] * u


class DelayCompensatedEstimator(AxisState):
    """The Kalman filter of one axis at the capture instant, predicted to the present.

    A drop-in replacement of :class:`controllers.estimator.AxisEstimator`: the control
    laws read ``angle``, ``angle_rate``, ``position``, ``velocity`` (here the predicted
    present state) and call :meth:`update` once per step.

    Parameters
    ----------
    A : array_like, shape (4, 4)
        Axis model of (4.42) (:func:`controllers.linear_model.axis_matrices`).
    B : array_like, shape (4, 1)
        Input matrix for the motor voltage [V].
    K : array_like, shape (4, 2)
        Gain of the axis for one frame (:func:`sampled_kalman_gain`).
    delay, period : float
        Camera delay from capture to visible measurement and sampling period [s] (6.2);
        whole multiples of the step the law is called with.  Frames are captured at
        whole multiples of ``period`` from the law's first step at ``t = 0``
        (camera/model.py).

    Attributes
    ----------
    angle, angle_rate, position, velocity : float
        Predicted present state [rad, rad/s, m, m/s].
    captured_angle : float
        The delayed estimate of the angle at the capture instant of the frame visible
        now [rad] (see :meth:`present_measurement`).
    delayed : SampledKalmanEstimator
        The Kalman filter running at ``t - delay``.
    """

    def __init__(self, A, B, K, delay: float, period: float):
        self._A = np.asarray(A, dtype=float).reshape(4, 4)
        self._B = np.asarray(B, dtype=float).reshape(4, 1)
        self.delayed = SampledKalmanEstimator(self._A, self._B, K)
        if not delay >= 0.0:
            raise ValueError(f"camera delay must be >= 0, got {delay}")
        if not period > 0.0:
            raise ValueError(f"camera period must be > 0, got {period}")
        self.delay, self.period = float(delay), float(period)
        self._h = 0.0
        self._frame_steps = 1  # steps per camera period
        self._phase = 0  # steps of the delayed instant since its frame's capture
        self._to_first = 0  # steps until the delayed instant is 0, the first frame's capture
        self._inputs: deque[float] = deque()
        self._positions: deque[float] = deque()
        self._rows: tuple[tuple[float, ...], ...] = ()  # Phi^N
        self._weights: tuple[tuple[float, ...], ...] = ()  # Phi^(N-j) Gamma per history slot
        self.reset()

    def reset(self) -> None:
        """Estimate at the upright equilibrium at the table centre, histories cleared."""
        self.delayed.reset()
        self._inputs.clear()
        self._positions.clear()
        self._h = 0.0
        super().reset()
        self.captured_angle = 0.0

    def _prepare(self, h: float, position: float) -> None:
        """Transition rows for step ``h``; histories at rest (``u = 0``, cart at ``position``)."""
        if self._inputs:
            raise ValueError(f"the prediction needs a constant step, got {h} after {self._h}")
        steps = delay_steps(self.delay, h)
        self._frame_steps = delay_steps(self.period, h, "camera_period")
        self._phase = -steps % self._frame_steps  # the delayed instant starts at -delay
        Phi, Gamma = zero_order_hold(self._A, self._B, h)
        # Slot 0 of the histories is u(t - delay), already inside the delayed estimate; slot j
        # (1..N) is u(t - delay + j h), which reaches the present through Phi^(N-j) Gamma.
        powers = []  # Gamma, Phi Gamma, .., Phi^(N-1) Gamma
        response = Gamma[:, 0]
        for _ in range(steps):
            powers.append(response)
            response = Phi @ response
        self._weights = _floats(np.column_stack([np.zeros(4), *powers[::-1]]))
        self._rows = _floats(np.linalg.matrix_power(Phi, steps))
        self._inputs = deque([0.0] * (steps + 1), maxlen=steps + 1)
        self._positions = deque([float(position)] * (steps + 1), maxlen=steps + 1)
        self._to_first = steps + 1
        self._h = h

    def update(self, u: float, angle: float, position: float, h: float) -> None:
        """Advance by ``h`` [s]: the delayed estimate with its inputs, then predict to now.

        Parameters
        ----------
        u : float
            Motor voltage applied over the step [V].
        angle : float
            Measured angle visible now (captured ``delay`` or more before) [rad].
        position : float
            Measured cart position now [m] (not delayed: the stepper-motor count).
        h : float
            Step size [s]; constant over a run.
        """
        if h != self._h:
            self._prepare(h, position)
        inputs, positions = self._inputs, self._positions
        inputs.append(u)  # drops u(t - delay - h): slot 0 is now u(t - delay)
        positions.append(position)
        delayed = self.delayed
        if self._to_first:  # no frame taken yet at the delayed instant (t < delay)
            self._to_first -= 1
            if not self._to_first:  # the first frame, taken at 0, is visible now
                delayed.start(angle, positions[0])
        elif not self._phase:  # the frame visible now was taken at the delayed instant
            delayed.correct(angle, positions[0])
        delayed.update(inputs[0], h)
        phase = self._phase + 1
        if phase == self._frame_steps:  # a capture instant: this frame is visible next step
            phase = 0
            self.captured_angle = delayed.angle
        self._phase = phase
        self.predict()

    def present_measurement(self, angle: float) -> float:
        """The measured ``angle`` [rad] brought from its capture instant to the present.

        ``angle + angle_hat(t) - angle_hat(t_capture)``: the measurement plus the change
        the model (4.42) predicts since the frame was taken (the Smith predictor's
        correction), for laws that act on the measured angle itself (PID, 4.2.1.1).
        """
        return angle + self.angle - self.captured_angle

    def predict(self) -> None:
        """Bring the delayed estimate to the present with the inputs applied since.

        ``x(t) = Phi^N xhat(t - delay) + sum_j Phi^(N-j) Gamma u(t - delay + j h)``; called by
        :meth:`update` (the histories hold the inputs up to the present step).
        """
        delayed, inputs = self.delayed, self._inputs
        a, b, c, d = delayed.angle, delayed.angle_rate, delayed.position, delayed.velocity
        (r0, r1, r2, r3), (w0, w1, w2, w3) = self._rows, self._weights
        self.angle = r0[0] * a + r0[1] * b + r0[2] * c + r0[3] * d + sum(map(mul, w0, inputs))
        self.angle_rate = r1[0] * a + r1[1] * b + r1[2] * c + r1[3] * d + sum(map(mul, w1, inputs))
        self.position = r2[0] * a + r2[1] * b + r2[2] * c + r2[3] * d + sum(map(mul, w2, inputs))
        self.velocity = r3[0] * a + r3[1] * b + r3[2] * c + r3[3] * d + sum(map(mul, w3, inputs))


def delay_compensated_estimators(
    plant: NominalPlant = NOMINAL_PLANT,
    delay: float = 0.008,
    period: float = 0.008,
    Q_diag=ESTIMATOR_WEIGHTS["Q_diag"],
    R_diag=ESTIMATOR_WEIGHTS["R_diag"],
) -> tuple[DelayCompensatedEstimator, DelayCompensatedEstimator]:
    """The x-axis and y-axis predictors, each with the Kalman gain for frames every ``period``.

    The counterpart of :func:`controllers.estimator.axis_estimators`; ``delay`` and
    ``period`` [s] are the camera's, 8 ms each in 6.2.  ``Q_diag`` (8, state order of
    (4.42)) and ``R_diag`` (4: psi, x, vartheta, y) are the noise intensities
    :func:`controllers.estimator.design_estimator` designs (4.48) with, by default the
    thesis's.
    """
    if not period > 0.0:
        raise ValueError(f"camera period must be > 0, got {period}")
    Q = np.diag(np.asarray(Q_diag, dtype=float))
    R = np.diag(np.asarray(R_diag, dtype=float))
    estimators = []
    for axis, (tau, K_motor) in enumerate(((plant.tau_x, plant.K_x), (plant.tau_y, plant.K_y))):
        A, B = axis_matrices(tau, K_motor, plant.l, plant.g)
        axis_states, axis_outputs = slice(4 * axis, 4 * axis + 4), slice(2 * axis, 2 * axis + 2)
        K = sampled_kalman_gain(
            A, Q[axis_states, axis_states], R[axis_outputs, axis_outputs], period
        )
        estimators.append(DelayCompensatedEstimator(A, B, K, delay, period))
    return tuple(estimators)
