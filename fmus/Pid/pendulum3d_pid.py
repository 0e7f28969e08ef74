"""Pid.fmu: PID controller with compensator of [Bro06], thesis 4.2.1.1 / 4.2.1.5."""

from __future__ import annotations

from pendulum3d.controllers.pid import ANGLE_GAINS, COMPENSATOR, POSITION_GAINS, PidLaw
from pendulum3d.fmus.controller import ESTIMATOR_GAIN, ControllerSlave
from pendulum3d.fmus.glue import Variable


def _gain(name: str, value: float, unit: str, text: str) -> Variable:
    return Variable(name, "parameter", value, unit, f"{text} (4.2.1.5)")


class Pid(ControllerSlave):
    """V = C(s) PID_angle(-psi) + PID_position(r - x) per axis (structure: controllers/pid.py)."""

    description = (
        "PID controller with compensator (thesis 4.2.1.1, gains 4.2.1.5): "
        "V = C(s) PID_angle(0 - angle) + PID_position(r - x), "
        "C(s) = (s+z1)(s+z2)/((s+p1)(s+p2)); rates from the estimator (4.48)"
    )
    parameters = (
        *(
            _gain(name, value, "1/s", f"compensator {text}")
            for name, value, text in zip(
                ("z_1", "z_2", "p_1", "p_2"),
                COMPENSATOR,
                ("zero z1", "zero z2", "pole p1", "pole p2"),
                strict=True,
            )
        ),
        _gain("K_P_angle", ANGLE_GAINS[0], "", "angle loop K_P [V/rad]"),
        _gain("K_D_angle", ANGLE_GAINS[1], "", "angle loop K_D [V s/rad]"),
        _gain("K_I_angle", ANGLE_GAINS[2], "", "angle loop K_I [V/(rad s)]"),
        _gain("K_P_position", POSITION_GAINS[0], "", "position loop K_P [V/m]"),
        _gain("K_D_position", POSITION_GAINS[1], "", "position loop K_D [V s/m]"),
        _gain("K_I_position", POSITION_GAINS[2], "", "position loop K_I [V/(m s)]"),
        *ESTIMATOR_GAIN,
    )

    def make_law(self):
        return PidLaw(
            (self.z_1, self.z_2, self.p_1, self.p_2),
            (self.K_P_angle, self.K_D_angle, self.K_I_angle),
            (self.K_P_position, self.K_D_position, self.K_I_position),
            self.L,
        )
