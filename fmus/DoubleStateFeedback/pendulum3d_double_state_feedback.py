"""DoubleStateFeedback.fmu: LQR state feedback with a 12-state estimator, double pendulum."""

from __future__ import annotations

from pendulum3d.controllers.double_state_feedback import DoubleStateFeedbackLaw
from pendulum3d.fmus.controller import ControllerSlave
from pendulum3d.fmus.glue import Variable, matrix_parameter


class DoubleStateFeedback(ControllerSlave):
    """Regulation of the double pendulum by U = -K xhat; the build bakes K and L."""

    description = (
        "State feedback and full-order estimator for the double 3D inverted pendulum (6.2): "
        "U = -K xhat, LQR gain K and Kalman estimator gain L on the 12-state linearisation, "
        "optional prediction over the camera delay"
    )
    parameters = (
        # The upper link's measured angles: inputs beside the controllers' shared ones.
        Variable("psi_2", "input", 0.0, "rad", "measured upper link angle psi_2 (camera)"),
        Variable("vartheta_2", "input", 0.0, "rad", "measured upper link angle vartheta_2"),
        *matrix_parameter("K", (2, 12), "", "LQR gain, U = -K xhat, double pendulum states"),
        *matrix_parameter("L", (12, 6), "", "estimator gain, measurements psi..vartheta_2, x, y"),
    )

    def make_law(self) -> DoubleStateFeedbackLaw:
        return DoubleStateFeedbackLaw(self.K, self.L)

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.V_x, self.V_y = self._step(
            self.psi, self.vartheta, self.psi_2, self.vartheta_2, self.x, self.y,
            self.r_x, self.r_y, step_size,
        )  # fmt: skip
        return True
