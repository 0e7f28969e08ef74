"""Mrac.fmu: MRAC with full state feedback for the regulation problem, thesis 4.2.1.4."""

from __future__ import annotations

from pendulum3d.controllers.feedback_linearization import OMEGA_N_REFERENCE
from pendulum3d.controllers.mrac import MracLaw
from pendulum3d.fmus.controller import ESTIMATOR_GAIN, ControllerSlave
from pendulum3d.fmus.glue import Variable, matrix_parameter


class Mrac(ControllerSlave):
    """U = -K z (4.69)/(4.74), z = T^-1 X (4.71)/(4.75), K adapted by (4.68)/(4.73)."""

    description = (
        "MRAC using full state feedback (thesis 4.1.2.1, 4.2.1.4): canonical form (4.70), "
        "ITAE reference model (4.65), adaptive law (4.68)/(4.73), control law (4.69)/(4.74); "
        "state from the estimator (4.48)"
    )
    parameters = (
        *matrix_parameter("K_psi_x", (1, 4), "", "initial gain of the x axis, printed (4.72)"),
        *matrix_parameter("K_vartheta_y", (1, 4), "", "initial gain of the y axis, printed (4.76)"),
        *matrix_parameter("P", (4, 4), "", "Lyapunov matrix (4.26)/(4.67), Q = I"),
        *matrix_parameter("gamma", (1, 4), "", "adaptation rates [gamma_1..gamma_4] (4.68)"),
        Variable(
            "omega_n",
            "parameter",
            OMEGA_N_REFERENCE,
            "rad/s",
            "omega_n of the reference model (4.65) that P was designed with (r = 0: the "
            "model itself stays at rest)",
            minimum=0.1,
            maximum=200.0,
        ),
        *ESTIMATOR_GAIN,
    )

    def make_law(self):
        return MracLaw(self.K_psi_x, self.K_vartheta_y, self.P, self.gamma, self.L)
