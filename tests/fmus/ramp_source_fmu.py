"""Test system for the master: a ramp source, y = t at the end of each step."""

from pendulum3d.fmus.glue import ModelSlave, Variable


class RampSource(ModelSlave):
    description = "ramp source y(t) = slope * t, for the master's tests"
    variables = (
        Variable("y", "output", 0.0, "1", "slope * t"),
        Variable("slope", "parameter", 1.0, "1", "slope"),
    )

    def exit_initialization_mode(self):
        self.y = 0.0

    def do_step(self, current_time, step_size):
        self.y = self.slope * (current_time + step_size)
        return True
