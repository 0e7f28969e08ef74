"""PID controller with compensator of [Bro06] (4.2.1.1), the thesis's reference regulator.

Figure 4.6, which shows the structure, is not in the text (docs/thesis-reproduction.md); 4.2.1.5
gives only the compensator ``[z1 z2 p1 p2] = [6 6 1 15]`` and the gains
``[K_P K_D K_I]`` = [-1100 -10 -100] (angle) and [-360 0 -20] (cart position).  The
structure used here, per axis (x with psi, y with vartheta)::

    V = C(s) PID_angle(0 - psi) + PID_position(r - x),
    C(s) = (s + z1)(s + z2) / ((s + p1)(s + p2)),   PID(e) = K_P e + K_D e' + K_I int(e)

* The errors are reference minus measurement, so the negative gains give
  ``V = +1100 psi + ...``: a positive psi needs a positive V (the sign of (4.47)), and
  ``V = +360 x + ...`` is the "wrong-way" cart gain every stabilising law of this plant
  has (compare 500 x in (4.47)).
* Why the compensator on the angle loop only: with the camera's 8 ms sampling and 8 ms
  delay (a 12 ms delay in the linear analysis, 5th-order Pade), on the linear model
  (4.42) the closed loop is stable with C(s) on the angle loop only (slowest poles
  -0.055 and -0.82 +- 1.51j, phase margin 37 deg on the x axis, 44 deg on the y axis),
  and unstable with C(s) on both loops (a pair at +0.17 +- 2.1j), on the position loop
  only (+0.77 +- 2.0j) or without it (+0.25 +- 2.0j).
* The angle rate for the D term comes from the shared estimator (4.48): differencing the
  8 ms-sampled camera angle would give spikes.

The compensator state is advanced with RK4 transition matrices cached by step size; the
integrals with the forward Euler rule.
"""

from __future__ import annotations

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

#: Compensator zeros and poles [z1, z2, p1, p2] [rad/s], 4.2.1.5.
COMPENSATOR = (6.0, 6.0, 1.0, 15.0)
#: [K_P, K_D, K_I] of the angle loop [V/rad, V s/rad, V/(rad s)], 4.2.1.5.
ANGLE_GAINS = (-1100.0, -10.0, -100.0)
#: [K_P, K_D, K_I] of the cart-position loop [V/m, V s/m, V/(m s)], 4.2.1.5.
POSITION_GAINS = (-360.0, 0.0, -20.0)


def design_pid(
    plant: NominalPlant = NOMINAL_PLANT,
    compensator: Sequence[float] = COMPENSATOR,
    angle_gains: Sequence[float] = ANGLE_GAINS,
    position_gains: Sequence[float] = POSITION_GAINS,
) -> dict[str, float | np.ndarray]:
    """Parameters of the PID regulator 4.2.1.5 (given by the thesis, nothing to compute).

    Returns
    -------
    dict
        ``z_1, z_2, p_1, p_2`` [rad/s]; ``K_P_angle, K_D_angle, K_I_angle``;
        ``K_P_position, K_D_position, K_I_position``; ``L`` (8, 4), the estimator (4.48)
        that supplies the rates.
    """
    z_1, z_2, p_1, p_2 = (float(v) for v in compensator)
    gains = {"z_1": z_1, "z_2": z_2, "p_1": p_1, "p_2": p_2}
    for loop, values in (("angle", angle_gains), ("position", position_gains)):
        for name, value in zip(("K_P", "K_D", "K_I"), values, strict=True):
            gains[f"{name}_{loop}"] = float(value)
    gains["L"] = design_estimator(plant)
    return gains


def compensator_matrices(z_1: float, z_2: float, p_1: float, p_2: float):
    """State-space form of ``C(s) = (s+z1)(s+z2)/((s+p1)(s+p2))``, controllable canonical.

    ``C(s) = 1 + (c_1 s + c_0) / (s^2 + a_1 s + a_0)``.

    Returns
    -------
    F : ndarray, shape (2, 2)
    G : ndarray, shape (2, 1)
    c : tuple of 2 float
        Output weights ``(c_0, c_1)`` of the state; the feed-through is 1.
    """
    a_0, a_1 = p_1 * p_2, p_1 + p_2
    F = np.array([[0.0, 1.0], [-a_0, -a_1]])
    G = np.array([[0.0], [1.0]])
    return F, G, (z_1 * z_2 - a_0, z_1 + z_2 - a_1)


class PidAxis:
    """``V = C(s) PID_angle(-angle) + PID_position(r - position)`` of one axis.

    Parameters
    ----------
    compensator : sequence of 4 float
        ``z1, z2, p1, p2`` [rad/s].
    angle_gains, position_gains : sequence of 3 float
        ``K_P, K_D, K_I`` of each loop.
    """

    def __init__(self, compensator: ArrayLike, angle_gains: ArrayLike, position_gains: ArrayLike):
        z_1, z_2, p_1, p_2 = (float(v) for v in compensator)  # ValueError unless 4 values
        F, G, (self._c0, self._c1) = compensator_matrices(z_1, z_2, p_1, p_2)
        k_p, k_d, k_i = (float(v) for v in angle_gains)
        self._angle = (k_p, k_d, k_i)
        k_p, k_d, k_i = (float(v) for v in position_gains)
        self._position = (k_p, k_d, k_i)
        self._transitions = TransitionCache(F, G)
        self._h = 0.0
        self._rows = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))  # rows of [Phi | Gamma] for h
        self.reset()

    def reset(self) -> None:
        """Integrals and compensator state to zero."""
        self.angle_integral = 0.0
        self.position_integral = 0.0
        self.w = 0.0
        self.w_dot = 0.0

    def step(
        self, angle: float, rate: float, position: float, velocity: float, r: float, h: float
    ) -> float:
        """Voltage [V]; advances integrals and compensator over ``h`` [s].

        ``angle`` and ``position`` are the measurements, ``rate`` and ``velocity`` the
        estimates [rad, rad/s, m, m/s]; ``r`` the reference position [m].
        """
        if h != self._h:
            self._rows, self._h = self._transitions.rows(h), h
        kp, kd, ki = self._angle
        pid_angle = -(kp * angle + kd * rate) + ki * self.angle_integral
        w, w_dot = self.w, self.w_dot
        compensated = self._c0 * w + self._c1 * w_dot + pid_angle
        kp, kd, ki = self._position
        error = r - position
        V = compensated + kp * error - kd * velocity + ki * self.position_integral
        (p00, p01, g0), (p10, p11, g1) = self._rows
        self.w = p00 * w + p01 * w_dot + g0 * pid_angle
        self.w_dot = p10 * w + p11 * w_dot + g1 * pid_angle
        self.angle_integral -= h * angle
        self.position_integral += h * error
        return V


class PidLaw(EstimatedLaw):
    """PID regulator 4.2.1.1 on both axes; rates from the estimator (4.48).

    Parameters
    ----------
    compensator : sequence of 4 float
    angle_gains, position_gains : sequence of 3 float
    L : array_like, shape (8, 4)
    plant : NominalPlant
    """

    def __init__(
        self,
        compensator: ArrayLike,
        angle_gains: ArrayLike,
        position_gains: ArrayLike,
        L: ArrayLike,
        plant: NominalPlant = NOMINAL_PLANT,
    ):
        self._x_law = PidAxis(compensator, angle_gains, position_gains)
        self._y_law = PidAxis(compensator, angle_gains, position_gains)
        super().__init__(L, plant)

    def _parts(self) -> tuple:
        return (*super()._parts(), self._x_law, self._y_law)  # integrals, compensators

    def step(
        self, psi: float, vartheta: float, x: float, y: float, r_x: float, r_y: float, h: float
    ) -> tuple[float, float]:
        """Voltages (V_x, V_y) [V] over the next ``h`` [s].

        The angle loops act on the measured angles; with :meth:`compensate_delay`, on
        the measured angles brought to the present (``present_measurement``).
        """
        ex, ey = self._x_axis, self._y_axis
        angle_x = ex.present_measurement(psi) if self.delay_compensated else psi
        angle_y = ey.present_measurement(vartheta) if self.delay_compensated else vartheta
        V_x = self._x_law.step(angle_x, ex.angle_rate, x, ex.velocity, r_x, h)
        V_y = self._y_law.step(angle_y, ey.angle_rate, y, ey.velocity, r_y, h)
        ex.update(V_x, psi, x, h)
        ey.update(V_y, vartheta, y, h)
        return V_x, V_y
