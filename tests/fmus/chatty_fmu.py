"""Test FMU that logs a warning at every step (for the bounded log summary and fmu.log)."""

from pythonfmu.enums import Fmi2Status

from pendulum3d.fmus.glue import ModelSlave, Variable


class Chatty(ModelSlave):
    description = "logs a warning at every doStep, for the master's log tests"
    variables = (Variable("y", "output", 0.0, "1", "number of doStep calls"),)

    def do_step(self, current_time, step_size):
        self.y += 1.0
        self.log(f"step {int(self.y)} at t = {current_time:.3f} s", Fmi2Status.warning)
        return True
