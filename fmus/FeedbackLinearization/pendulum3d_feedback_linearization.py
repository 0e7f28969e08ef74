"""FeedbackLinearization.fmu: approximate feedback linearization + LQR, thesis 4.2.1.3."""

from __future__ import annotations

from pendulum3d.controllers.feedback_linearization import (
    OMEGA_N_LINEARIZED,
    FeedbackLinearizationLaw,
)
from pendulum3d.fmus.controller import ESTIMATOR_GAIN, ControllerSlave
from pendulum3d.fmus.glue import Variable, matrix_parameter


class FeedbackLinearization(ControllerSlave):
    """V = -(F(X) + K_v) T(X)^-1 X per axis, (4.57)-(4.64), on the estimated state."""

    description = (
        "Approximate feedback linearization (thesis 4.1.1, 4.2.1.3): state transformation "
        "(4.57)/(4.62), linearizing law (4.60)/(4.63) to the ITAE model (4.59), v by LQR "
        "(Q = diag{10,1,10,1}, R = 1); state from the estimator (4.48)"
    )
    parameters = (
        *matrix_parameter("K_v_x", (1, 4), "", "LQR gain of v_x on (4.59), printed (4.61)"),
        *matrix_parameter("K_v_y", (1, 4), "", "LQR gain of v_y on (4.59), printed (4.64)"),
        Variable(
            "omega_n",
            "parameter",
            OMEGA_N_LINEARIZED,
            "rad/s",
            "omega_n of the ITAE model (4.58)",
            minimum=0.1,
            maximum=100.0,
        ),
        *ESTIMATOR_GAIN,
    )

    def make_law(self):
        return FeedbackLinearizationLaw(self.K_v_x, self.K_v_y, self.L, self.omega_n)
