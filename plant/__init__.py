"""The nonlinear 3D inverted pendulum with motor/cart models (thesis 3.2.2 and 3.3)."""

from pendulum3d.plant.model import (
    STATE_NAMES,
    PendulumModel,
    PendulumParameters,
    ball_position,
    derivatives,
    energy,
    linearize,
)

__all__ = [
    "STATE_NAMES",
    "PendulumModel",
    "PendulumParameters",
    "ball_position",
    "derivatives",
    "energy",
    "linearize",
]
