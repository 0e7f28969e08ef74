"""Low-level access to one FMI 2.0 or 3.0 co-simulation FMU, on top of fmpy.

fmpy loads the binary, reads the model description and instantiates; the hot path then
calls the raw ctypes functions of the binary (``fmi2DoStep``, ``fmi2GetReal``,
``fmi2SetReal``; ``fmi3GetFloat64``, ...) with value-reference and value arrays prepared
once, and checks the returned status itself.  fmpy's convenience wrappers build new ctypes
arrays on every call.  :class:`FmuInstance` (FMI 2.0) and :class:`Fmu3Instance` (FMI 3.0)
offer the master the same calls (``reader``, ``stepper``) over typed variables
(:data:`KINDS`); :func:`check_supported` says whether the master can run an FMU.
"""

from __future__ import annotations

import atexit
import ctypes
import itertools
import shutil
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import fmpy
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi3 import FMU3Slave
from fmpy.model_description import ModelDescription

from pendulum3d.cosim.fmu_archive import FileVersion, file_version

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
FMI2_WARNING = 1
#: Nanoseconds per second: the clock of integer-time importers (OSP libcosim).
NANOSECONDS = 1_000_000_000

#: fmi2DoStep(component, communication point, step size, noSetFMUStatePriorToCurrentPoint),
#: called holding the GIL (pythonfmu binaries) or releasing it (every other binary).
_DO_STEP_ARGUMENTS = (ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int)
_DO_STEP_HOLDING_GIL = ctypes.PYFUNCTYPE(*_DO_STEP_ARGUMENTS)
_DO_STEP = ctypes.CFUNCTYPE(*_DO_STEP_ARGUMENTS)
#: The package's own binary (cosim/csrc) makes function objects of its hot calls with the
#: arguments fixed once: pendulum3d_bound_call(component, call, references, n, values,
#: step, keep) for call 0 fmi2GetReal, 1 fmi2SetReal, 2 fmi2DoStep; ``keep`` (the
#: arrays) lives as long as the function object.
_BOUND_CALL = "pendulum3d_bound_call"
_BOUND_CALL_ARGUMENTS = (
    ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p,
    ctypes.c_double, ctypes.py_object,
)  # fmt: skip
BOUND_GET_REAL, BOUND_SET_REAL, BOUND_DO_STEP = 0, 1, 2
#: How pythonfmu names itself in a model description's generationTool.
PYTHONFMU_TOOL = "PythonFMU"

RealArray = ctypes.c_double
ReferenceArray = ctypes.c_uint

#: What a connection may join: the FMI type of a variable -> its kind.  Variables of one
#: kind carry the same values across FMI versions (an FMI 2.0 Real and an FMI 3.0 Float64).
KINDS = {
    "Real": "Float64", "Float64": "Float64", "Float32": "Float32",
    "Integer": "Int32", "Int32": "Int32", "Int8": "Int8", "UInt8": "UInt8", "Int16": "Int16",
    "UInt16": "UInt16", "UInt32": "UInt32", "Int64": "Int64", "UInt64": "UInt64",
    "Boolean": "Boolean", "Enumeration": "Enumeration", "String": "String",
}  # fmt: skip
#: Kinds of value recorded as numbers (the other, String, as text).
NUMERIC_KINDS = frozenset(KINDS.values()) - {"String"}
#: FMI 2.0 type -> (get, set function name, ctypes element type).
_FMI2_ACCESS = {
    "Real": ("fmi2GetReal", "fmi2SetReal", ctypes.c_double),
    "Integer": ("fmi2GetInteger", "fmi2SetInteger", ctypes.c_int),
    "Enumeration": ("fmi2GetInteger", "fmi2SetInteger", ctypes.c_int),
    "Boolean": ("fmi2GetBoolean", "fmi2SetBoolean", ctypes.c_int),
    "String": ("fmi2GetString", "fmi2SetString", ctypes.c_char_p),
}
#: FMI 3.0 type -> ctypes element type (functions ``fmi3Get<Type>``, ``fmi3Set<Type>``).
_FMI3_CTYPES = {
    "Float64": ctypes.c_double, "Float32": ctypes.c_float, "Int8": ctypes.c_int8,
    "UInt8": ctypes.c_uint8, "Int16": ctypes.c_int16, "UInt16": ctypes.c_uint16,
    "Int32": ctypes.c_int32, "UInt32": ctypes.c_uint32, "Int64": ctypes.c_int64,
    "UInt64": ctypes.c_uint64, "Boolean": ctypes.c_bool, "Enumeration": ctypes.c_int64,
    "String": ctypes.c_char_p,
}  # fmt: skip
#: fmi2StatusKind fmi2LastSuccessfulTime and fmi2Terminated (fmi2GetRealStatus,
#: fmi2GetBooleanStatus).
_FMI2_LAST_SUCCESSFUL_TIME, _FMI2_TERMINATED = 2, 3
FMI2_DISCARD = 2


class FmuError(RuntimeError):
    """An FMU call returned Discard, Error or Fatal, or the FMU raised; ``detail``: what
    the FMU logged about it, if the caller knows."""

    def __init__(
        self, instance: str, call: str, status: int, time: float | None = None, detail: str = ""
    ):
        self.instance, self.call, self.status, self.time = instance, call, status, time
        self.detail = detail
        at = "" if time is None else f" at t = {time:.6g} s"
        version = "fmi3" if call.startswith("fmi3") else "fmi2"
        why = f": {detail}" if detail else ""
        super().__init__(f"{instance}: {call} returned {version}{status_name(status)}{at}{why}")

    def __reduce__(self):  # pickled by process pools and Dask with its own arguments
        return type(self), (self.instance, self.call, self.status, self.time, self.detail)


class FmuTerminated(Exception):  # noqa: N818 - a requested end, not an error
    """An FMU asked to end the simulation: a result, not a failure.

    FMI 2.0: ``fmi2DoStep`` returned fmi2Discard and ``fmi2GetBooleanStatus(fmi2Terminated)``
    is true; ``time`` is its ``fmi2LastSuccessfulTime``.  FMI 3.0: ``fmi3DoStep`` set
    ``terminateSimulation``; ``time`` is the end of that step.
    """

    def __init__(self, instance: str, version: str, time: float):
        self.instance, self.version, self.time = instance, version, time
        how = (
            "fmi2DoStep returned fmi2Discard with fmi2Terminated"
            if version == "2.0"
            else "fmi3DoStep set terminateSimulation"
        )
        super().__init__(f"{instance} asked to end the simulation at t = {time:.6g} s ({how})")

    def __reduce__(self):  # pickled by process pools and Dask with its own arguments
        return type(self), (self.instance, self.version, self.time)


class UnsupportedFmuError(ValueError):
    """An FMU this master cannot run (FMI version, arrays, clocks); names what and where."""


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


#: Messages a :class:`LogSummary` keeps as they are (the rest only counted).
KEPT_MESSAGES = 1000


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
    #: The first :data:`KEPT_MESSAGES` messages themselves, in order (iterating the
    #: summary yields them): enough for a short run's report, bounded for a long one.
    kept: list[LogMessage] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def add(self, message: LogMessage) -> None:
        key = (message.instance, message.status)
        with self._lock:
            self.counts[key] = self.counts.get(key, 0) + 1
            self.first.setdefault(key, message)
            self.last[key] = message
            if message.status >= FMI2_WARNING:
                self.last_problem[message.instance] = message
            if len(self.kept) < KEPT_MESSAGES:
                self.kept.append(message)

    def __iter__(self):
        with self._lock:
            return iter(list(self.kept))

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


#: componentEnvironment -> the FmuInstance that passed it to fmi2Instantiate.
_LOG_SINKS: dict[int, FmuInstance] = {}
_ENVIRONMENTS = itertools.count(1)


def _dispatch_log(environment, instance_name, status, category, message) -> None:
    """The one fmi2CallbackLogger of the process, crediting each message to its instance.

    fmpy's logger proxy (``fmpy.logging.addLoggerProxy``, which formats the variadic
    arguments) keeps one global target: a callback per instance would receive every
    FMU's messages in the last instance created.  Every instance registers this same
    function and its own ``componentEnvironment``, which the FMU passes back; an FMU that
    passes none is found by the instance name it passes.
    """
    sink = _LOG_SINKS.get(environment or 0)
    if sink is None:
        name = (instance_name or b"").decode(errors="replace")
        sink = next((i for i in _LOG_SINKS.values() if i.name == name), None)
    if sink is not None:
        sink.on_log(int(status), category, message)


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch_log)


class Extractions:
    """Extraction folders of FMU archives, reused by later instances of the same file.

    A study runs hundreds of cases of the same FMUs in one process; unzipping each of them
    for every case costs more than a tenth of a short run's loop.  A closed instance gives
    its folder back (:meth:`give_back`) and the next instance of the same archive (path,
    modification time and size) takes it (:meth:`take`) instead of extracting again.  Two
    instances alive at once never share a folder, so each still loads its own copy of the
    binary, as with a fresh extraction.  A folder given back holds what a fresh extraction
    would as long as the FMU leaves its own resources unchanged (ours and the C FMUs of the
    tests only read them).  The folders are removed when the archive changes and at the end
    of the process (:meth:`clear`, at exit).
    """

    def __init__(self) -> None:
        self._free: dict[Path, tuple[FileVersion, list[str]]] = {}
        self._lock = threading.Lock()

    def take(self, path: Path) -> str:
        """A folder holding ``path`` extracted, for one instance."""
        version = file_version(path)
        path = version[0]
        with self._lock:
            known, folders = self._free.get(path, (version, []))
            if known != version:  # rebuilt since: its old extractions are of no use
                for folder in folders:
                    shutil.rmtree(folder, ignore_errors=True)
                folders = []
            self._free[path] = (version, folders)
            if folders:
                return folders.pop()
        folder = tempfile.mkdtemp(prefix=f"cosim-{path.stem}-")
        fmpy.extract(path, unzipdir=folder)
        return folder

    def give_back(self, path: Path, folder: str) -> None:
        """``folder`` (from :meth:`take`) is free again; removed if ``path`` changed since."""
        try:
            version = file_version(path)
        except OSError:  # the archive is gone
            version = None
        with self._lock:
            entry = self._free.get(Path(path).resolve())
            if version is not None and entry is not None and entry[0] == version:
                entry[1].append(folder)
                return
        shutil.rmtree(folder, ignore_errors=True)

    def clear(self) -> None:
        """Remove every free folder."""
        with self._lock:
            for _, folders in self._free.values():
                for folder in folders:
                    shutil.rmtree(folder, ignore_errors=True)
            self._free.clear()


#: The process's extraction folders (see :class:`Extractions`).
EXTRACTIONS = Extractions()
atexit.register(EXTRACTIONS.clear)


class _FmuCalls:
    """What the FMI 2.0 and 3.0 instances share: the binary's functions for the hot path
    (no argtypes: the caller passes ready ctypes arguments), value references by name,
    and fmpy's calls with their status turned into :class:`FmuError`."""

    name: str
    variables: dict
    fmu: FMU2Slave | FMU3Slave
    _library: ctypes.CDLL
    _unzip_dir: str
    #: (FMI call, fmpy method) that reads Float64 values
    _GET_REALS: tuple[str, str]

    def _open(
        self,
        path: Path | str,
        instance_name: str,
        log: Callable[[LogMessage], None] | None,
        model_description: ModelDescription | None,
    ) -> None:
        """What both instances do first: read the description, check it, extract."""
        self.path = Path(path)
        self.name = instance_name
        self.model_description = model_description or fmpy.read_model_description(self.path)
        check_supported(self.model_description, self.path)
        self.variables = {v.name: v for v in self.model_description.modelVariables}
        self._unzip_dir = EXTRACTIONS.take(self.path)
        self._log = log

    def _function(self, function_name: str):
        function = getattr(self._library, function_name)
        function.argtypes, function.restype = None, ctypes.c_int
        return function

    def value_reference(self, name: str) -> int:
        """Value reference of variable ``name`` (KeyError if the FMU has none)."""
        return self.variables[name].valueReference

    def _checked(self, call: str, function, *args, **kwargs):
        try:
            return function(*args, **kwargs)
        except fmpy.fmi1.FMICallException as error:
            raise FmuError(self.name, call, error.status) from None

    def get_reals(self, names: list[str]) -> list[float]:
        """Read Real (FMI 3.0: Float64) variables by name (not for the hot path)."""
        call, method = self._GET_REALS
        return self._checked(
            call, getattr(self.fmu, method), [self.value_reference(n) for n in names]
        )

    def remove_files(self) -> None:
        """Remove the extracted files of an instance stuck in a call (the loaded binary
        stays mapped); they are never handed out again."""
        shutil.rmtree(self._unzip_dir, ignore_errors=True)


class FmuInstance(_FmuCalls):
    """One instantiated FMI 2.0 co-simulation FMU.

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

    _GET_REALS = ("fmi2GetReal", "getReal")

    def __init__(
        self,
        path: Path | str,
        instance_name: str,
        log: Callable[[LogMessage], None] | None = None,
        model_description: ModelDescription | None = None,
    ):
        self._open(path, instance_name, log, model_description)
        self._environment = next(_ENVIRONMENTS)
        _LOG_SINKS[self._environment] = self
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = _LOGGER
        self._callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self._callbacks.freeMemory = defaultCallbacks.freeMemory
        self._callbacks.componentEnvironment = self._environment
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
        # The hot-path functions, through a PyDLL handle of the same library for a Python
        # FMU (generated by pythonfmu; its binary pythonfmu's or ours, cosim/csrc): the GIL
        # stays held, so the binary's PyGILState_Ensure costs nothing
        # instead of handing the GIL over and back (2.4 us less per macro step,
        # docs/performance.md).  Any other binary is called through a CDLL handle, which
        # releases the GIL: a native FMU that never returns leaves the watchdog thread
        # of the master free to act.  The caller passes ready ctypes arguments
        # (component_pointer, a c_size_t count, the arrays) to get/set, which therefore
        # need no argtypes; doStep converts its doubles.
        tool = self.model_description.generationTool or ""
        self.holds_gil = tool.startswith(PYTHONFMU_TOOL)
        loader = ctypes.PyDLL if self.holds_gil else ctypes.CDLL
        library = self._library = loader(self.fmu.dll._name)
        self.component_pointer = ctypes.c_void_p(self.component)
        self.get_real_function = self._function("fmi2GetReal")
        self.set_real_function = self._function("fmi2SetReal")
        prototype = _DO_STEP_HOLDING_GIL if self.holds_gil else _DO_STEP
        self.do_step_function = self._do_step_function = prototype(("fmi2DoStep", library))
        self._bind = None  # the package's own binary binds its hot calls (cosim/csrc)
        if self.holds_gil and hasattr(library, _BOUND_CALL):
            self._bind = getattr(library, _BOUND_CALL)
            self._bind.argtypes = _BOUND_CALL_ARGUMENTS
            self._bind.restype = ctypes.py_object

    def on_log(self, status: int, category: bytes | None, message: bytes | None) -> None:
        """Hand one message of this instance to ``log``."""
        if self._log is not None:
            self._log(
                LogMessage(
                    self.name,
                    status,
                    (category or b"").decode(errors="replace"),
                    (message or b"").decode(errors="replace"),
                )
            )

    # -- typed access for the master's loop: closures over ready ctypes arguments ---------
    @staticmethod
    def element_type(variable) -> type:
        """The ctypes element type of ``variable``'s values."""
        return _FMI2_ACCESS[variable.type][2]

    def reader(
        self, fmi_type: str, references: ctypes.Array, values: ctypes.Array, calls,
        after: float = 0.0,
    ):  # fmt: skip
        """``read(t)``: the variables ``references`` of ``fmi_type`` into ``values``.

        Each call notes itself in ``calls`` (a :class:`pendulum3d.cosim.watchdog.CallRecord`)
        first, so that the watchdog can say where a run is stuck.  The values are those
        of the instant ``t + after`` [s] (a fast instance reads at ``t`` after its step
        from ``t``), which a failed call names.
        """
        get_name, name = _FMI2_ACCESS[fmi_type][0], self.name
        get = self.bound_call(BOUND_GET_REAL, references, values) if fmi_type == "Real" else None
        if get is None:
            get = partial(
                self._function(get_name), self.component_pointer, references,
                ctypes.c_size_t(len(references)), values,
            )  # fmt: skip
        label = (name, get_name)

        def read(t):
            calls.call = label
            status = get()
            if status > FMI2_WARNING:
                raise FmuError(name, get_name, status, t + after)

        return read

    def bound_call(
        self,
        call: int,
        references: ctypes.Array | None = None,
        values: ctypes.Array | None = None,
        step: float = 0.0,
    ) -> Callable | None:
        """A hot call with its arguments fixed once, made by the package's own binary
        (``pendulum3d_bound_call`` in cosim/csrc); None for any other binary.

        Parameters
        ----------
        call : int
            :data:`BOUND_GET_REAL`, :data:`BOUND_SET_REAL` (``f() -> status``) or
            :data:`BOUND_DO_STEP` (``f(t) -> status``, fmi2DoStep(t, step)).
        references, values : ctypes arrays, optional
            Value references and values (fmi2GetReal, fmi2SetReal), shape (n,); the
            function keeps them alive.
        step : float, optional
            Communication step size [s] (fmi2DoStep).
        """
        if self._bind is None:
            return None
        n = 0 if references is None else len(references)
        return self._bind(self.component, call, references, n, values, step, (references, values))

    def _step_function(self, period: float):
        """``step(t) -> status``: fmi2DoStep(t, period), bound once where the binary can."""
        do_step, component = self.do_step_function, self.component_pointer
        if do_step is self._do_step_function:  # not replaced (the fault tests replace it)
            step = self.bound_call(BOUND_DO_STEP, step=period)
            if step is not None:
                return step
        return lambda t: do_step(component, t, period, 1)

    def stepper(self, inputs: list[tuple[str, ctypes.Array, ctypes.Array]], period: float, calls):
        """``set_and_step(t)``: set ``inputs`` (type, references, values) and
        ``fmi2DoStep(t, period)``, each call noted in ``calls`` first (as :meth:`reader`)."""
        component, name, do_step = self.component_pointer, self.name, self._step_function(period)
        step_label, step_error = (name, "fmi2DoStep"), self._step_error
        if len(inputs) <= 1 and all(fmi_type == "Real" for fmi_type, _, _ in inputs):
            # the loop of our FMUs: one fmi2SetReal and the step in one call
            n_inputs = len(inputs[0][1]) if inputs else 0
            set_real = self.bound_call(BOUND_SET_REAL, *inputs[0][1:]) if n_inputs else None
            if n_inputs and set_real is None:
                set_real = partial(
                    self.set_real_function, component, inputs[0][1], ctypes.c_size_t(n_inputs),
                    inputs[0][2],
                )  # fmt: skip
            set_label = (name, "fmi2SetReal")

            def set_and_step(t):
                if n_inputs:
                    calls.call = set_label
                    status = set_real()
                    if status > FMI2_WARNING:
                        raise FmuError(name, "fmi2SetReal", status, t)
                calls.call = step_label
                status = do_step(t)
                if status > FMI2_WARNING:
                    raise step_error(status, t)

            return set_and_step
        setters = tuple(
            (self._function(_FMI2_ACCESS[fmi_type][1]), _FMI2_ACCESS[fmi_type][1], references,
             ctypes.c_size_t(len(references)), values, (name, _FMI2_ACCESS[fmi_type][1]))
            for fmi_type, references, values in inputs
        )  # fmt: skip

        def set_all_and_step(t):
            for setter, call, references, size, values, label in setters:
                calls.call = label
                status = setter(component, references, size, values)
                if status > FMI2_WARNING:
                    raise FmuError(name, call, status, t)
            calls.call = step_label
            status = do_step(t)
            if status > FMI2_WARNING:
                raise step_error(status, t)

        return set_all_and_step

    def _step_error(self, status: int, t: float) -> Exception:
        """What a failed ``fmi2DoStep`` from ``t`` means: FmuTerminated for fmi2Discard
        with fmi2Terminated (the FMU asked to end), else FmuError.

        Not for a pythonfmu binary: it reports fmi2Terminated after every failed step, a
        Python exception included, so that there it tells no requested end apart.
        """
        if status == FMI2_DISCARD and not self.holds_gil:
            terminated, reached = ctypes.c_int(), ctypes.c_double(t)
            component = self.component_pointer
            if (
                self._function("fmi2GetBooleanStatus")(
                    component, _FMI2_TERMINATED, ctypes.byref(terminated)
                )
                <= FMI2_WARNING
                and terminated.value
            ):
                if (
                    self._function("fmi2GetRealStatus")(
                        component, _FMI2_LAST_SUCCESSFUL_TIME, ctypes.byref(reached)
                    )
                    > FMI2_WARNING
                ):
                    reached.value = t
                return FmuTerminated(self.name, "2.0", reached.value)
        return FmuError(self.name, "fmi2DoStep", status, t)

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

    def close(self) -> None:
        """terminate, freeInstance and give the extracted files back (errors ignored).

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
        _LOG_SINKS.pop(self._environment, None)
        EXTRACTIONS.give_back(self.path, self._unzip_dir)


#: fmi3DoStep(instance, communication point, step size, noSetFMUStatePriorToCurrentPoint,
#: *eventHandlingNeeded, *terminateSimulation, *earlyReturn, *lastSuccessfulTime)
_DO_STEP3 = ctypes.PYFUNCTYPE(
    ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool,
    ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
)  # fmt: skip


class Fmu3Instance(_FmuCalls):
    """One instantiated FMI 3.0 co-simulation FMU, with the calls of :class:`FmuInstance`.

    Fixed communication steps, scalar variables of every numeric type, Boolean and String
    parameters, String values.  Refused with :class:`UnsupportedFmuError`: FMUs without
    co-simulation, array, clock or Binary inputs and outputs, event mode.  The FMU's
    ``terminateSimulation`` ends the run as the FMU asked (:class:`FmuTerminated`).

    Parameters are those of :class:`FmuInstance`.
    """

    _GET_REALS = ("fmi3GetFloat64", "getFloat64")

    def __init__(
        self,
        path: Path | str,
        instance_name: str,
        log: Callable[[LogMessage], None] | None = None,
        model_description: ModelDescription | None = None,
    ):
        self._open(path, instance_name, log, model_description)
        self.fmu = FMU3Slave(
            guid=self.model_description.guid,
            unzipDirectory=self._unzip_dir,
            modelIdentifier=self.model_description.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        # one callback per instance: FMI 3.0's logMessage has no instance name and fmpy
        # needs no proxy for it (the message arrives formatted)
        self.fmu.instantiate(loggingOn=True, logMessage=self._on_log)
        self.component = self.fmu.component
        self._library = ctypes.PyDLL(self.fmu.dll._name)
        self.component_pointer = ctypes.c_void_p(self.component)
        self.do_step_function = _DO_STEP3(("fmi3DoStep", self._library))
        self._flags = [ctypes.c_bool() for _ in range(3)]
        self._last_time = ctypes.c_double()

    def _on_log(self, environment, status, category, message) -> None:
        if self._log is not None:
            self._log(
                LogMessage(
                    self.name,
                    int(status),
                    (category or b"").decode(errors="replace"),
                    (message or b"").decode(errors="replace"),
                )
            )

    @staticmethod
    def element_type(variable) -> type:
        """The ctypes element type of ``variable``'s values."""
        return _FMI3_CTYPES[variable.type]

    @staticmethod
    def _call_name(direction: str, fmi_type: str) -> str:
        return f"fmi3{direction}{'Int64' if fmi_type == 'Enumeration' else fmi_type}"

    def reader(
        self, fmi_type: str, references: ctypes.Array, values: ctypes.Array, calls,
        after: float = 0.0,
    ):  # fmt: skip
        """``read(t)``: the variables ``references`` of ``fmi_type`` into ``values``, the
        call noted in ``calls`` first; a failed call names the instant ``t + after``."""
        call = self._call_name("Get", fmi_type)
        get, component, name = self._function(call), self.component_pointer, self.name
        size = ctypes.c_size_t(len(references))
        label = (name, call)

        def read(t):
            calls.call = label
            status = get(component, references, size, values, size)
            if status > FMI2_WARNING:
                raise FmuError(name, call, status, t + after)

        return read

    def stepper(self, inputs: list[tuple[str, ctypes.Array, ctypes.Array]], period: float, calls):
        """``set_and_step(t)``: set ``inputs`` (type, references, values) and
        ``fmi3DoStep(t, period)``, each call noted in ``calls`` first."""
        component, name, do_step = self.component_pointer, self.name, self.do_step_function
        setters = tuple(
            (self._function(self._call_name("Set", fmi_type)), self._call_name("Set", fmi_type),
             references, ctypes.c_size_t(len(references)), values,
             (name, self._call_name("Set", fmi_type)))
            for fmi_type, references, values in inputs
        )  # fmt: skip
        step_label = (name, "fmi3DoStep")
        event, terminate, early = self._flags
        flags = (ctypes.byref(event), ctypes.byref(terminate), ctypes.byref(early))
        last_time = ctypes.byref(self._last_time)

        def set_and_step(t):
            for setter, call, references, size, values, label in setters:
                calls.call = label
                status = setter(component, references, size, values, size)
                if status > FMI2_WARNING:
                    raise FmuError(name, call, status, t)
            calls.call = step_label
            status = do_step(component, t, period, True, *flags, last_time)
            if terminate.value and status <= FMI2_DISCARD:
                raise FmuTerminated(name, "3.0", t + period)
            if status > FMI2_WARNING:
                raise FmuError(name, "fmi3DoStep", status, t)

        return set_and_step

    def set_start_values(self, values: dict[str, float | str | bool | int]) -> None:
        """Set parameters and start values by name (before initialisation)."""
        for name, value in values.items():
            variable = self.variables[name]
            fmi_type = "Int64" if variable.type == "Enumeration" else variable.type
            setter = getattr(self.fmu, f"set{fmi_type}")
            self._checked(f"fmi3Set{fmi_type} {name}", setter, [variable.valueReference], [value])

    def initialize(self, start_time: float, stop_time: float) -> None:
        """enterInitializationMode, exitInitializationMode (then in step mode)."""
        self._checked(
            "fmi3EnterInitializationMode",
            self.fmu.enterInitializationMode,
            startTime=start_time,
            stopTime=stop_time,
        )
        self._checked("fmi3ExitInitializationMode", self.fmu.exitInitializationMode)

    def close(self) -> None:
        """terminate, freeInstance and give the extracted files back (errors ignored)."""
        for call in (self.fmu.terminate, self.fmu.freeInstance):
            try:
                call()
            except Exception:  # noqa: BLE001 - an FMU that failed may refuse to terminate
                pass
        EXTRACTIONS.give_back(self.path, self._unzip_dir)


def check_supported(description: ModelDescription, path: Path) -> None:
    """UnsupportedFmuError unless ``description`` is a co-simulation FMU this master can
    run; the message names the FMU's path and the reason."""
    where = str(path)
    if description.fmiVersion not in ("2.0", "3.0"):
        raise UnsupportedFmuError(
            f"{where}: FMI {description.fmiVersion} (supported: FMI 2.0 and 3.0 co-simulation)"
        )
    if description.coSimulation is None:
        raise UnsupportedFmuError(f"{where}: {_interfaces(description)}")
    for variable in description.modelVariables:
        if variable.causality not in ("input", "output"):
            continue
        what = f"{where}: {variable.causality} {variable.name!r}"
        if variable.type == "Clock":
            raise UnsupportedFmuError(f"{what} is a Clock (FMI 3.0 clocks are not supported)")
        if getattr(variable, "dimensions", None):
            raise UnsupportedFmuError(f"{what} is an array (FMI 3.0 arrays are not supported)")
        if variable.type == "Binary":
            raise UnsupportedFmuError(f"{what} is a Binary (FMI 3.0 Binary is not supported)")
        if variable.type not in KINDS:
            raise UnsupportedFmuError(
                f"{what} of type {variable.type} (supported: {', '.join(sorted(set(KINDS)))})"
            )


def _interfaces(description: ModelDescription) -> str:
    """Why an FMU without co-simulation cannot run: the interfaces it has."""
    has = [
        name
        for name, interface in (
            ("model exchange", description.modelExchange),
            ("scheduled execution", getattr(description, "scheduledExecution", None)),
        )
        if interface is not None
    ]
    if not has:
        return "no co-simulation interface (none declared)"
    return f"no co-simulation interface ({' and '.join(has)} only)"


def reference_array(references: list[int]) -> ctypes.Array:
    """A ctypes ``fmi2ValueReference[]`` holding ``references``."""
    return (ReferenceArray * len(references))(*references)


def real_array(size: int) -> ctypes.Array:
    """A zeroed ctypes ``fmi2Real[size]``."""
    return (RealArray * size)()
