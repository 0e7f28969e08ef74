"""Pendulum3D.fmu: the nonlinear 3D inverted pendulum with motor/cart models."""

from __future__ import annotations

import math
from dataclasses import fields

from pendulum3d.fmus.glue import ModelSlave, ParametersFrom, Variable
from pendulum3d.plant.model import MAX_INCLINATION, STATE_NAMES, PendulumModel, PendulumParameters

_DEFAULT = PendulumParameters()

#: (unit, description, initial minimum, initial maximum) of each state, STATE_NAMES order.
_STATES = (
    # psi_0 may be the hanging position (pi), for free-swing studies.
    ("rad", "pendulum angle psi about the y axis (3.19)", -math.pi, math.pi),
    ("rad/s", "pendulum angular rate d psi/dt", None, None),
    ("m", "cart position x along X_1 (3.18)", None, None),
    ("m/s", "cart velocity dx/dt (3.37)", None, None),
    # cos(vartheta - gamma) = 0 is the singularity of the psi, vartheta coordinates.
    ("rad", "pendulum angle vartheta (3.19)", -0.5 * math.pi, 0.5 * math.pi),
    ("rad/s", "pendulum angular rate d vartheta/dt", None, None),
    ("m", "cart position y along Y_1 (3.18)", None, None),
    ("m/s", "cart velocity dy/dt (3.38)", None, None),
)


_parameter = ParametersFrom(_DEFAULT)


class Pendulum3D(ModelSlave):
    """Integrates the plant over each communication step with the voltages held."""

    description = (
        "Nonlinear 3D inverted pendulum on an inclined xy-table seen by an inclined camera, "
        "thesis (3.20), (3.34)/(3.35), with the first-order motor/cart models (3.37)/(3.38) "
        "and optional viscous ball-screw and pivot friction (6.2)"
    )
    variables = (
        Variable("V_x", "input", 0.0, "V", "motor voltage, x axis (3.37)"),
        Variable("V_y", "input", 0.0, "V", "motor voltage, y axis (3.38)"),
        *(
            Variable(name, "output", 0.0, unit, description)
            for name, (unit, description, _, _) in zip(STATE_NAMES, _STATES, strict=True)
        ),
        Variable("ball_X", "output", 0.0, "m", "ball position X_B in frame 0 (3.20)"),
        Variable("ball_Y", "output", 0.0, "m", "ball position Y_B in frame 0 (3.20)"),
        Variable("ball_Z", "output", _DEFAULT.l, "m", "ball position Z_B in frame 0 (3.20)"),
        _parameter("M_B", "kg", "ball mass (4.2.1.5)", minimum=1e-6),
        _parameter("l", "m", "pendulum length (4.2.1.5)", minimum=1e-3, maximum=10.0),
        _parameter("g", "m/s2", "gravity", minimum=0.0, maximum=100.0),
        _parameter("alpha", "rad", "table inclination about Y_0 (3.17)", bound=MAX_INCLINATION),
        _parameter("beta", "rad", "table inclination about X_1 (3.17)", bound=MAX_INCLINATION),
        _parameter("theta", "rad", "camera inclination, psi offset (3.19)", bound=MAX_INCLINATION),
        _parameter(
            "gamma", "rad", "camera inclination, vartheta offset (3.19)", bound=MAX_INCLINATION
        ),
        _parameter("tau_x", "s", "motor/cart time constant, x (3.37)", minimum=1e-4),
        _parameter("K_x", "m/(V.s)", "motor/cart DC gain, x (3.37)"),
        _parameter("tau_y", "s", "motor/cart time constant, y (3.38)", minimum=1e-4),
        _parameter("K_y", "m/(V.s)", "motor/cart DC gain, y (3.38)"),
        _parameter("V_limit", "V", "voltage saturation |V| (0 = none)", minimum=0.0),
        _parameter("max_substep", "s", "largest RK4 substep", minimum=1e-6, maximum=0.01),
        *(
            Variable(
                f"{name}_0",
                "parameter",
                0.0,
                unit,
                f"initial {description}",
                minimum=low,
                maximum=high,
            )
            for name, (unit, description, low, high) in zip(STATE_NAMES, _STATES, strict=True)
        ),
        # Declared last so that the variables above keep their value references.
        _parameter("b_x", "1/s", "viscous ball-screw friction / cart mass, x (6.2)", minimum=0.0),
        _parameter("b_y", "1/s", "viscous ball-screw friction / cart mass, y (6.2)", minimum=0.0),
        _parameter("b_psi", "N.m.s/rad", "viscous pivot friction, psi (6.2)", minimum=0.0),
        _parameter(
            "b_vartheta", "N.m.s/rad", "viscous pivot friction, vartheta (6.2)", minimum=0.0
        ),
    )

    def exit_initialization_mode(self):
        parameters = PendulumParameters(
            **{field.name: getattr(self, field.name) for field in fields(PendulumParameters)}
        )
        initial = [getattr(self, f"{name}_0") for name in STATE_NAMES]
        self.model = PendulumModel(parameters, initial)
        self._step = self.model.step  # bound once: do_step runs every 1 ms
        self._publish()

    def _publish(self) -> None:
        (
            self.psi,
            self.psi_dot,
            self.x,
            self.x_dot,
            self.vartheta,
            self.vartheta_dot,
            self.y,
            self.y_dot,
        ) = self.model.state
        self.ball_X, self.ball_Y, self.ball_Z = self.model.ball_position()

    def do_step(self, current_time: float, step_size: float) -> bool:
        self._step(self.V_x, self.V_y, step_size)
        self._publish()
        return True
