"""The shell of a controller FMU built from a user's own control law (docs/own-controller.md).

A user's law is a class in a Python file of its own with ``reset()`` and
``step(psi, vartheta, x, y, r_x, r_y, h) -> (V_x, V_y)``, the interface of the package's
laws; it may declare parameters as a class attribute
``parameters = {name: (default, unit, description)}``.  The build
(:mod:`pendulum3d.cosim.scenario.user_law`) bundles the file into the FMU as
``resources/user_law/<file name>`` and generates a shell that subclasses
:class:`UserLawSlave` with the declared parameters as FMU parameters.

At initialisation the shell loads the file (once per process and build: the module is named
after the shell's module, which carries the build digest), makes the law with no
arguments, sets each parameter as an attribute of it and calls ``reset()``.  An exception in
the user's code reaches the FMU binary, which reports it as fmi2Error with its type, message
and the innermost frame of the FMU's files: ``user_law/<file name>, line n``; one raised
while the law is made is raised again by the first step, so that it ends the run as any
error of the law does.

This module is bundled into the FMU like the glue, so it imports nothing but the standard
library and the glue.
"""

from __future__ import annotations

import importlib.util
import sys
from functools import partial
from pathlib import Path
from typing import ClassVar

from pendulum3d.fmus.controller import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, ControllerSlave
from pendulum3d.fmus.glue import Variable

#: The folder of the FMU's ``resources/`` that holds the user's file.
LAW_FOLDER = "user_law"


def law_parameters(declared: dict[str, tuple]) -> tuple[Variable, ...]:
    """The FMU parameters of a law's declaration ``{name: (default, unit, description)}``.

    The default's type gives the FMI type (``float`` Real, ``bool`` Boolean, ``str`` String).
    """
    return tuple(
        Variable(name, "parameter", default, unit, description)
        for name, (default, unit, description) in declared.items()
    )


class UserLawSlave(ControllerSlave):
    """A controller FMU running the class ``law_class`` of ``resources/user_law/<law_file>``.

    Its variables are the controller interface and the law's own parameters, without the
    delay compensation of the package's laws (the user's law does what it does).
    """

    #: The user's file name in ``resources/user_law/``.
    law_file: ClassVar[str] = ""
    #: The law's class in that file.
    law_class: ClassVar[str] = ""

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls.variables = CONTROLLER_INPUTS + CONTROLLER_OUTPUTS + cls.parameters

    def make_law(self):
        law = getattr(self._law_module(), self.law_class)()
        for variable in self.parameters:
            setattr(law, variable.name, getattr(self, variable.name))
        law.reset()
        return law

    def _law_module(self):
        """The user's module, executed once per process and build."""
        name = f"{type(self).__module__}_law"
        module = sys.modules.get(name)
        if module is None:
            path = Path(self.resources) / LAW_FOLDER / self.law_file
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            try:
                spec.loader.exec_module(module)
            except BaseException:
                del sys.modules[name]
                raise
        return module

    def exit_initialization_mode(self):
        try:
            self.law = self.make_law()
        except Exception as error:  # noqa: BLE001 - the user's, reported by the first step
            # as an error of the run (fmu_error at t = 0, the results kept), with the frames
            # of the user's file in its traceback
            self._step = partial(_raise, error)
            return
        self._step = self.law.step

    def do_step(self, current_time: float, step_size: float) -> bool:
        voltages = self._step(
            self.psi, self.vartheta, self.x, self.y, self.r_x, self.r_y, step_size
        )
        try:
            self.V_x, self.V_y = voltages
        except (TypeError, ValueError):
            raise TypeError(
                f"{self.law_class}.step returned {voltages!r}, not the voltages (V_x, V_y)"
            ) from None
        return True


def _raise(error: Exception, *arguments) -> None:
    raise error
