"""MracTracking.fmu: MRAC with full state feedback for the tracking problem, thesis 4.2.2.2."""

from __future__ import annotations

from pendulum3d.controllers.feedback_linearization import OMEGA_N_REFERENCE
from pendulum3d.controllers.mrac import MracTrackingLaw
from pendulum3d.fmus.controller import ESTIMATOR_GAIN, ControllerSlave
from pendulum3d.fmus.glue import Variable, matrix_parameter


def _initial(name: str, text: str) -> Variable:
    return Variable(name, "parameter", 0.0, "", f"initial {text} (4.81)/(4.89)")


class MracTracking(ControllerSlave):
    """V = K_r r + K_x (x, x') + K_psi (psi, psi') per axis, gains adapted by (4.85)-(4.93)."""

    description = (
        "MRAC using full state feedback for tracking (thesis 4.2.2.2): ITAE ramp reference "
        "models (4.82), control laws (4.81)/(4.89), adaptive laws (4.85)-(4.93); initial "
        "gains from the state-feedback tracker (4.47)/(4.78); state from the estimator (4.48)"
    )
    parameters = (
        *matrix_parameter("K_x", (1, 2), "", "initial cart gain of the x axis (4.81)"),
        *matrix_parameter("K_psi", (1, 2), "", "initial pendulum gain of the x axis (4.81)"),
        _initial("K_r_x", "reference gain of the x axis"),
        *matrix_parameter("K_y", (1, 2), "", "initial cart gain of the y axis (4.89)"),
        *matrix_parameter("K_vartheta", (1, 2), "", "initial pendulum gain of the y axis (4.89)"),
        _initial("K_r_y", "reference gain of the y axis"),
        *matrix_parameter("P", (2, 2), "", "Lyapunov matrix (4.26)/(4.84), Q = I"),
        *matrix_parameter(
            "gamma_cart", (1, 3), "", "[gamma, gamma_1, gamma_2] of the cart laws (4.85)/(4.86)"
        ),
        *matrix_parameter(
            "gamma_angle", (1, 3), "", "[gamma, gamma_1, gamma_2] of the pendulum laws (4.87)"
        ),
        Variable(
            "omega_n",
            "parameter",
            OMEGA_N_REFERENCE,
            "rad/s",
            "omega_n of the reference models (4.82)",
            minimum=0.1,
            maximum=200.0,
        ),
        *ESTIMATOR_GAIN,
    )

    def make_law(self):
        return MracTrackingLaw(
            self.K_x,
            self.K_psi,
            self.K_r_x,
            self.K_y,
            self.K_vartheta,
            self.K_r_y,
            self.P,
            self.gamma_cart,
            self.gamma_angle,
            self.L,
            self.omega_n,
        )
