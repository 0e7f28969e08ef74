"""Test controller for studies: zero voltages; doStep hangs from ``hang_at`` on and kills
its process at ``crash_at`` (as the OOM killer would; negative: never).

For the sweep's per-case timeout and its handling of a case whose process dies.
"""

import os
import signal
import time

from pendulum3d.fmus.controller import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
from pendulum3d.fmus.glue import ModelSlave, Variable


class HangController(ModelSlave):
    description = "controller interface, zero voltages; doStep hangs or crashes if asked"
    variables = (
        *CONTROLLER_INPUTS,
        *CONTROLLER_OUTPUTS,
        Variable("hang_at", "parameter", -1.0, "s", "time from which doStep never returns"),
        Variable("crash_at", "parameter", -1.0, "s", "time at which doStep kills its process"),
    )

    def do_step(self, current_time, step_size):
        if 0.0 <= self.crash_at <= current_time:
            os.kill(os.getpid(), signal.SIGKILL)
        while 0.0 <= self.hang_at <= current_time:
            time.sleep(0.01)
        return True
