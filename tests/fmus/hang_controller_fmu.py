"""Test controller for studies: zero voltages, and from ``hang_at`` on doStep never returns.

An FMU that hangs (negative ``hang_at``: never), for the sweep's per-case timeout.
"""

import time

from pendulum3d.fmus.controller import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
from pendulum3d.fmus.glue import ModelSlave, Variable


class HangController(ModelSlave):
    description = "controller interface with zero voltages whose doStep hangs from hang_at"
    variables = (
        *CONTROLLER_INPUTS,
        *CONTROLLER_OUTPUTS,
        Variable("hang_at", "parameter", -1.0, "s", "time from which doStep never returns"),
    )

    def do_step(self, current_time, step_size):
        while 0.0 <= self.hang_at <= current_time:
            time.sleep(0.01)
        return True
