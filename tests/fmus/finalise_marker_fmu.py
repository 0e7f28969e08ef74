"""Test FMU for the interpreter's end in a host: when the interpreter is finalised, its
exit handler appends one line to the file ``$FINALISE_MARKER`` names (if set)."""

import atexit
import os

from pendulum3d.fmus.glue import ModelSlave, Variable


def _mark() -> None:
    path = os.environ.get("FINALISE_MARKER")
    if path:
        with open(path, "a") as marker:
            marker.write("finalised\n")


atexit.register(_mark)  # once per process: the module is imported once


class FinaliseMarker(ModelSlave):
    description = "writes a line when the interpreter ends, for the C host test"
    variables = (Variable("y", "output", 0.0, "1", "always 0"),)

    def do_step(self, current_time, step_size):
        return True
