"""Pendulum3D.fmu: the nonlinear 3D inverted pendulum with motor/cart models."""

from __future__ import annotations

import math
from dataclasses import fields

from pythonfmu.enums import Fmi2Status

from pendulum3d.fmus.glue import ModelSlave, ParametersFrom, Variable
from pendulum3d.plant.drives import DRIVES, DriveParameters, make_plant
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
_drive = ParametersFrom(DriveParameters())
#: Smallest value of the drive's positive parameters: 0 and below are refused.
_POSITIVE = 1e-12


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
        # The carts' drive (6.2), docs/drives.md: parameters, outputs.
        _drive(
            "drive",
            "",
            "the carts' drive: (3.37)/(3.38), stepping or servo motor (6.2)",
            choices=DRIVES,
        ),  # fmt: skip
        _drive("lead", "m", "ball-screw lead, cart travel per revolution", minimum=_POSITIVE),
        _drive("steps_per_revolution", "1", "stepper: full steps per revolution", minimum=1.0),
        _drive("microsteps", "1", "stepper: microsteps per full step", minimum=1.0),
        _drive(
            "f_step", "Hz", "stepper: natural frequency of one step's response", minimum=_POSITIVE
        ),  # fmt: skip
        _drive(
            "zeta_step",
            "1",
            "stepper: damping ratio of one step's response",
            minimum=_POSITIVE,
            maximum=0.999,
        ),  # fmt: skip
        _drive(
            "pullout_rate",
            "1/s",
            "stepper: pull-out rate, full steps per second",
            minimum=_POSITIVE,
        ),  # fmt: skip
        _drive("R_motor", "Ohm", "servo: armature resistance", minimum=_POSITIVE),
        _drive("L_motor", "H", "servo: armature inductance", minimum=_POSITIVE),
        _drive("k_motor", "N.m/A", "servo: torque (= back-EMF) constant", minimum=_POSITIVE),
        _drive(
            "J_drive",
            "kg.m2",
            "servo: rotor, screw and cart inertia at the shaft",
            minimum=_POSITIVE,
        ),  # fmt: skip
        _drive("B_drive", "N.m.s/rad", "servo: viscous friction at the shaft", minimum=0.0),
        _drive("I_max", "A", "servo: current limit", minimum=_POSITIVE),
        _drive("U_max", "V", "servo: voltage limit", minimum=_POSITIVE),
        _drive(
            "omega_current", "rad/s", "servo: bandwidth of the current loop", minimum=_POSITIVE
        ),  # fmt: skip
        _drive(
            "drive_substep",
            "s",
            "largest RK4 substep of stepper and servo",
            minimum=1e-7,
            maximum=0.001,
        ),  # fmt: skip
        Variable("x_motor", "output", 0.0, "m", "cart x as the motor counts it (drive)"),
        Variable("y_motor", "output", 0.0, "m", "cart y as the motor counts it (drive)"),
        Variable("lost_steps", "output", 0.0, "1", "steps the steppers lost, both axes"),
        Variable("i_x", "output", 0.0, "A", "servo motor current, x (0: other drives)"),
        Variable("i_y", "output", 0.0, "A", "servo motor current, y (0: other drives)"),
    )

    def exit_initialization_mode(self):
        parameters = PendulumParameters(
            **{field.name: getattr(self, field.name) for field in fields(PendulumParameters)}
        )
        drive = DriveParameters(
            **{field.name: getattr(self, field.name) for field in fields(DriveParameters)}
        )
        initial = [getattr(self, f"{name}_0") for name in STATE_NAMES]
        self.model = make_plant(parameters, drive, initial)
        self._step = self.model.step  # bound once: do_step runs every 1 ms
        if not isinstance(self.model, PendulumModel):
            self._publish = self._publish_drive
        self._reported_loss = False
        self._publish()

    def _publish(self) -> None:
        """The states and the ball's position; the identified drive counts the cart itself."""
        self._publish_state()
        self.x_motor, self.y_motor = self.x, self.y

    def _publish_state(self) -> None:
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

    def _publish_drive(self) -> None:
        """The states and the drive's outputs of a stepper or servo plant."""
        self._publish_state()
        model = self.model
        self.x_motor, self.y_motor = model.counted_position()
        self.i_x, self.i_y = model.currents()
        lost = model.lost_steps
        if lost and not self._reported_loss:
            self._reported_loss = True
            self.log(
                f"the stepper lost steps from t = {model.elapsed:.4g} s: commanded faster "
                f"than the pull-out rate {self.pullout_rate:g} full steps/s",
                Fmi2Status.warning,
            )
        self.lost_steps = float(lost)

    def terminate(self) -> None:
        lost = getattr(self.model, "lost_steps", 0) if hasattr(self, "model") else 0
        if lost:
            self.log(
                f"the stepper lost {lost} steps (pull-out rate {self.pullout_rate:g} full "
                f"steps/s): the drive could not follow the command",
                Fmi2Status.warning,
            )
        super().terminate()

    def do_step(self, current_time: float, step_size: float) -> bool:
        self._step(self.V_x, self.V_y, step_size)
        self._publish()
        return True
