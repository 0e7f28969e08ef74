"""AngleFilter.fmu: a first-order low-pass on the camera's measured angles."""

from __future__ import annotations

from pendulum3d.camera.filter import AngleLowPass, LowPassParameters
from pendulum3d.fmus.glue import ModelSlave, ParametersFrom, Variable

_parameter = ParametersFrom(LowPassParameters())


class AngleFilter(ModelSlave):
    """Outputs the filtered psi, vartheta at the end of each step (no direct feedthrough)."""

    description = (
        "First-order low-pass T y' + y = u on the measured angles psi and vartheta, exact "
        "for inputs held over the step; between the camera and a controller"
    )
    variables = (
        Variable("psi_measured", "input", 0.0, "rad", "measured angle psi (camera)"),
        Variable("vartheta_measured", "input", 0.0, "rad", "measured angle vartheta (camera)"),
        Variable("psi", "output", 0.0, "rad", "filtered angle psi"),
        Variable("vartheta", "output", 0.0, "rad", "filtered angle vartheta"),
        _parameter("T", "s", "time constant of the low-pass", minimum=1e-6, maximum=10.0),
        Variable("psi_0", "parameter", 0.0, "rad", "filtered psi at the start"),
        Variable("vartheta_0", "parameter", 0.0, "rad", "filtered vartheta at the start"),
    )

    def exit_initialization_mode(self):
        self.filter = AngleLowPass(LowPassParameters(self.T), self.psi_0, self.vartheta_0)
        self.psi, self.vartheta = self.filter.psi, self.filter.vartheta
        self._step = self.filter.step

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.psi, self.vartheta = self._step(self.psi_measured, self.vartheta_measured, step_size)
        return True
