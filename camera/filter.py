"""A first-order low-pass filter on the camera's measured angles (placed between camera and
controller by ``scenarios/filtered_camera.yaml``).

``T y' + y = u`` with the measurement ``u`` held over each step, discretised exactly
(zero-order hold): ``y(t + h) = y(t) + (1 - exp(-h / T)) (u(t) - y(t))``.  It smooths the
pixel noise of the 8 ms frames at the price of a phase lag of about ``T`` at low
frequencies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LowPassParameters:
    """Time constant ``T`` [s] of the filter (> 0)."""

    T: float = 0.004


class AngleLowPass:
    """The low-pass on (psi, vartheta); plain floats in the hot path.

    Parameters
    ----------
    parameters : LowPassParameters
    psi, vartheta : float
        Initial filtered angles [rad].
    """

    def __init__(self, parameters: LowPassParameters, psi: float = 0.0, vartheta: float = 0.0):
        if not parameters.T > 0.0:
            raise ValueError(f"time constant T must be > 0 s, got {parameters.T}")
        self.T = parameters.T
        self.psi, self.vartheta = psi, vartheta
        self._h = 0.0
        self._a = 0.0

    def step(self, psi: float, vartheta: float, h: float) -> tuple[float, float]:
        """Filtered angles (psi, vartheta) [rad] after ``h`` [s] with the measured
        ``psi``, ``vartheta`` [rad] held."""
        if h != self._h:  # the factor once per step size, not per step
            self._a, self._h = 1.0 - math.exp(-h / self.T), h
        a = self._a
        self.psi += a * (psi - self.psi)
        self.vartheta += a * (vartheta - self.vartheta)
        return self.psi, self.vartheta
