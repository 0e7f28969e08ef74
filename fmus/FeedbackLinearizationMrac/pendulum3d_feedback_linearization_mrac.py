"""FeedbackLinearizationMrac.fmu: feedback linearization + MRAC output tracking, thesis 4.2.2.4."""

from __future__ import annotations

from pendulum3d.controllers.feedback_linearization import (
    ADAPTATION_SCALE,
    OMEGA_N_LINEARIZED,
    OMEGA_N_REFERENCE,
    FeedbackLinearizationMracLaw,
)
from pendulum3d.fmus.controller import ESTIMATOR_GAIN, ControllerSlave
from pendulum3d.fmus.glue import Variable, matrix_parameter


class FeedbackLinearizationMrac(ControllerSlave):
    """Linearizing law (4.60)/(4.63) with v from the MRAC output tracker (4.100)-(4.104)."""

    description = (
        "Feedback linearization plus MRAC for output tracking (thesis 4.2.2.4): "
        "linearizing law (4.60)/(4.63), v = K_x x_m + K_r r + K_e e with "
        "K = e z T-bar + int e z T (4.101)-(4.104); state from the estimator (4.48)"
    )
    parameters = (
        Variable(
            "omega_n",
            "parameter",
            OMEGA_N_LINEARIZED,
            "rad/s",
            "omega_n of the linearised ITAE model (4.58)",
            minimum=0.1,
            maximum=100.0,
        ),
        Variable(
            "omega_m",
            "parameter",
            OMEGA_N_REFERENCE,
            "rad/s",
            "omega_n of the reference model (4.100)",
            minimum=0.1,
            maximum=200.0,
        ),
        *matrix_parameter("T_bar", (1, 4), "", "diagonal of T-bar (4.102), 4.2.2.5"),
        *matrix_parameter("T", (1, 4), "", "diagonal of T (4.102), 4.2.2.5"),
        Variable(
            "adaptation_scale",
            "parameter",
            ADAPTATION_SCALE,
            "1",
            "factor on T-bar and T; 1 is the thesis, which loses the pendulum on the "
            "2 rad/s circle",
            minimum=0.0,
            maximum=10.0,
        ),
        *ESTIMATOR_GAIN,
    )

    def make_law(self):
        scale = self.adaptation_scale
        return FeedbackLinearizationMracLaw(
            self.L,
            self.omega_n,
            self.omega_m,
            [scale * value for value in self.T_bar[0]],
            [scale * value for value in self.T[0]],
        )
