"""Mpc.fmu: linear MPC on the delay-augmented model with voltage limits (thesis 6.2)."""

from __future__ import annotations

from pendulum3d.controllers.mpc import (
    ACCELERATION_MAX,
    DELAY_FRAMES,
    HORIZON,
    OMEGA_MAX,
    PERIOD,
    V_MAX,
    MpcLaw,
)
from pendulum3d.fmus.controller import ControllerSlave
from pendulum3d.fmus.glue import Variable, matrix_parameter


class Mpc(ControllerSlave):
    """Constrained MPC once per camera frame; the build bakes ``design_mpc()``."""

    description = (
        "Linear model-predictive control against the camera delay, thesis 6.2: model (4.42) "
        "sampled at the camera period and augmented with the delay, Kalman filter, "
        "quadratic cost with the Riccati terminal weight, |V| <= V_max, extrapolated reference"
    )
    parameters = (
        matrix_parameter("P_x", (4, 4), "", "terminal weight of the x axis (discrete Riccati)")
        + matrix_parameter("P_y", (4, 4), "", "terminal weight of the y axis (discrete Riccati)")
        + matrix_parameter(
            "L_x", (4 + DELAY_FRAMES, 2), "", "Kalman gain of the delay-augmented x axis"
        )
        + matrix_parameter(
            "L_y", (4 + DELAY_FRAMES, 2), "", "Kalman gain of the delay-augmented y axis"
        )
        + matrix_parameter("Q_diag", (1, 8), "", "state weights, state order of (4.42)")
        + matrix_parameter("R_diag", (1, 2), "", "voltage weights [1/V^2] of V_x, V_y")
        + (
            Variable(
                "horizon", "parameter", float(HORIZON), "1",
                "prediction horizon [periods], a whole number; P and L do not depend on it",
                minimum=1.0, maximum=200.0,
            ),
            Variable(
                "period", "parameter", PERIOD, "s",
                "controller sample time, the camera period; P and L are designed for it",
                minimum=1e-4, maximum=0.1,
            ),
            Variable(
                "V_max", "parameter", V_MAX, "V", "voltage limit |V_x|, |V_y| <= V_max",
                minimum=1e-3, maximum=1e3,
            ),
            Variable(
                "omega_max", "parameter", OMEGA_MAX, "rad/s",
                "bound on the angular velocity fitted to the reference",
                minimum=0.0, maximum=100.0,
            ),
            Variable(
                "acceleration_max", "parameter", ACCELERATION_MAX, "m/s2",
                "bound on the reference acceleration fitted to the reference",
                minimum=0.0, maximum=100.0,
            ),
        )
    )  # fmt: skip

    def make_law(self) -> MpcLaw:
        return MpcLaw(
            self.P_x, self.P_y, self.L_x, self.L_y, self.Q_diag, self.R_diag,
            self.horizon, self.period, self.V_max, self.omega_max, self.acceleration_max,
        )  # fmt: skip
