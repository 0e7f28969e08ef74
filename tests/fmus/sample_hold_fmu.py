"""Test system for the master: y holds the input u seen at the start of each step.

For the master's fault handling tests: from ``fail_at`` on do_step returns false (the
slave asks to end the simulation: fmi2Discard), from ``raise_at`` on it raises a Python
exception (fmi2Error), and from ``nan_at`` on the output is NaN (negative: never).
"""

import math

from pendulum3d.fmus.glue import ModelSlave, Variable


class SampleHold(ModelSlave):
    description = "sample-and-hold of the input u, for the master's tests"
    variables = (
        Variable("u", "input", 0.0, "1", "input"),
        Variable("y", "output", 0.0, "1", "u at the start of the last step"),
        Variable("steps", "output", 0.0, "1", "number of doStep calls"),
        Variable("fail_at", "parameter", -1.0, "s", "time from which doStep returns false"),
        Variable("nan_at", "parameter", -1.0, "s", "time from which y is NaN"),
        Variable("raise_at", "parameter", -1.0, "s", "time from which doStep raises"),
    )

    def do_step(self, current_time, step_size):
        if 0.0 <= self.fail_at <= current_time:
            return False
        if 0.0 <= self.raise_at <= current_time:
            raise RuntimeError(f"sample-and-hold broke at t = {current_time:.4f} s")
        self.y = math.nan if 0.0 <= self.nan_at <= current_time else self.u
        self.steps += 1.0
        return True
