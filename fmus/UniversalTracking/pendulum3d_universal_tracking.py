"""UniversalTracking.fmu: servo-compensator for the whole Table 4.1 reference (4.34)-(4.37)."""

from __future__ import annotations

from pendulum3d.controllers.universal_tracking import (
    N_OMEGA,
    OMEGA_FILTER_TIME,
    OMEGA_MAX,
    UniversalTrackingLaw,
)
from pendulum3d.fmus.controller import ESTIMATOR_GAIN, ControllerSlave
from pendulum3d.fmus.glue import Variable, matrix_parameter


def _gain_table(axis: str) -> tuple[Variable, ...]:
    return matrix_parameter(
        f"K_table_{axis}",
        (N_OMEGA, 7),
        "",
        f"{axis}-axis LQR gains at omega = omega_max (i - 1) / {N_OMEGA - 1} on (eta, eta', "
        "eta'', angle, angle rate, position, velocity) (4.37)",
    )


def _reference_gain_table(axis: str) -> tuple[Variable, ...]:
    return matrix_parameter(
        f"K_r_table_{axis}",
        (N_OMEGA, 2),
        "",
        f"{axis}-axis reference gains at the omega of row i on (r, r' / omega) of the "
        "circle's steady state (at omega = 0 the K_r of (4.78))",
    )


class UniversalTracking(ControllerSlave):
    """u = -K(omega) (eta, xhat); the build bakes ``design_universal_tracking()``."""

    description = (
        "Universal tracking control: servo-compensator with internal model s (s^2 + omega^2) "
        "per axis (4.34), omega scheduled on the reference's angular velocity, "
        "u = -K_x xhat - K_eta eta (4.37) with LQR gains on a grid of omega, estimator (4.48)"
    )
    parameters = (
        _gain_table("x")
        + _gain_table("y")
        + _reference_gain_table("x")
        + _reference_gain_table("y")
        + ESTIMATOR_GAIN
        + (
            Variable(
                "omega_max",
                "parameter",
                OMEGA_MAX,
                "rad/s",
                "angular velocity of the last row of the gain tables; the rows are evenly "
                "spaced from 0",
                minimum=0.1,
                maximum=20.0,
            ),
            Variable(
                "omega_filter_time",
                "parameter",
                OMEGA_FILTER_TIME,
                "s",
                "time constant of the low-pass on the reference's angular velocity",
                minimum=1e-3,
                maximum=10.0,
            ),
        )
    )

    def make_law(self) -> UniversalTrackingLaw:
        return UniversalTrackingLaw(
            self.K_table_x,
            self.K_table_y,
            self.K_r_table_x,
            self.K_r_table_y,
            self.omega_max,
            self.L,
            self.omega_filter_time,
        )
