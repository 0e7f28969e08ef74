"""DoubleStateFeedback.fmu: LQR state feedback with a 12-state estimator, double pendulum."""

from __future__ import annotations

from pendulum3d.controllers.double_state_feedback import DoubleStateFeedbackLaw
from pendulum3d.fmus.controller import DoubleControllerSlave
from pendulum3d.fmus.glue import matrix_parameter

#: The gains of the double pendulum's state feedback.
DOUBLE_GAINS = (
    *matrix_parameter("K", (2, 12), "", "LQR gain, U = -K xhat, double pendulum states"),
    *matrix_parameter("L", (12, 6), "", "estimator gain, measurements psi..vartheta_2, x, y"),
)


class DoubleStateFeedback(DoubleControllerSlave):
    """Regulation of the double pendulum by U = -K xhat; the build bakes K and L."""

    description = (
        "State feedback and full-order estimator for the double 3D inverted pendulum (6.2): "
        "U = -K xhat, LQR gain K and Kalman estimator gain L on the 12-state linearisation, "
        "optional prediction over the camera delay"
    )
    parameters = DOUBLE_GAINS

    def make_law(self) -> DoubleStateFeedbackLaw:
        return DoubleStateFeedbackLaw(self.K, self.L)
