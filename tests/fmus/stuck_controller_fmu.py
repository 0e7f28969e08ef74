"""A controller FMU whose doStep never returns from ``stuck_at`` on: a busy loop in Python.

For the master's watchdog (tests/test_stuck_fmus.py): the loop's controller interface
(inputs psi, vartheta, x, y, r_x, r_y; outputs V_x, V_y, always 0 V).
"""

import sys

from pendulum3d.fmus.glue import ModelSlave, Variable


class StuckPython(ModelSlave):
    description = "controller whose doStep never returns from t = stuck_at on (Python loop)"
    variables = (
        *(Variable(name, "input", 0.0, "rad", name) for name in ("psi", "vartheta")),
        *(Variable(name, "input", 0.0, "m", name) for name in ("x", "y", "r_x", "r_y")),
        Variable("V_x", "output", 0.0, "V", "always 0"),
        Variable("V_y", "output", 0.0, "V", "always 0"),
        Variable("stuck_at", "parameter", 0.5, "s", "time from which doStep never returns"),
    )

    def do_step(self, current_time, step_size):
        if current_time >= self.stuck_at - 1e-9:
            print(f"stuck at t = {current_time:.3f} s", file=sys.stderr, flush=True)
            spins = 0
            while True:  # bytecodes: the GIL is handed over every few ms
                spins += 1
        return True
