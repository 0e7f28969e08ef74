"""Low-level access to one FMI 2.0 co-simulation FMU, on top of fmpy.

fmpy loads the binary, reads the model description and instantiates; the hot path then
calls the raw ctypes functions of the binary (``fmi2DoStep``, ``fmi2GetReal``,
``fmi2SetReal``) with value-reference and value arrays prepared once, and checks the
returned status itself.  fmpy's convenience wrappers build new ctypes arrays on every call.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import sys
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

import fmpy
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.model_description import ModelDescription

# Our FMUs put their resources/ at the front of sys.path, with the model packages under the
# namespace package pendulum3d: a model package not yet imported here would then be found
# in an FMU's extraction folder, which is deleted when the FMU is freed.  The host's own
# packages are imported first (their __init__ modules only), so every later import of a
# model module comes from the host's copy.
import pendulum3d.camera  # noqa: E402, F401
import pendulum3d.controllers  # noqa: E402, F401
import pendulum3d.fmus  # noqa: E402, F401
import pendulum3d.plant  # noqa: E402, F401

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
FMI2_WARNING = 1
#: Nanoseconds per second: the clock of integer-time importers (OSP libcosim).
NANOSECONDS = 1_000_000_000

#: fmi2DoStep(component, communication point, step size, noSetFMUStatePriorToCurrentPoint),
#: called holding the GIL (pythonfmu binaries) or releasing it (every other binary).
_DO_STEP_ARGUMENTS = (ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)
_DO_STEP_HOLDING_GIL = ctypes.PYFUNCTYPE(*_DO_STEP_ARGUMENTS)
_DO_STEP = ctypes.CFUNCTYPE(*_DO_STEP_ARGUMENTS)
#: How pythonfmu names itself in a model description's generationTool.
PYTHONFMU_TOOL = "PythonFMU"

RealArray = ctypes.c_double
ReferenceArray = ctypes.c_uint


class FmuError(RuntimeError):
    """An FMU call returned fmi2Discard, fmi2Error or fmi2Fatal, or the FMU raised."""

    def __init__(self, instance: str, call: str, status: int, time: float | None = None):
        self.instance, self.call, self.status, self.time = instance, call, status, time
        at = "" if time is None else f" at t = {time:.6g} s"
        super().__init__(f"{instance}: {call} returned fmi2{status_name(status)}{at}")


@dataclass(frozen=True)
class LogMessage:
    """A message an FMU sent through the fmi2CallbackLogger."""

    instance: str
    status: int
    category: str
    text: str

    def line(self) -> str:
        """The message as one line of ``fmu.log``: ``instance [status] category: text``."""
        text = " ".join(self.text.split())
        category = f" {self.category}" if self.category else ""
        return f"{self.instance} [{status_name(self.status)}]{category}: {text}"


def status_name(status: int) -> str:
    """``OK``, ``Warning``, ... for an fmi2Status."""
    return STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)


@dataclass
class LogSummary:
    """What the FMUs logged, in bounded memory: counts, first and last message per
    instance and status, and the last message of status warning or worse per instance.

    Thread-safe: the watchdog of a stuck run reads it while an FMU may still log.
    """

    counts: dict[tuple[str, int], int] = field(default_factory=dict)
    first: dict[tuple[str, int], LogMessage] = field(default_factory=dict)
    last: dict[tuple[str, int], LogMessage] = field(default_factory=dict)
    last_problem: dict[str, LogMessage] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def add(self, message: LogMessage) -> None:
        key = (message.instance, message.status)
        with self._lock:
            self.counts[key] = self.counts.get(key, 0) + 1
            self.first.setdefault(key, message)
            self.last[key] = message
            if message.status >= FMI2_WARNING:
                self.last_problem[message.instance] = message

    def lines(self, minimum_status: int = 1) -> list[str]:
        """At most three lines per instance and status of at least ``minimum_status``
        (default: warnings and worse): the count, the first and the last message."""
        with self._lock:
            keys = sorted(k for k in self.counts if k[1] >= minimum_status)
            out = []
            for key in keys:
                count, first, last = self.counts[key], self.first[key], self.last[key]
                plural = "s" * (count != 1)
                out.append(f"{key[0]}: {count} message{plural} of status {status_name(key[1])}")
                out.append(f"  first: {first.line()}")
                if count > 1:
                    out.append(f"  last:  {last.line()}")
            return out


class FmuInstance:
    """One instantiated co-simulation FMU.

    Parameters
    ----------
    path : path
        The ``.fmu`` archive.
    instance_name : str
        Instance name (``plant``, ``camera``, ...).
    log : callable, optional
        Receives every :class:`LogMessage` the FMU logs.
    model_description : fmpy ModelDescription, optional
        Already read model description (read from ``path`` otherwise).
    """

    def __init__(
        self,
        path: Path | str,
        instance_name: str,
        log: Callable[[LogMessage], None] | None = None,
        model_description: ModelDescription | None = None,
    ):
        self.path = Path(path)
        self.name = instance_name
        self.model_description = model_description or fmpy.read_model_description(self.path)
        self.variables = {v.name: v for v in self.model_description.modelVariables}
        self._unzip_dir = tempfile.mkdtemp(prefix=f"cosim-{instance_name}-")
        fmpy.extract(self.path, unzipdir=self._unzip_dir)
        self._log = log
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._on_log)
        self._callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self._callbacks.freeMemory = defaultCallbacks.freeMemory
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(self._callbacks))
        except (ImportError, OSError):  # the proxy only formats variadic arguments
            pass
        self.fmu = FMU2Slave(
            guid=self.model_description.guid,
            unzipDirectory=self._unzip_dir,
            modelIdentifier=self.model_description.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.component = self.fmu.component
        # The hot-path functions, through a PyDLL handle of the same library for a
        # pythonfmu binary: the GIL stays held, so its PyGILState_Ensure costs nothing
        # instead of handing the GIL over and back (2.4 us less per macro step,
        # docs/performance.md).  Any other binary is called through a CDLL handle, which
        # releases the GIL: a native FMU that never returns leaves the watchdog thread
        # of the master free to act.  The caller passes ready ctypes arguments
        # (component_pointer, a c_size_t count, the arrays) to get/set, which therefore
        # need no argtypes; doStep converts its doubles.
        tool = self.model_description.generationTool or ""
        self.holds_gil = tool.startswith(PYTHONFMU_TOOL)
        library = (ctypes.PyDLL if self.holds_gil else ctypes.CDLL)(self.fmu.dll._name)
        self.component_pointer = ctypes.c_void_p(self.component)
        self.get_real_function = library.fmi2GetReal
        self.set_real_function = library.fmi2SetReal
        for function in (self.get_real_function, self.set_real_function):
            function.argtypes, function.restype = None, ctypes.c_int
        prototype = _DO_STEP_HOLDING_GIL if self.holds_gil else _DO_STEP
        self.do_step_function = prototype(("fmi2DoStep", library))

    def _on_log(self, environment, instance_name, status, category, message):
        # The instance name the FMU passes, not self.name: fmpy's logger proxy (which
        # formats the variadic arguments) forwards every instance's messages to the
        # logger registered last.
        if self._log is not None:
            self._log(
                LogMessage(
                    instance_name.decode(errors="replace") if instance_name else self.name,
                    int(status),
                    (category or b"").decode(errors="replace"),
                    (message or b"").decode(errors="replace"),
                )
            )

    def value_reference(self, name: str) -> int:
        """Value reference of variable ``name`` (KeyError if the FMU has none)."""
        return self.variables[name].valueReference

    def set_start_values(self, values: dict[str, float | str | bool | int]) -> None:
        """Set parameters and start values by name (before initialisation)."""
        setters = {
            "Real": self.fmu.setReal,
            "Integer": self.fmu.setInteger,
            "Enumeration": self.fmu.setInteger,
            "Boolean": self.fmu.setBoolean,
            "String": self.fmu.setString,
        }
        for name, value in values.items():
            variable = self.variables[name]
            self._checked(
                f"fmi2Set{variable.type} {name}",
                setters[variable.type],
                [variable.valueReference],
                [value],
            )

    def initialize(self, start_time: float, stop_time: float) -> None:
        """setupExperiment, enterInitializationMode, exitInitializationMode."""
        self._checked(
            "fmi2SetupExperiment",
            self.fmu.setupExperiment,
            startTime=start_time,
            stopTime=stop_time,
        )
        self._checked("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)
        self._checked("fmi2ExitInitializationMode", self.fmu.exitInitializationMode)

    def get_reals(self, names: list[str]) -> list[float]:
        """Read Real variables by name (not for the hot path)."""
        return self._checked(
            "fmi2GetReal", self.fmu.getReal, [self.value_reference(n) for n in names]
        )

    def _checked(self, call: str, function, *args, **kwargs):
        try:
            return function(*args, **kwargs)
        except fmpy.fmi1.FMICallException as error:
            raise FmuError(self.name, call, error.status) from None

    def close(self) -> None:
        """terminate, freeInstance and remove the extracted files (errors ignored).

        The shared library stays loaded: a pythonfmu binary leaves Python objects behind
        (e.g. a caught exception's traceback) whose deallocation would jump into the
        unloaded code when the garbage collector runs later (a segfault).
        """
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 - an FMU that failed may refuse to terminate
            pass
        try:
            self.fmu.fmi2FreeInstance(self.component)
        except Exception:  # noqa: BLE001
            pass
        self.remove_files()

    def remove_files(self) -> None:
        """Remove the extracted files (also of an instance stuck in a call: the loaded
        binary stays mapped)."""
        shutil.rmtree(self._unzip_dir, ignore_errors=True)


def exit_skipping_teardown(code: int) -> NoReturn:
    """End the process with ``code`` once its output is flushed, without the exit teardown.

    pythonfmu's binary (0.7) has an exit-time use-after-free: its destructor
    ``finalizePythonInterpreter``, run by ``_dl_fini``, reads a ``PyState`` that a static
    destructor has already deleted (valgrind, docs/interop.md).  A process that loaded
    FMUs then aborts in about one exit in four ("corrupted double-linked list", exit code
    134) after all its work is done.  Every process of this package that may have loaded
    an FMU ends through here, so its exit code says what it did, not how the heap fared.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def reference_array(references: list[int]) -> ctypes.Array:
    """A ctypes ``fmi2ValueReference[]`` holding ``references``."""
    return (ReferenceArray * len(references))(*references)


def real_array(size: int) -> ctypes.Array:
    """A zeroed ctypes ``fmi2Real[size]``."""
    return (RealArray * size)()
