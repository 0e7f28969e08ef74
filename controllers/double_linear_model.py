"""The linearised double pendulum, motor and cart model the double pendulum's designs use."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pendulum3d.controllers.linear_model import NominalPlant


@dataclass(frozen=True)
class DoubleNominalPlant(NominalPlant):
    """Nominal double pendulum: the single pendulum's ``l`` (= ``l_1``), motors and cart
    of (3.37)/(3.38), plus the upper link.

    Attributes
    ----------
    l_2 : float
        Upper rod length [m] (plant/double_model.py's default and its derivation).
    mu : float
        Mass ratio ``M_2 / (M_1 + M_2)`` [1] (``M_1 = 0.1``, ``M_2 = 0.05`` kg).
    """

    l_2: float = 0.5
    mu: float = 0.05 / 0.15


def double_plant_matrices(plant: DoubleNominalPlant = DoubleNominalPlant()):
    """Linearisation about the upright equilibrium, level table and camera, no friction.

    Per axis (``psi`` with ``x``, ``vartheta`` with ``y``) Lagrange's equations of
    plant/double_model.py linearise to
    ``a_1 + mu r a_2 = g/l_1 phi_1 - c/l_1`` and ``a_1 + r a_2 = g/l_1 phi_2 - c/l_1``
    with ``r = l_2/l_1``, ``a_i`` the angular accelerations, ``phi_i`` the angles and
    ``c`` the cart acceleration of (3.37)/(3.38).

    Returns
    -------
    A : ndarray, shape (12, 12)
    B : ndarray, shape (12, 2)
        State order of plant.double_model.STATE_NAMES, inputs ``(V_x, V_y)`` [V].
    """
    mu, r, w = plant.mu, plant.l_2 / plant.l, plant.g / plant.l
    # [[1, mu r], [1, r]] [a_1, a_2] = w [phi_1, phi_2] - c / l_1 [1, 1]
    inverse = np.array([[r, -mu * r], [-1.0, 1.0]]) / (r - mu * r)
    cart = inverse @ np.array([-1.0, -1.0]) / plant.l
    A = np.zeros((12, 12))
    B = np.zeros((12, 2))
    for (angle_1, angle_2, position), tau, K, column in (
        ((0, 8, 2), plant.tau_x, plant.K_x, 0),
        ((4, 10, 6), plant.tau_y, plant.K_y, 1),
    ):
        A[angle_1, angle_1 + 1] = A[angle_2, angle_2 + 1] = A[position, position + 1] = 1.0
        A[position + 1, position + 1] = -1.0 / tau  # (3.37)/(3.38)
        B[position + 1, column] = K / tau
        for row, target in enumerate((angle_1 + 1, angle_2 + 1)):
            A[target, angle_1] = w * inverse[row, 0]
            A[target, angle_2] = w * inverse[row, 1]
            A[target, position + 1] = -cart[row] / tau
            B[target, column] = cart[row] * K / tau
    return A, B
