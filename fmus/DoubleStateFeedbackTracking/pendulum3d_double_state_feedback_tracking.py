"""DoubleStateFeedbackTracking.fmu: U = K_r R - K xhat for the double pendulum."""

from __future__ import annotations

from pendulum3d.controllers.double_state_feedback import DoubleStateFeedbackLaw
from pendulum3d.fmus.controller import DoubleControllerSlave
from pendulum3d.fmus.glue import matrix_parameter


class DoubleStateFeedbackTracking(DoubleControllerSlave):
    """Tracking by U = K_r R - K xhat; the build bakes K, L and K_r."""

    description = (
        "State feedback tracker for the double 3D inverted pendulum (6.2): U = K_r R - K xhat "
        "as (4.77), K and the estimator L of DoubleStateFeedback, reference gain K_r as (4.78)"
    )
    parameters = (
        *matrix_parameter("K", (2, 12), "", "LQR gain, U = K_r R - K xhat"),
        *matrix_parameter("L", (12, 6), "", "estimator gain, measurements psi..vartheta_2, x, y"),
        *matrix_parameter("K_r", (2, 2), "", "reference gain as (4.78) on (r_x, r_y)"),
    )

    def make_law(self) -> DoubleStateFeedbackLaw:
        return DoubleStateFeedbackLaw(self.K, self.L, self.K_r)
