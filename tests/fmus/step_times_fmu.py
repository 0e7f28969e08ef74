"""Test FMU: its outputs are the communication point and step size its do_step received."""

from pendulum3d.fmus.glue import ModelSlave, Variable


class StepTimes(ModelSlave):
    description = "the times of the last doStep, as the shell saw them"
    variables = (
        Variable("seen_time", "output", 0.0, "s", "current_time of the last do_step"),
        Variable("seen_step", "output", 0.0, "s", "step_size of the last do_step"),
    )

    def do_step(self, current_time, step_size):
        self.seen_time, self.seen_step = current_time, step_size
        return True
