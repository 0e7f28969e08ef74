"""The linearised pendulum, motor and cart model (4.38)-(4.42) used by every design."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: State order of (4.42): psi, psi_dot, x, x_dot, vartheta, vartheta_dot, y, y_dot.


@dataclass(frozen=True)
class NominalPlant:
    """Nominal parameters the thesis designs with (4.2.1.5 and 3.3).

    Attributes
    ----------
    l : float
        Pendulum length [m] (4.2.1.5).
    g : float
        Gravity [m/s^2].
    tau_x, tau_y : float
        Motor and cart time constants [s] (3.37)/(3.38), identified by [Bro06].
    K_x, K_y : float
        Motor and cart DC gains [m/(V s)] (3.37)/(3.38).
    """

    l: float = 0.5
    g: float = 9.81
    tau_x: float = 0.0714
    K_x: float = 0.0241
    tau_y: float = 0.04
    K_y: float = 0.0239


def axis_matrices(tau: float, K: float, l: float = 0.5, g: float = 9.81):
    """Linear model of one axis, state (angle, angle rate, cart position, cart velocity).

    Rows of (4.42) for the x axis ((3.37) and (4.40)); the y axis is the same with
    tau_y, K_y ((3.38) and (4.41)).

    Returns
    -------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 1)
        Input is the motor voltage [V].
    """
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [g / l, 0.0, 0.0, 1.0 / (l * tau)],  # (4.40)
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, -1.0 / tau],  # (3.37)
        ]
    )
    B = np.array([[0.0], [-K / (l * tau)], [0.0], [K / tau]])
    return A, B


def plant_matrices(plant: NominalPlant = NominalPlant()):
    """State-space matrices A, B, C of (4.42).

    Returns
    -------
    A : ndarray, shape (8, 8)
    B : ndarray, shape (8, 2)
        Inputs (V_x, V_y) [V].
    C : ndarray, shape (4, 8)
        Outputs (psi, x, vartheta, y): the measured angles and cart positions.
    """
    A_x, B_x = axis_matrices(plant.tau_x, plant.K_x, plant.l, plant.g)
    A_y, B_y = axis_matrices(plant.tau_y, plant.K_y, plant.l, plant.g)
    A = np.zeros((8, 8))
    B = np.zeros((8, 2))
    A[:4, :4], A[4:, 4:] = A_x, A_y
    B[:4, 0:1], B[4:, 1:2] = B_x, B_y
    C = np.zeros((4, 8))
    for row, column in enumerate((0, 2, 4, 6)):
        C[row, column] = 1.0
    return A, B, C
