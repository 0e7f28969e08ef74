"""StateFeedback.fmu: LQR state feedback (4.45)/(4.47) with the full-order estimator (4.48)."""

from __future__ import annotations

from pendulum3d.controllers.state_feedback import StateFeedbackLaw
from pendulum3d.fmus.controller import ESTIMATOR_GAIN, ControllerSlave
from pendulum3d.fmus.glue import matrix_parameter


class StateFeedback(ControllerSlave):
    """Regulation by U = -K xhat; the build bakes ``design_state_feedback()`` into K and L."""

    description = (
        "State feedback and full-order estimator for the regulation problem, thesis 4.2.1.2: "
        "U = -K xhat (4.45), LQR gain K (4.47), estimator gain L (4.48)"
    )
    parameters = (
        matrix_parameter("K", (2, 8), "", "LQR gain (4.47), U = -K xhat, state order of (4.42)")
        + ESTIMATOR_GAIN
    )

    def make_law(self) -> StateFeedbackLaw:
        return StateFeedbackLaw(self.K, self.L)
