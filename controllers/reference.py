"""Reference inputs of the cart: regulation (zero) and the ramp-then-circle of Table 4.1."""

from __future__ import annotations

import math
from dataclasses import dataclass

KINDS = ("regulation", "ramp_circle")


@dataclass(frozen=True)
class ReferenceParameters:
    """Parameters of the reference path (Table 4.1, 4.2.2.5).

    Attributes
    ----------
    kind : {"regulation", "ramp_circle"}
        ``regulation``: r = 0 (4.2.1); ``ramp_circle``: Table 4.1.
    radius : float
        Circle radius R [m] (4.2.2.5: 0.05 m).
    omega : float
        Angular velocity at the start of the circle [rad/s] (2 rad/s constant case;
        0.5 rad/s in the varying case).
    omega_rate : float
        d(omega)/dt [rad/s^2]: 0 for the constant case, 0.01 for
        omega(t) = 0.01 (t - 30) + 0.5 (4.2.2.5; the conclusion's 0.1 t is a misprint,
        docs/thesis-reproduction.md).
    ramp_start, circle_start : float
        Start of the ramp (10 s) and of the circle (30 s), Table 4.1 [s].
    ramp_rate : float
        Slope of the ramp along x, 0.01 m/s, capped at R (Table 4.1).
    """

    kind: str = "ramp_circle"
    radius: float = 0.05
    omega: float = 2.0
    omega_rate: float = 0.0
    ramp_start: float = 10.0
    ramp_rate: float = 0.01
    circle_start: float = 30.0


def circle_phase(t: float, p: ReferenceParameters) -> float:
    """Phase phi(t) of the circle, the integral of omega from ``circle_start`` [rad]."""
    tau = t - p.circle_start
    return p.omega * tau + 0.5 * p.omega_rate * tau * tau


def reference(t: float, p: ReferenceParameters) -> tuple[float, float]:
    """Reference cart position (r_x, r_y) [m] at time ``t`` [s].

    Table 4.1: 0 for t <= 10 s; 0.01 (t - 10) capped at R along x for 10 < t <= 30 s;
    then (R cos phi, R sin phi) with phi the integral of omega (4.94)/(4.95).
    """
    if p.kind == "regulation" or t <= p.ramp_start:
        return 0.0, 0.0
    if t <= p.circle_start:
        return min(p.ramp_rate * (t - p.ramp_start), p.radius), 0.0
    phi = circle_phase(t, p)
    return p.radius * math.cos(phi), p.radius * math.sin(phi)
