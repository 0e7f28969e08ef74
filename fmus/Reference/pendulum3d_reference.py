"""Reference.fmu: the cart's reference path, regulation or the ramp-then-circle of Table 4.1."""

from __future__ import annotations

from pendulum3d.controllers.reference import KINDS, ReferenceParameters, reference
from pendulum3d.fmus.glue import ModelSlave, ParametersFrom, Variable

_parameter = ParametersFrom(ReferenceParameters())


class Reference(ModelSlave):
    """Outputs r_x, r_y at the end of each step (r(t + h) after doStep(t, h))."""

    description = (
        "Reference path of the cart: zero (regulation, thesis 4.2.1) or the ramp then "
        "circle of Table 4.1 with constant or linearly increasing omega (4.2.2.5)"
    )
    variables = (
        Variable("r_x", "output", 0.0, "m", "reference cart position x"),
        Variable("r_y", "output", 0.0, "m", "reference cart position y"),
        _parameter("kind", "", "reference kind", choices=KINDS),
        _parameter("radius", "m", "circle radius R (4.2.2.5)", minimum=0.0, maximum=0.2),
        _parameter("omega", "rad/s", "angular velocity at circle start (4.94)",
                   minimum=-20.0, maximum=20.0),
        _parameter("omega_rate", "rad/s2", "d omega / dt (0.01 in 4.2.2.5's varying case)",
                   minimum=-1.0, maximum=1.0),
        _parameter("ramp_start", "s", "start of the ramp (Table 4.1)", minimum=0.0),
        _parameter("ramp_rate", "m/s", "ramp slope along x (Table 4.1)", minimum=0.0,
                   maximum=1.0),
        _parameter("circle_start", "s", "start of the circle (Table 4.1)", minimum=0.0),
    )  # fmt: skip

    def exit_initialization_mode(self):
        self.parameters = ReferenceParameters(
            self.kind,
            self.radius,
            self.omega,
            self.omega_rate,
            self.ramp_start,
            self.ramp_rate,
            self.circle_start,
        )
        self.r_x, self.r_y = reference(0.0, self.parameters)

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.r_x, self.r_y = reference(current_time + step_size, self.parameters)
        return True
