"""The interface every controller FMU shares (docs/architecture.md)."""

from __future__ import annotations

from typing import ClassVar

from pendulum3d.fmus.glue import ModelSlave, Variable, matrix_parameter

#: Inputs of every controller FMU, in this order.
CONTROLLER_INPUTS: tuple[Variable, ...] = (
    Variable("psi", "input", 0.0, "rad", "measured pendulum angle psi (camera)"),
    Variable("vartheta", "input", 0.0, "rad", "measured pendulum angle vartheta (camera)"),
    Variable("x", "input", 0.0, "m", "cart position x (stepper-motor count)"),
    Variable("y", "input", 0.0, "m", "cart position y (stepper-motor count)"),
    Variable("r_x", "input", 0.0, "m", "reference cart position x"),
    Variable("r_y", "input", 0.0, "m", "reference cart position y"),
)

#: Outputs of every controller FMU.
CONTROLLER_OUTPUTS: tuple[Variable, ...] = (
    Variable("V_x", "output", 0.0, "V", "motor voltage x axis"),
    Variable("V_y", "output", 0.0, "V", "motor voltage y axis"),
)

#: The estimator gain (4.48) every controller's estimators use (the thesis prints it
#: transposed); designed by ``controllers.estimator.design_estimator``.
ESTIMATOR_GAIN: tuple[Variable, ...] = matrix_parameter(
    "L", (8, 4), "", "estimator gain (4.48), printed transposed in the thesis"
)

#: The delay compensation of thesis 6.2, the same on every controller FMU (declared after
#: each controller's own parameters, so that their value references stay as they were).
PREDICTION_PARAMETERS: tuple[Variable, ...] = (
    Variable(
        "predict",
        "parameter",
        False,
        description="predict the estimated state over the camera delay (thesis 6.2): "
        "estimator (4.48) at the capture instant, model (4.42) and past inputs to the present",
    ),
    Variable(
        "camera_delay",
        "parameter",
        0.008,
        "s",
        "the camera's delay from capture to measurement (6.2); a whole multiple of the step",
        minimum=0.0,
        maximum=1.0,
    ),
    Variable(
        "camera_period",
        "parameter",
        0.008,
        "s",
        "the camera's sampling period (6.2); a whole multiple of the step",
        minimum=1e-4,
        maximum=1.0,
    ),
)


class ControllerSlave(ModelSlave):
    """Thin shell: builds the pure control law at initialisation and calls it every step.

    Subclasses list their parameters in ``parameters`` and implement :meth:`make_law`,
    returning an object with ``reset()`` and
    ``step(psi, vartheta, x, y, r_x, r_y, h) -> (V_x, V_y)``.
    """

    parameters: ClassVar[tuple[Variable, ...]] = ()

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls.variables = (
            CONTROLLER_INPUTS + CONTROLLER_OUTPUTS + cls.parameters + PREDICTION_PARAMETERS
        )

    def make_law(self):
        raise NotImplementedError

    def exit_initialization_mode(self):
        self.law = self.make_law()
        if self.predict:
            self.law.compensate_delay(self.camera_delay, self.camera_period)
        self._step = self.law.step

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.V_x, self.V_y = self._step(
            self.psi, self.vartheta, self.x, self.y, self.r_x, self.r_y, step_size
        )
        return True


#: The upper link's measured angles, inputs of the double pendulum's controllers besides
#: :data:`CONTROLLER_INPUTS` (declared first among their parameters).
UPPER_LINK_INPUTS: tuple[Variable, ...] = (
    Variable("psi_2", "input", 0.0, "rad", "measured upper link angle psi_2 (camera)"),
    Variable("vartheta_2", "input", 0.0, "rad", "measured upper link angle vartheta_2"),
)


class DoubleControllerSlave(ControllerSlave):
    """Thin shell of a double pendulum's controller: the law's ``step`` takes the upper
    link's angles after ``vartheta``:
    ``step(psi, vartheta, psi_2, vartheta_2, x, y, r_x, r_y, h) -> (V_x, V_y)``.
    """

    def __init_subclass__(cls, **kwargs):
        cls.parameters = UPPER_LINK_INPUTS + tuple(cls.parameters)
        super().__init_subclass__(**kwargs)

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.V_x, self.V_y = self._step(
            self.psi, self.vartheta, self.psi_2, self.vartheta_2, self.x, self.y,
            self.r_x, self.r_y, step_size,
        )  # fmt: skip
        return True
