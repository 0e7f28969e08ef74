"""LQR state feedback with an estimator for the double 3D inverted pendulum (thesis 6.2).

Design (python-control, design time only) on the 12-state linearisation about the
upright equilibrium (:func:`controllers.double_linear_model.double_plant_matrices`): the
LQR gain ``K`` for the weights :data:`Q_DIAG`, :data:`R_DIAG` and the gain ``L`` of a
full-order estimator (continuous Kalman filter, ``control.lqe``) for the noise intensities
:data:`ESTIMATOR_Q_DIAG`, :data:`ESTIMATOR_R_DIAG`, the analogues of (4.46)-(4.48) of the
single pendulum.  The measurements are the camera's four angles and the cart's position.

Run time: :class:`DoubleStateFeedbackLaw`, ``U = -K xhat``.  Without prediction the
estimator integrates ``xhat' = A xhat + B u + L (y - C xhat)`` with the held camera
angles over each step (exact zero-order hold).  With prediction (``compensate_delay``,
thesis 6.2, docs/delay-compensation.md) it is the predictor of
:mod:`controllers.prediction` on the 12 states: a Kalman filter at the capture instant
``tau = t - delay``, corrected once per frame with the gain of
:func:`controllers.prediction.sampled_kalman_gain`, and the prediction
``x(t) = Phi^N xhat(tau) + sum_k Phi^(N-1-k) Gamma u(tau + k h)`` to the present.
Plain floats on the per-step path.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

from pendulum3d.controllers.double_linear_model import DoubleNominalPlant, double_plant_matrices
from pendulum3d.controllers.prediction import delay_steps, sampled_kalman_gain, zero_order_hold
from pendulum3d.controllers.state_feedback import position_reference_gain

__all__ = [
    "ESTIMATOR_Q_DIAG",
    "ESTIMATOR_R_DIAG",
    "MEASURED",
    "Q_DIAG",
    "R_DIAG",
    "DoubleStateFeedbackLaw",
    "design_double_state_feedback",
    "design_double_state_feedback_tracking",
    "output_matrix",
]

#: The design model: the default double pendulum (plant/double_model.py).
NOMINAL = DoubleNominalPlant()
#: LQR state weights, state order of plant.double_model.STATE_NAMES.  Our choice (the
#: thesis has no double pendulum design): the single pendulum's cart weight 1000 of (4.46)
#: and angle weights 100 on both links, rates unweighted.
Q_DIAG = (100.0, 0.0, 1000.0, 0.0, 100.0, 0.0, 1000.0, 0.0, 100.0, 0.0, 100.0, 0.0)
#: Input weights: (4.46)'s 0.004 of the x axis on both axes.
R_DIAG = (0.004, 0.004)
#: Measured states: the four angles (camera) and the cart positions (motor count).
MEASURED = (0, 4, 8, 10, 2, 6)
#: Estimator noise intensities, the pattern of (4.48): 10 on angles, rates and
#: velocities, 1000 on the cart positions; 0.01 on every measurement.
ESTIMATOR_Q_DIAG = (10.0, 10.0, 1000.0, 10.0, 10.0, 10.0, 1000.0, 10.0, 10.0, 10.0, 10.0, 10.0)
ESTIMATOR_R_DIAG = (0.01,) * 6


def output_matrix() -> np.ndarray:
    """``C``, shape (6, 12): measurements ``(psi, vartheta, psi_2, vartheta_2, x, y)``."""
    C = np.zeros((6, 12))
    for row, column in enumerate(MEASURED):
        C[row, column] = 1.0
    return C


def design_double_state_feedback(
    Q_diag: Sequence[float] = Q_DIAG,
    R_diag: Sequence[float] = R_DIAG,
    estimator_Q_diag: Sequence[float] = ESTIMATOR_Q_DIAG,
    estimator_R_diag: Sequence[float] = ESTIMATOR_R_DIAG,
) -> dict[str, np.ndarray]:
    """LQR gain ``K`` and estimator gain ``L`` on the 12-state linearisation.

    Returns
    -------
    dict
        ``K`` shape (2, 12), ``U = -K X`` [V]; ``L`` shape (12, 6).
    """
    import control  # design time only: the FMU imports this module without python-control

    A, B = double_plant_matrices(NOMINAL)
    K, _, _ = control.lqr(A, B, np.diag(Q_diag), np.diag(R_diag))
    L, _, _ = control.lqe(
        A, np.eye(12), output_matrix(), np.diag(estimator_Q_diag), np.diag(estimator_R_diag)
    )
    return {"K": np.asarray(K), "L": np.asarray(L)}


def design_double_state_feedback_tracking(
    Q_diag: Sequence[float] = Q_DIAG,
    R_diag: Sequence[float] = R_DIAG,
    estimator_Q_diag: Sequence[float] = ESTIMATOR_Q_DIAG,
    estimator_R_diag: Sequence[float] = ESTIMATOR_R_DIAG,
) -> dict[str, np.ndarray]:
    """``K``, ``L`` of :func:`design_double_state_feedback` and the reference gain ``K_r``.

    ``K_r = -(C (A - B K)^-1 B)^-1`` as (4.78), ``C`` selecting the cart positions: unit
    DC gain from ``(r_x, r_y)`` to ``(x, y)``, ``U = K_r R - K xhat`` as (4.77).

    Returns
    -------
    dict
        ``K`` (2, 12), ``L`` (12, 6) and ``K_r`` (2, 2).
    """
    gains = design_double_state_feedback(Q_diag, R_diag, estimator_Q_diag, estimator_R_diag)
    A, B = double_plant_matrices(NOMINAL)
    positions = np.zeros((2, 12))
    positions[0, 2] = positions[1, 6] = 1.0
    gains["K_r"] = position_reference_gain(A, B, gains["K"], positions)
    return gains


def _rows(matrix: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in np.atleast_2d(matrix))


def _apply(rows: tuple[tuple[float, ...], ...], vector: Sequence[float]) -> list[float]:
    """Matrix times vector on plain floats (fixed order of the sums on every machine)."""
    return [sum(a * b for a, b in zip(row, vector, strict=True)) for row in rows]


class DoubleStateFeedbackLaw:
    """``U = -K xhat`` with the 12-state estimator, optionally predicting over the delay.

    Parameters
    ----------
    K : array_like, shape (2, 12)
    L : array_like, shape (12, 6)
        Continuous estimator gain of :func:`design_double_state_feedback`.
    K_r : array_like, shape (2, 2), optional
        Reference gain on ``(r_x, r_y)``, ``U = K_r R - K xhat`` (as (4.77)); zero
        (regulation) if omitted.
    plant : DoubleNominalPlant
        The estimator's model (its upright linearisation).
    """

    def __init__(self, K, L, K_r=None, plant: DoubleNominalPlant = NOMINAL):
        K, L = np.asarray(K, dtype=float), np.asarray(L, dtype=float)
        K_r = np.zeros((2, 2)) if K_r is None else np.asarray(K_r, dtype=float)
        if K.shape != (2, 12) or L.shape != (12, 6) or K_r.shape != (2, 2):
            raise ValueError(
                f"K must be (2, 12), L (12, 6) and K_r (2, 2), got {K.shape}, {L.shape}, "
                f"{K_r.shape}"
            )
        self._K = _rows(K)
        self._K_r = _rows(K_r)
        self._A, self._B = double_plant_matrices(plant)
        self._L = L
        self._C = output_matrix()
        self._h = None
        self.delay_compensated = False
        self.reset()

    def compensate_delay(self, delay: float, period: float) -> None:
        """Filter each frame at its capture instant and predict to the present (6.2).

        Parameters
        ----------
        delay, period : float
            Camera latency and sampling period [s], whole multiples of the step.
        """
        self._delay, self._period = float(delay), float(period)
        self._frame_gain = sampled_kalman_gain(
            self._A, np.diag(ESTIMATOR_Q_DIAG), np.diag(ESTIMATOR_R_DIAG), period, self._C
        )
        self.delay_compensated = True
        self._h = None

    def reset(self) -> None:
        """Estimate back to the upright equilibrium, histories emptied."""
        self._xhat = [0.0] * 12
        self._n = 0
        self._h = None  # histories are filled again by _prepare at the next step

    def _prepare(self, h: float) -> None:
        """Transition matrices for the step ``h`` (once: the master's step is fixed)."""
        A, B, L, C = self._A, self._B, self._L, self._C
        self._h = h
        if not self.delay_compensated:
            # xhat' = (A - L C) xhat + [B, L] [u; y], held over h
            Phi, Gamma = zero_order_hold(A - L @ C, np.hstack([B, L]), h)
            self._Phi, self._Gamma = _rows(Phi), _rows(Gamma)
            return
        N = delay_steps(self._delay, h)
        self._N, self._every = N, delay_steps(self._period, h, "camera_period")
        Phi, Gamma = zero_order_hold(A, B, h)
        self._Phi, self._Gamma = _rows(Phi), _rows(Gamma)
        self._PhiN = _rows(np.linalg.matrix_power(Phi, N))
        # columns sum_k Phi^(N-1-k) Gamma u_k: one (12, 2) block per past input k
        self._impulse = tuple(
            _rows((np.linalg.matrix_power(Phi, N - 1 - k) @ Gamma).T) for k in range(N)
        )
        self._frame_rows = _rows(self._frame_gain)
        self._inputs = deque([(0.0, 0.0)] * N, maxlen=N) if N else deque()
        self._positions = deque([(0.0, 0.0)] * N, maxlen=N) if N else deque()

    def step(
        self,
        psi: float,
        vartheta: float,
        psi_2: float,
        vartheta_2: float,
        x: float,
        y: float,
        r_x: float,
        r_y: float,
        h: float,
    ) -> tuple[float, float]:
        """Voltages ``(V_x, V_y)`` [V] to hold over the next ``h`` [s].

        Parameters are the camera's four angles [rad], the cart position [m] and the
        reference cart position [m].
        """
        if h != self._h:
            self._prepare(h)
        measured = (psi, vartheta, psi_2, vartheta_2, x, y)
        reference = _apply(self._K_r, (r_x, r_y))
        if not self.delay_compensated:
            xhat = self._xhat
            V_x, V_y = (r - v for r, v in zip(reference, _apply(self._K, xhat), strict=True))
            drive = _apply(self._Gamma, (V_x, V_y, *measured))
            self._xhat = [a + b for a, b in zip(_apply(self._Phi, xhat), drive, strict=True)]
            return V_x, V_y
        return self._predicted_step(measured, x, y, reference)

    def _predicted_step(self, measured, x: float, y: float, reference) -> tuple[float, float]:
        N, xhat = self._N, self._xhat
        captured = self._n - N  # step index of the delayed time tau
        if captured >= 0 and captured % self._every == 0:
            # the frame taken at tau is visible now: correct with it and the cart of tau
            x_tau, y_tau = self._positions[0] if N else (x, y)
            y_frame = (*measured[:4], x_tau, y_tau)
            innovation = [y_frame[i] - xhat[MEASURED[i]] for i in range(6)]
            xhat = [a + b for a, b in zip(xhat, _apply(self._frame_rows, innovation), strict=True)]
        present = _apply(self._PhiN, xhat) if N else list(xhat)
        for block, (u_x, u_y) in zip(self._impulse, self._inputs, strict=True):
            for i in range(12):
                present[i] += block[0][i] * u_x + block[1][i] * u_y
        V_x, V_y = (r - v for r, v in zip(reference, _apply(self._K, present), strict=True))
        oldest = self._inputs[0] if N else (V_x, V_y)
        self._xhat = [
            a + b for a, b in zip(_apply(self._Phi, xhat), _apply(self._Gamma, oldest), strict=True)
        ]
        if N:
            self._inputs.append((V_x, V_y))
            self._positions.append((x, y))
        self._n += 1
        return V_x, V_y
