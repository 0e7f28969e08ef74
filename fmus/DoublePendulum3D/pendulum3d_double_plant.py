"""DoublePendulum3D.fmu: the double 3D inverted pendulum on the xy-table (thesis 6.2)."""

from __future__ import annotations

import math
from dataclasses import fields

from pendulum3d.fmus.glue import ModelSlave, ParametersFrom, Variable
from pendulum3d.plant.double_model import (
    STATE_NAMES,
    DoublePendulumModel,
    DoublePendulumParameters,
)
from pendulum3d.plant.model import MAX_INCLINATION

_DEFAULT = DoublePendulumParameters()
_parameter = ParametersFrom(_DEFAULT)

#: (unit, description, initial minimum, initial maximum) of each state, STATE_NAMES order.
_STATES = (
    ("rad", "lower link angle psi (psi_1) about the y axis (3.19)", -math.pi, math.pi),
    ("rad/s", "lower link angular rate d psi/dt", None, None),
    ("m", "cart position x along X_1 (3.18)", None, None),
    ("m/s", "cart velocity dx/dt (3.37)", None, None),
    # cos(vartheta - gamma) = 0 is the singularity of the psi, vartheta coordinates.
    ("rad", "lower link angle vartheta (vartheta_1) (3.19)", -0.5 * math.pi, 0.5 * math.pi),
    ("rad/s", "lower link angular rate d vartheta/dt", None, None),
    ("m", "cart position y along Y_1 (3.18)", None, None),
    ("m/s", "cart velocity dy/dt (3.38)", None, None),
    ("rad", "upper link angle psi_2 about the y axis (3.19)", -math.pi, math.pi),
    ("rad/s", "upper link angular rate d psi_2/dt", None, None),
    ("rad", "upper link angle vartheta_2 (3.19)", -0.5 * math.pi, 0.5 * math.pi),
    ("rad/s", "upper link angular rate d vartheta_2/dt", None, None),
)
_BALLS = tuple(
    Variable(f"{ball}_{axis}", "output", 0.0, "m", f"{which} ball position {axis} in frame 0")
    for ball, which in (("ball", "lower"), ("ball_2", "upper"))
    for axis in "XYZ"
)


class DoublePendulum3D(ModelSlave):
    """Integrates the double pendulum over each communication step with the voltages held."""

    description = (
        "Nonlinear double 3D inverted pendulum (6.2): two point masses on massless rods in "
        "series on the cart of an inclined xy-table seen by an inclined camera, Lagrange's "
        "equations with (3.20) per link, the motor/cart models (3.37)/(3.38) and optional "
        "viscous friction"
    )
    variables = (
        Variable("V_x", "input", 0.0, "V", "motor voltage, x axis (3.37)"),
        Variable("V_y", "input", 0.0, "V", "motor voltage, y axis (3.38)"),
        *(
            Variable(name, "output", 0.0, unit, description)
            for name, (unit, description, _, _) in zip(STATE_NAMES, _STATES, strict=True)
        ),
        *_BALLS,
        _parameter("M_1", "kg", "lower ball mass (4.2.1.5)", minimum=1e-6),
        _parameter("l_1", "m", "lower rod length (4.2.1.5)", minimum=1e-3, maximum=10.0),
        _parameter("M_2", "kg", "upper ball mass", minimum=1e-6),
        _parameter("l_2", "m", "upper rod length", minimum=1e-3, maximum=10.0),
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
        _parameter("b_x", "1/s", "viscous ball-screw friction / cart mass, x (6.2)", minimum=0.0),
        _parameter("b_y", "1/s", "viscous ball-screw friction / cart mass, y (6.2)", minimum=0.0),
        _parameter("b_psi", "N.m.s/rad", "viscous pivot friction, psi (6.2)", minimum=0.0),
        _parameter(
            "b_vartheta", "N.m.s/rad", "viscous pivot friction, vartheta (6.2)", minimum=0.0
        ),
        _parameter("b_psi_2", "N.m.s/rad", "viscous joint friction, psi_2 - psi", minimum=0.0),
        _parameter(
            "b_vartheta_2",
            "N.m.s/rad",
            "viscous joint friction, vartheta_2 - vartheta",
            minimum=0.0,
        ),  # fmt: skip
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
            )  # fmt: skip
            for name, (unit, description, low, high) in zip(STATE_NAMES, _STATES, strict=True)
        ),
    )

    def exit_initialization_mode(self):
        parameters = DoublePendulumParameters(
            **{f.name: getattr(self, f.name) for f in fields(DoublePendulumParameters)}
        )
        self.model = DoublePendulumModel(
            parameters, [getattr(self, f"{name}_0") for name in STATE_NAMES]
        )
        self._step = self.model.step  # bound once: do_step runs every 1 ms
        self._publish()

    def _publish(self) -> None:
        (
            self.psi, self.psi_dot, self.x, self.x_dot, self.vartheta, self.vartheta_dot,
            self.y, self.y_dot, self.psi_2, self.psi_2_dot, self.vartheta_2,
            self.vartheta_2_dot,
        ) = self.model.state  # fmt: skip
        (
            self.ball_X, self.ball_Y, self.ball_Z, self.ball_2_X, self.ball_2_Y, self.ball_2_Z,
        ) = self.model.ball_positions()  # fmt: skip

    def do_step(self, current_time: float, step_size: float) -> bool:
        self._step(self.V_x, self.V_y, step_size)
        self._publish()
        return True
