"""RobustTracking.fmu: Davison servo-compensator (4.94)-(4.99) with the estimator (4.48)."""

from __future__ import annotations

from pendulum3d.controllers.robust_tracking import OMEGA, RobustTrackingLaw
from pendulum3d.fmus.controller import ESTIMATOR_GAIN, ControllerSlave
from pendulum3d.fmus.glue import Variable, matrix_parameter


class RobustTracking(ControllerSlave):
    """u = -K_x xhat - K_eta eta; the build bakes ``design_robust_tracking()``."""

    description = (
        "Robust tracking control (Davison servo-compensator), thesis 4.1.3 and 4.2.2.3: "
        "u = -K_x xhat - K_eta eta (4.37), gains (4.99), estimator gain L (4.48)"
    )
    parameters = (
        matrix_parameter("K_x", (2, 8), "", "gain on the estimated state (4.99), order of (4.42)")
        + matrix_parameter("K_eta_x", (1, 2), "", "gain on the x servo states (4.99)")
        + matrix_parameter("K_eta_y", (1, 2), "", "gain on the y servo states (4.99)")
        + ESTIMATOR_GAIN
        + (
            Variable(
                "omega",
                "parameter",
                OMEGA,
                "rad/s",
                "angular velocity of the servo-compensators' internal model (4.96)/(4.97); "
                "the gains are designed for it",
                minimum=0.0,
                maximum=20.0,
            ),
        )
    )

    def make_law(self) -> RobustTrackingLaw:
        return RobustTrackingLaw(self.K_x, self.K_eta_x, self.K_eta_y, self.L, self.omega)
