"""StateFeedbackTracking.fmu: U = K_r R - K xhat (4.77) with K_r of (4.78) and estimator (4.48)."""

from __future__ import annotations

from pendulum3d.controllers.state_feedback import StateFeedbackLaw
from pendulum3d.fmus.controller import ESTIMATOR_GAIN, ControllerSlave
from pendulum3d.fmus.glue import matrix_parameter


class StateFeedbackTracking(ControllerSlave):
    """Tracking by U = K_r R - K xhat; the build bakes ``design_state_feedback_tracking()``."""

    description = (
        "State feedback tracker, thesis 4.2.2.1: U = K_r R - K xhat (4.77), K of (4.47), "
        "reference gain K_r (4.78), estimator gain L (4.48)"
    )
    parameters = (
        matrix_parameter("K", (2, 8), "", "LQR gain (4.47), state order of (4.42)")
        + ESTIMATOR_GAIN
        + matrix_parameter("K_r", (2, 2), "", "reference gain (4.78) on (r_x, r_y)")
    )

    def make_law(self) -> StateFeedbackLaw:
        return StateFeedbackLaw(self.K, self.L, self.K_r)
