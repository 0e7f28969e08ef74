"""Fixed-step, multi-rate co-simulation master for FMI 2.0 and 3.0 co-simulation FMUs.

The algorithm, per macro step k from t_k to t_k + h:

1. every sampled instance (one given a period H = n h, e.g. the camera at 8 ms; n = 1
   too) due at t_k publishes the outputs of its previous ``doStep(t_k - H, H)``: they are
   valid from t_k on, never earlier;
2. at recording steps the outputs of all instances at t_k are stored (and checked for NaN
   and for the configured limits, e.g. a fallen pendulum);
3. Gauss-Seidel (default): the due instances in the system's order each take their inputs
   from the latest outputs, ``doStep(t_k, H)``, and (fast instances, those without a
   period) publish their outputs at once, so later instances in the order see them within
   the same macro step.
   Jacobi: every due instance takes its inputs from the outputs at t_k, all step, then all
   publish; a consumer placed after its producer in the Gauss-Seidel order therefore sees
   the producer's output one macro step later.

Everything the loop needs is resolved before it starts: value references and ctypes
arrays per instance, a copy plan per input, the FMI calls as closures over ready ctypes
arguments, and for each phase of the cycle of periods the list of due instances.  The loop
itself (:meth:`Session._steps`, one macro step in the order above) does no lookups by
name and no allocation beyond Python floats.  A :class:`Session` advances a run in pieces
(``advance_to(t)``), with the caller's inputs set between them; :meth:`Master.run` is one
piece.

The grid runs from the start time t_0 (t_k = t_0 + k h) to the stop time, which is always
the last recorded row (:mod:`pendulum3d.cosim.time_grid`).  An FMU that asks to end the
simulation (:class:`pendulum3d.cosim.fmi.FmuTerminated`) ends the run as a result: the
other due instances complete that macro step, the instant reached is recorded, and the
stop is ``fmu_terminated``.  String outputs are recorded beside the numbers.

Before that, every connection is checked (both ends exist, output to input, the same kind
of value (:data:`pendulum3d.cosim.fmi.KINDS`), the same declared unit), every input no
connection feeds is reported with the start value it keeps, and cycles of direct
feedthrough (:func:`algebraic_loops`, from the FMUs' declared output dependencies) are
reported and run with a one-macro-step delay, or refused.
"""

from __future__ import annotations

import ctypes
import math
import signal
import threading
import time as wall_clock
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from pendulum3d.cosim.fmi import (
    FMI2_WARNING,
    KINDS,
    NUMERIC_KINDS,
    Fmu3Instance,
    FmuError,
    FmuInstance,
    FmuTerminated,
    LogMessage,
    LogSummary,
    RealArray,
    ReferenceArray,
    check_supported,
    real_array,
    reference_array,
)
from pendulum3d.cosim.fmu_archive import model_description
from pendulum3d.cosim.signals import STOP_REASONS, StopFlag
from pendulum3d.cosim.signals import describe as describe_signal
from pendulum3d.cosim.time_grid import TOLERANCE, GridError, time_grid, whole_multiple
from pendulum3d.cosim.watchdog import CallRecord, Watchdog

ALGORITHMS = ("gauss-seidel", "jacobi")
#: What to do with a cycle of direct feedthrough: run it with a one-step delay on the
#: connection that closes it (reported), or refuse to run.
LOOP_POLICIES = ("delay", "refuse")
#: The kind of value the loop keeps in ``out_values`` and ``in_values`` (fmi2Real[]).
_FAST_KIND = "Float64"
#: Category of the master's own messages in :attr:`MasterResult.log`.
MASTER_CATEGORY = "cosim"


#: Rows the recorder holds before it hands them to its sink.
CHUNK_ROWS = 4096


class SystemDefinitionError(ValueError):
    """A system that cannot run as declared: a bad connection or a refused loop."""


@dataclass(frozen=True)
class Connection:
    """``source`` output feeds ``target`` input; both as ``"instance.variable"``."""

    source: str
    target: str

    def split(self) -> tuple[str, str, str, str]:
        source_instance, source_variable = self.source.split(".", 1)
        target_instance, target_variable = self.target.split(".", 1)
        return source_instance, source_variable, target_instance, target_variable


@dataclass
class InstanceSpec:
    """One FMU instance of the system.

    Attributes
    ----------
    name : str
        Instance name (``plant``, ``camera``, ...).
    path : Path
        The FMU archive.
    start_values : dict
        Parameters and start values set before initialisation, by variable name.
    period : float or None
        Communication period of this instance [s], a whole multiple of the master step:
        a sampled instance, whose outputs are valid from the end of its step on.  None: a
        fast instance, stepped every master step, whose outputs Gauss-Seidel passes on
        within the step.
    """

    name: str
    path: Path
    start_values: dict = field(default_factory=dict)
    period: float | None = None


@dataclass(frozen=True)
class Limit:
    """Stop the run when ``abs(column) > bound``; ``reason`` names what happened, ``kind``
    is the stop's kind (:attr:`StopInfo.kind`)."""

    column: str
    bound: float
    reason: str
    kind: str = "limit"


@dataclass(frozen=True)
class StopInfo:
    """Why and when a run ended early."""

    #: limit, nan, fmu_error, fmu_terminated, interrupted, aborted, terminated, hangup,
    #: fmu_timeout, output_error; deadline (a paced run, pendulum3d.cosim.realtime) or a
    #: Limit's own kind
    kind: str
    time: float
    message: str


class RowSink(Protocol):
    """Where the recorder hands its rows, a block at a time (files, metrics, plots).

    A sink that also records String outputs has ``open_text(names)`` and
    ``write_text(rows)`` (the rows of the same block, a tuple of str each); the master
    reports the String outputs a sink without them leaves out.
    """

    def open(self, names: list[str], rows: int) -> None:
        """Before the first block: the column names and how many rows a complete run has."""

    def write(self, block: np.ndarray) -> None:
        """The next rows, shape (n, len(names)); the array is reused after the call."""


class ColumnCollector:
    """A :class:`RowSink` that keeps every row in memory (:attr:`MasterResult.columns`),
    String outputs as arrays of str."""

    def __init__(self):
        self.names: list[str] = []
        self.blocks: list[np.ndarray] = []
        self.text_names: list[str] = []
        self.text_rows: list[tuple[str, ...]] = []

    def open(self, names: list[str], rows: int) -> None:
        self.names, self.blocks = list(names), []

    def write(self, block: np.ndarray) -> None:
        self.blocks.append(block.copy())

    def open_text(self, names: list[str]) -> None:
        self.text_names, self.text_rows = list(names), []

    def write_text(self, rows: list[tuple[str, ...]]) -> None:
        self.text_rows += rows

    def columns(self) -> dict[str, np.ndarray]:
        table = np.concatenate(self.blocks) if self.blocks else np.empty((0, len(self.names)))
        columns = {name: table[:, j].copy() for j, name in enumerate(self.names)}
        for j, name in enumerate(self.text_names):
            columns[name] = np.array([row[j] for row in self.text_rows], dtype=object)
        return columns


@dataclass
class MasterResult:
    """Recorded trajectories and run statistics.

    Attributes
    ----------
    columns : dict
        ``"time"`` and ``"instance.variable"`` -> 1-D array, one entry per recorded instant;
        empty when the rows went to a sink of the caller's.
    stop : StopInfo or None
        Set when the run ended before the stop time.
    wall_time_s : float
        Wall time of the simulation loop (initialisation and recording files excluded).
    simulated_time_s : float
        Time actually simulated.
    steps : int
        Macro steps taken.
    profile : dict or None
        With ``profile=True``: seconds spent inside each instance's FMI calls and in the
        master (the rest of the loop).
    log : LogSummary
        What the FMUs logged: counts, first and last message per instance and status.
    rows : int
        Rows recorded.
    """

    columns: dict[str, np.ndarray]
    stop: StopInfo | None
    wall_time_s: float
    simulated_time_s: float
    steps: int
    profile: dict[str, float] | None = None
    log: LogSummary = field(default_factory=LogSummary)
    rows: int = 0


class StopSimulation(Exception):  # noqa: N818 - a stop, not an error
    """Raised inside the loop to end the run cleanly."""

    def __init__(self, info: StopInfo):
        super().__init__(info.message)
        self.info = info


class _Instance:
    """One instance as the loop uses it: its arrays and its prepared FMI calls.

    Attributes
    ----------
    name : str
    fmu : FmuInstance
    every : int
        Communication period in macro steps.
    sampled : bool
        Whether it was given a period: it publishes the outputs of a step when its next
        step is due; else a fast instance (``every`` 1), which publishes them at once.
    outputs : list of str
        Its outputs of numeric kinds in declared order (the recorded columns).
    text_outputs : list of str
        Its String outputs (recorded as text).
    connected : list of str
        The outputs some connection reads: a fast instance reads only these after each
        step, the rest only before a recording instant.
    inputs : list of str
        Its connected inputs.
    copy_plan : list of (int, ctypes array, int)
        Per Real input: its index in ``in_values``, the source's ``out_values``, the index
        there.
    typed_plan : list of (ctypes array, int, ctypes array, int)
        Per input of another kind (Integer, Boolean, ...): its array and index, the
        source's array of that type and the index there.
    output_order : list of str
        The connected Real outputs, the other Real outputs, then the outputs of other
        kinds: the layout of ``out_values`` (what is recorded).
    out_values, in_values : ctypes arrays of fmi2Real
        The latest outputs read (those of other kinds mirrored as floats) and the Real
        inputs to set.
    typed_outputs, typed_inputs : list of tuple
        Per FMI type of another kind: (type, names, references, values, positions in
        ``out_values``; None for String values, which stay in ``values``).
    input_slots, output_slots : dict
        Variable name -> (array, index) where the loop keeps its value.
    publish : callable
        ``publish(t)``: read the outputs that are valid from ``t`` on into ``out_values``
        (all of them for a sampled instance, the connected ones for a fast instance).
    read_unconnected : callable or None
        ``read_unconnected(t)``: the fast instance's other outputs, for recording.
    copy_inputs : callable
        ``copy_inputs()``: fill the input arrays from the sources' output arrays.
    set_and_step : callable
        ``set_and_step(t)``: set the inputs (``fmi2SetReal``, ...; ``fmi3SetFloat64``, ...)
        and ``doStep(t, period)``.
    """

    __slots__ = (
        "name", "fmu", "every", "sampled", "outputs", "text_outputs", "connected", "inputs",
        "copy_plan",
        "typed_plan", "output_order", "out_values", "in_values", "typed_outputs", "typed_inputs",
        "input_slots", "output_slots", "publish", "read_unconnected", "_read_everything",
        "copy_inputs", "set_and_step", "calls",
    )  # fmt: skip

    def __init__(self, spec: InstanceSpec, fmu: FmuInstance, every: int):
        self.name, self.fmu, self.every = spec.name, fmu, every
        self.sampled = spec.period is not None
        declared = [v for v in fmu.model_description.modelVariables if v.causality == "output"]
        self.outputs = [v.name for v in declared if KINDS.get(v.type) in NUMERIC_KINDS]
        self.text_outputs = [v.name for v in declared if v.type == "String"]
        self.connected: list[str] = []
        self.inputs: list[str] = []
        self.copy_plan: list[tuple[int, ctypes.Array, int]] = []
        self.typed_plan: list[tuple[ctypes.Array, int, ctypes.Array, int]] = []

    def kind(self, variable: str) -> str:
        """The kind of value (:data:`pendulum3d.cosim.fmi.KINDS`) of ``variable``."""
        return KINDS[self.fmu.variables[variable].type]

    def prepare(self, step: float, calls: CallRecord) -> None:
        """Lay out the arrays and build the FMI calls, once ``connected`` and ``inputs``
        are known (the copy plan, which needs every source's layout, comes after); each
        call notes itself in ``calls``.

        Real (Float64) values live in ``out_values`` and ``in_values``; values of other
        kinds in arrays of their own type per FMI type (``typed_outputs``,
        ``typed_inputs``), mirrored into ``out_values`` for recording.
        """
        self.calls = calls
        fmu = self.fmu
        fast = [n for n in self.outputs if self.kind(n) == _FAST_KIND]
        connected = [n for n in self.connected if self.kind(n) == _FAST_KIND]
        typed = [n for n in self.outputs if self.kind(n) != _FAST_KIND]
        self.output_order = connected + [n for n in fast if n not in connected] + typed
        self.out_values = real_array(len(self.output_order))
        self.typed_outputs = self._typed_arrays(typed, len(fast))
        self.typed_outputs += self._typed_arrays(self.text_outputs, None)
        fast_inputs = [n for n in self.inputs if self.kind(n) == _FAST_KIND]
        self.in_values = real_array(len(fast_inputs))
        self.typed_inputs = self._typed_arrays(
            [n for n in self.inputs if self.kind(n) != _FAST_KIND], 0
        )
        self.input_slots = {name: (self.in_values, i) for i, name in enumerate(fast_inputs)}
        self.output_slots = {name: (self.out_values, i) for i, name in enumerate(self.output_order)}
        for arrays in (self.typed_inputs, self.typed_outputs):
            for _, names, _, values, _ in arrays:
                slots = self.input_slots if arrays is self.typed_inputs else self.output_slots
                slots.update({name: (values, i) for i, name in enumerate(names)})
        n_connected, n_fast = len(connected), len(fast)
        typed_read = self._typed_reader()
        if self.sampled:
            self.publish = self._with_typed(self._reader(0, n_fast), typed_read)
            self.read_unconnected = None
        else:  # publish(t) follows the step from t: the values are those of t + step
            self.publish = self._with_typed(
                self._reader(0, n_connected, step), self._typed_reader(step)
            )
            has_more = n_connected < n_fast
            self.read_unconnected = self._reader(n_connected, n_fast) if has_more else None
        self._read_everything = self._with_typed(self._reader(0, n_fast), typed_read)
        inputs = [
            (fmi_type, references, values)
            for fmi_type, names, references, values, _ in (
                (self._fast_type(), fast_inputs,
                 reference_array([fmu.value_reference(n) for n in fast_inputs]),
                 self.in_values, None),
                *self.typed_inputs,
            )
            if names
        ]  # fmt: skip
        self.set_and_step = fmu.stepper(inputs, self.every * step, calls)

    def _fast_type(self) -> str:
        return "Float64" if self.fmu.model_description.fmiVersion == "3.0" else "Real"

    def _typed_arrays(self, names: list[str], first: int | None) -> list[tuple]:
        """Per FMI type of ``names``: (type, names, references, values, out_values index
        of each name, from ``first``; None: not mirrored, String values)."""
        groups: dict[str, list[str]] = {}
        for name in names:
            groups.setdefault(self.fmu.variables[name].type, []).append(name)
        arrays, position = [], first
        for fmi_type, members in groups.items():
            element = self.fmu.element_type(self.fmu.variables[members[0]])
            references = reference_array([self.fmu.value_reference(n) for n in members])
            positions = None
            if first is not None:
                positions = list(range(position, position + len(members)))
                position += len(members)
            arrays.append((fmi_type, members, references, (element * len(members))(), positions))
        return arrays

    def _typed_reader(self, after: float = 0.0):
        """``read(t)`` of the outputs of other kinds, mirrored into ``out_values``; None
        when there are none (our FMUs).  String values are copied out of the FMU's memory
        at once (FMI: valid until the next call), into the arrays the slots name.  The
        values are those of ``t + after`` [s] (:meth:`FmuInstance.reader`)."""
        if not self.typed_outputs:
            return None
        out_values = self.out_values
        parts, texts = [], []
        for fmi_type, _, references, values, positions in self.typed_outputs:
            if positions is None:
                raw = (type(values)._type_ * len(values))()
                read = self.fmu.reader(fmi_type, references, raw, self.calls, after)
                parts.append((read, raw, ()))
                texts.append((raw, values, range(len(values))))
            else:
                read = self.fmu.reader(fmi_type, references, values, self.calls, after)
                parts.append((read, values, tuple(enumerate(positions))))

        def read_typed(t):
            for read, values, mirror in parts:
                read(t)
                for j, position in mirror:
                    out_values[position] = values[j]
            for raw, kept, indices in texts:
                for j in indices:
                    kept[j] = raw[j]  # bytes, held by ``kept``

        return read_typed

    @staticmethod
    def _with_typed(read_fast, read_typed):
        """``read_fast`` alone (the loop of our FMUs) or followed by ``read_typed``."""
        if read_typed is None:
            return read_fast

        def read(t):
            read_fast(t)
            read_typed(t)

        return read

    def read_all(self, t: float) -> None:
        """Read every output (before the loop: the values after initialisation)."""
        self._read_everything(t)

    # The calls below are closures over ready ctypes arguments and local names: they run
    # up to four times per instance and macro step, where attribute lookups would add up.
    def _reader(self, first: int, last: int, after: float = 0.0):
        """``read(t)``: Real outputs ``first:last`` of ``output_order`` into ``out_values``,
        the values of ``t + after`` [s]."""
        all_references = reference_array([self.fmu.value_reference(n) for n in self.output_order])
        references = (ReferenceArray * (last - first)).from_buffer_copy(
            all_references, first * ctypes.sizeof(ReferenceArray)
        )
        values = (RealArray * (last - first)).from_buffer(
            self.out_values, first * ctypes.sizeof(RealArray)
        )
        return self.fmu.reader(self._fast_type(), references, values, self.calls, after)

    def copier(self):
        """``copy_inputs()`` following the complete ``copy_plan`` (and ``typed_plan``)."""
        plan, in_values = tuple(self.copy_plan), self.in_values
        typed_plan = tuple(self.typed_plan)

        def copy_inputs():
            for target_index, source_values, source_index in plan:
                in_values[target_index] = source_values[source_index]

        if not typed_plan:
            return copy_inputs

        def copy_all_inputs():
            copy_inputs()
            for target_values, target_index, source_values, source_index in typed_plan:
                target_values[target_index] = source_values[source_index]

        return copy_all_inputs

    def time_calls(self, timers: dict[str, float]) -> None:
        """Add the wall time of this instance's FMI calls to ``timers[name]`` (profiling)."""
        self.publish = timed(self.publish, timers, self.name)
        self.set_and_step = timed(self.set_and_step, timers, self.name)


class _Recorder:
    """The recorded rows: every output of every instance at each recording instant.

    Rows collect in a buffer of ``chunk_rows`` and go to the sink a block at a time
    (columns in each instance's declared order), so memory does not grow with the run;
    String outputs as tuples of str beside them.  Also the place where a run is stopped
    for a non-finite value or a broken limit.
    """

    def __init__(
        self,
        instances: list[_Instance],
        chunk_rows: int,
        limits: Sequence[Limit],
        sink: RowSink,
        rows: int,
    ):
        self.names = ["time"]
        self.slices = []
        for instance in instances:
            first = len(self.names)
            self.names += [f"{instance.name}.{n}" for n in instance.output_order]
            view = np.frombuffer(instance.out_values, dtype=np.float64)
            self.slices.append((first, len(self.names), view))
        self.rows = np.full((chunk_rows, len(self.names)), np.nan)
        self.count = 0  # rows in the buffer
        self.handed = 0  # rows given to the sink
        self.sink_seconds = 0.0  # wall time inside the sink
        self.limits = [(self.names.index(limit.column), limit) for limit in limits]
        self.unconnected_reads = [
            i.read_unconnected for i in instances if i.read_unconnected is not None
        ]
        index = {name: j for j, name in enumerate(self.names)}
        self.ordered = ["time"] + [f"{i.name}.{o}" for i in instances for o in i.outputs]
        self.order = np.array([index[name] for name in self.ordered], dtype=np.intp)
        self.block = np.empty_like(self.rows)
        self.text_names = [
            f"{instance.name}.{name}"
            for instance in instances
            for _, names, _, _, positions in instance.typed_outputs
            if positions is None
            for name in names
        ]
        self.text_slots = tuple(
            (values, j)
            for instance in instances
            for _, names, _, values, positions in instance.typed_outputs
            if positions is None
            for j in range(len(names))
        )
        self.text_rows: list[tuple[str, ...]] = []
        self.text_sink = None
        if self.text_names and hasattr(sink, "write_text"):
            sink.open_text(self.text_names)
            self.text_sink = sink.write_text
        #: Held while a row is stored or rows go to the sink: the watchdog of a stuck run
        #: takes it for good before it writes what was recorded.
        self.lock = threading.Lock()
        self.sink = sink
        self.calls: CallRecord | None = None
        sink.open(self.ordered, rows)

    def record(self, t: float) -> None:
        """Store the outputs at ``t``; StopSimulation on NaN or a broken limit."""
        for read in self.unconnected_reads:
            read(t)
        with self.lock:
            values = self.rows[self.count]
            values[0] = t
            for first, last, view in self.slices:
                values[first:last] = view
            if self.text_sink is not None:
                texts = (array[j] or b"" for array, j in self.text_slots)
                self.text_rows.append(tuple(text.decode(errors="replace") for text in texts))
            self.count += 1
            if self.count == len(self.rows):
                self._flush()
        if not np.isfinite(values).all():
            bad = [self.names[j] for j in np.flatnonzero(~np.isfinite(values))]
            raise StopSimulation(
                StopInfo("nan", t, f"non-finite value in {', '.join(bad)} at t = {t:.6g} s")
            )
        for column, limit in self.limits:
            if abs(values[column]) > limit.bound:
                raise StopSimulation(
                    StopInfo(
                        limit.kind,
                        t,
                        f"{limit.reason} at t = {t:.3f} s (|{limit.column}| > {limit.bound:.6g})",
                    )
                )

    def flush(self) -> None:
        """Hand the buffered rows to the sink."""
        with self.lock:
            self._flush()

    def _flush(self) -> None:
        if not self.count:
            return
        if self.calls is not None:
            self.calls.call = None  # no FMU call while the sink writes
        began = wall_clock.perf_counter()
        block = self.block[: self.count]
        np.take(self.rows[: self.count], self.order, axis=1, out=block)
        self.sink.write(block)
        if self.text_sink is not None:
            self.text_sink(self.text_rows)
            self.text_rows = []
        self.handed += self.count
        self.count = 0
        self.sink_seconds += wall_clock.perf_counter() - began


class Master:
    """Co-simulate a system of FMU instances at a fixed macro step.

    Parameters
    ----------
    instances : sequence of InstanceSpec
        In Gauss-Seidel order.
    connections : sequence of Connection
    step : float
        Macro step h [s]; every instance period must be a whole multiple of it.
    algorithm : {"gauss-seidel", "jacobi"}
    output_interval : float
        Recording interval [s], a whole multiple of ``step``.
    limits : sequence of Limit
        Checked at every recording instant.
    log : callable, optional
        Receives FMU log messages as they arrive (those of status warning or worse are
        also kept in :attr:`MasterResult.log`), and the master's own reports (category
        ``cosim``): unconnected inputs, algebraic loops.
    algebraic_loops : {"delay", "refuse"}
        A cycle of direct feedthrough runs with a one-macro-step delay on the connection
        that closes it, reported (``delay``), or :class:`SystemDefinitionError`.
    chunk_rows : int
        Rows the recorder buffers before it hands them to the sink.
    call_timeout : float, optional
        Wall-clock limit of one FMI call in the loop [s]: a call that takes longer ends
        the run as a second Ctrl-C does (what was recorded is handed to ``on_abort`` of
        :meth:`run`, then the process exits with code 1): a call that never returns
        cannot be taken back.
    external : sequence of str
        ``instance.variable`` ports of the caller of a :class:`Session`: inputs it sets
        between pieces (fed by no connection) and outputs of fast instances it reads
        there (read after every step, as connected outputs are).
    """

    def __init__(
        self,
        instances: Sequence[InstanceSpec],
        connections: Sequence[Connection],
        step: float,
        algorithm: str = "gauss-seidel",
        output_interval: float = 0.01,
        limits: Sequence[Limit] = (),
        log: Callable[[LogMessage], None] | None = None,
        algebraic_loops: str = "delay",
        chunk_rows: int = CHUNK_ROWS,
        call_timeout: float | None = None,
        external: Sequence[str] = (),
    ):
        if algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm {algorithm!r}: allowed {', '.join(ALGORITHMS)}")
        if algebraic_loops not in LOOP_POLICIES:
            raise ValueError(
                f"algebraic_loops {algebraic_loops!r}: allowed {', '.join(LOOP_POLICIES)}"
            )
        self.algebraic_loops = algebraic_loops
        self.specs = list(instances)
        self.connections = list(connections)
        self.step = step
        self.algorithm = algorithm
        self.output_interval = output_interval
        self.record_every = _multiple(output_interval, step, "output_interval")
        self.limits = list(limits)
        self.chunk_rows = int(chunk_rows)
        self.call_timeout = call_timeout
        self.external = list(external)
        self._log_sink = log
        self._log = LogSummary()

    # -- public ----------------------------------------------------------------------------
    def run(
        self,
        stop_time: float,
        start_time: float = 0.0,
        progress: Callable[[float], None] | None = None,
        profile: bool = False,
        sink: RowSink | None = None,
        on_abort: Callable[[MasterResult], int] | None = None,
        pace: Callable[[Callable], Callable] | None = None,
    ) -> MasterResult:
        """Instantiate, initialise, simulate from ``start_time`` to ``stop_time`` [s] and
        free every instance: one :class:`Session` advanced to the stop time in one piece,
        watched (Ctrl-C, SIGTERM, SIGHUP, ``call_timeout``).

        Parameters
        ----------
        stop_time, start_time : float
            The first and last recorded instants; ``stop_time - start_time`` a whole
            multiple of the step (:func:`pendulum3d.cosim.time_grid.time_grid`, GridError
            otherwise).
        progress : callable, optional
            Called with the simulated time about every simulated second.
        profile : bool
            Time each instance's FMI calls separately (adds a little overhead).
        sink : RowSink, optional
            Receives the recorded rows a block at a time; by default they are kept in
            :attr:`MasterResult.columns`.
        on_abort : callable, optional
            Called by the watchdog thread when the run must end at once, also inside an
            FMU call (a second Ctrl-C, SIGTERM, SIGHUP, ``call_timeout``), after the
            recorded rows went to ``sink``:
            ``on_abort(result)`` writes what it needs and returns the exit code of the
            process, which then ends at once (the stuck call cannot be taken back).
        pace : callable, optional
            The per-step hook: ``pace(advance)`` returns the function that steps the due
            instances of each macro step, ``stepped(due, t)``, called once per step after
            the step's publishing and recording, which must call ``advance(due, t)``
            (:class:`pendulum3d.cosim.realtime.Pacer` waits there for the step's
            deadline); it may raise :class:`StopSimulation`.  None: the loop as it is.
        """
        with self.session(stop_time, start_time, progress, profile, sink, pace) as session:
            with session.watched(on_abort):
                session.advance_to(stop_time)
            return session.result()

    def session(
        self,
        stop_time: float,
        start_time: float = 0.0,
        progress: Callable[[float], None] | None = None,
        profile: bool = False,
        sink: RowSink | None = None,
        pace: Callable[[Callable], Callable] | None = None,
    ) -> Session:
        """Instantiate and initialise every instance: a run at ``start_time`` that the
        caller advances in pieces (:meth:`Session.advance_to`); the parameters are those
        of :meth:`run`.  Use it as a context manager, which frees the instances."""
        return Session(self, stop_time, start_time, progress, profile, sink, pace)

    # -- preparation ---------------------------------------------------------------------------
    def _open(self, spec: InstanceSpec):
        """Instantiate ``spec``'s FMU, FMI 2.0 or 3.0 (UnsupportedFmuError otherwise)."""
        description = model_description(spec.path)
        check_supported(description, Path(spec.path))
        instance_class = Fmu3Instance if description.fmiVersion == "3.0" else FmuInstance
        return instance_class(spec.path, spec.name, self._on_log, description)

    def _on_log(self, message: LogMessage) -> None:
        self._log.add(message)
        if self._log_sink is not None:
            self._log_sink(message)

    def _connect(self, by_name: dict[str, _Instance], calls: CallRecord) -> None:
        """Check every connection, lay out each instance's arrays and its copy plan."""
        for connection in self.connections:
            check_connection(connection, {name: i.fmu for name, i in by_name.items()})
            source_name, source_variable, target_name, target_variable = connection.split()
            source = by_name[source_name]
            if source_variable not in source.connected:
                source.connected.append(source_variable)
            by_name[target_name].inputs.append(target_variable)
        self._expose(by_name)
        for instance in by_name.values():
            instance.prepare(self.step, calls)
        for connection in self.connections:
            source_name, source_variable, target_name, target_variable = connection.split()
            source, target = by_name[source_name], by_name[target_name]
            target_values, target_index = target.input_slots[target_variable]
            source_values, source_index = source.output_slots[source_variable]
            if target_values is target.in_values:
                target.copy_plan.append((target_index, source_values, source_index))
            else:
                target.typed_plan.append((target_values, target_index, source_values, source_index))
        for instance in by_name.values():
            instance.copy_inputs = instance.copier()

    def _expose(self, by_name: dict[str, _Instance]) -> None:
        """The ``external`` ports: inputs set by the caller, outputs it reads."""
        fed = {connection.target for connection in self.connections}
        for port in self.external:
            name, _, variable = port.partition(".")
            declared = by_name[name].fmu.variables.get(variable) if name in by_name else None
            if declared is None or declared.causality not in ("input", "output"):
                raise SystemDefinitionError(f"external {port!r}: no input or output of the system")
            if declared.causality == "output":
                if variable not in by_name[name].connected:
                    by_name[name].connected.append(variable)
            elif port in fed:
                raise SystemDefinitionError(f"external {port!r}: a connection feeds that input")
            else:
                by_name[name].inputs.append(variable)

    def _report_unconnected(self, instances: list[_Instance]) -> None:
        """A message per input that no connection feeds, with the start value it keeps."""
        for instance in instances:
            spec = next(s for s in self.specs if s.name == instance.name)
            for variable in instance.fmu.model_description.modelVariables:
                if variable.causality != "input" or variable.name in instance.inputs:
                    continue
                value = spec.start_values.get(variable.name, variable.start)
                self._on_log(
                    LogMessage(
                        instance.name, FMI2_WARNING, MASTER_CATEGORY,
                        f"input {variable.name!r} is not connected: it keeps its start value "
                        f"{value}",
                    )
                )  # fmt: skip

    def _handle_loops(self, instances: list[_Instance]) -> None:
        """Report the cycles of direct feedthrough; refuse them if so configured."""
        order = [i.name for i in instances]
        fmus = {i.name: i.fmu for i in instances}
        for loop in algebraic_loops(fmus, self.connections):
            text = describe_loop(loop, order, self.algorithm, self.connections)
            if self.algebraic_loops == "refuse":
                raise SystemDefinitionError(f"{text}; refused (algebraic_loops: refuse)")
            self._on_log(LogMessage(loop[0].split(".")[0], FMI2_WARNING, MASTER_CATEGORY, text))

    # -- the loop (Session) ----------------------------------------------------------------------
    def _end_as_requested(
        self, ended: FmuTerminated, t: float, due: list, entries: tuple, publishing: tuple, record
    ) -> StopInfo:
        """An FMU asked to end in the macro step from ``t``: the other due instances
        complete that step (in the order of the algorithm), the outputs at the instant the
        FMU reached are recorded, and the run stops there as a result (``fmu_terminated``).
        """
        position = [i.name for i in due].index(ended.instance)
        message = f"{ended}: the run ends there as the FMU asked"
        own_publish = entries[position][2]
        try:
            if self.algorithm == "gauss-seidel":
                if own_publish is not None:
                    own_publish(ended.time)
                self._gauss_seidel(entries[position + 1 :], t)
            else:
                for copy_inputs, set_and_step, _ in entries[position + 1 :]:
                    if copy_inputs is not None:
                        copy_inputs()
                    set_and_step(t)
                for k, (_, _, publish) in enumerate(entries):
                    if publish is not None:
                        publish(ended.time if k == position else t)
            for publish in publishing:
                publish(ended.time)
            self._calls.time = ended.time
            record(ended.time)
        except StopSimulation as stopped:
            return stopped.info
        except (FmuError, FmuTerminated) as error:  # another FMU within the same step
            message += f"; then {error}"
        return StopInfo("fmu_terminated", ended.time, message)

    @staticmethod
    def _gauss_seidel(due: tuple, t: float) -> None:
        """Each due instance in order takes the latest outputs, steps, and (if fast)
        publishes at once, for the instances after it in the same macro step."""
        for copy_inputs, set_and_step, publish in due:
            if copy_inputs is not None:
                copy_inputs()
            set_and_step(t)
            if publish is not None:
                publish(t)

    @staticmethod
    def _jacobi(due: tuple, t: float) -> None:
        """Every due instance takes the outputs at t and steps; then the fast ones publish."""
        for copy_inputs, set_and_step, _ in due:
            if copy_inputs is not None:
                copy_inputs()
            set_and_step(t)
        for _, _, publish in due:
            if publish is not None:
                publish(t)

    def _last_error_text(self, instance_name: str) -> str:
        message = self._log.last_problem.get(instance_name)
        if message is None or message.category == MASTER_CATEGORY or not message.text.strip():
            return ""  # the master's own reports (unconnected inputs, loops) explain no error
        return message.text.strip().splitlines()[-1]


class _Unwatched:
    """The stop flag of a session outside :meth:`Session.watched`: none is installed,
    Ctrl-C arrives as KeyboardInterrupt wherever the process is."""

    requested = False
    reason = STOP_REASONS[signal.SIGINT]

    @staticmethod
    def describe() -> str:
        return describe_signal(signal.SIGINT)


class Session:
    """A run of a :class:`Master` advanced in pieces (:meth:`Master.session`).

    :meth:`advance_to` runs the macro steps from the instant reached up to the next one
    through :meth:`_steps`, the master's one loop (:meth:`Master.run` is a single piece):
    the instants, the calls and their order do not depend on how a run is cut, so a run
    advanced in pieces of 8 ms equals one advanced in a single piece to the last bit.
    Between pieces the caller reads outputs and sets the master's ``external`` inputs
    (:meth:`value`, :meth:`set_input`, :meth:`slot`).  After a piece the sampled instances
    due at its end have published there (read again, unchanged, by the next piece).

    Attributes
    ----------
    stop : StopInfo or None
        Why the run ended before its stop time (then :meth:`advance_to` does nothing).
    done : bool
        The run ended: at its stop time or at ``stop``.
    """

    def __init__(self, master: Master, stop_time, start_time, progress, profile, sink, pace):
        self.master = master
        self.start_time, self.stop_time, self.step = start_time, stop_time, master.step
        self.n_steps = time_grid(start_time, stop_time, master.step, master.output_interval).steps
        self.progress, self.profile = progress, profile
        self.instances: list[_Instance] = []
        self.k = 0  # macro steps taken
        self.stop: StopInfo | None = None
        self.done = False
        self._interrupt = _Unwatched()
        self._loop_seconds = 0.0  # wall time inside the pieces
        self._piece_began = wall_clock.perf_counter()
        try:
            for spec in master.specs:
                fmu = master._open(spec)
                every = 1 if spec.period is None else _multiple(spec.period, self.step, spec.name)
                self.instances.append(_Instance(spec, fmu, every))
            master._calls = CallRecord(start_time)
            by_name = {instance.name: instance for instance in self.instances}
            master._connect(by_name, master._calls)
            master._handle_loops(self.instances)
            master._report_unconnected(self.instances)
            for instance, spec in zip(self.instances, master.specs, strict=True):
                try:
                    instance.fmu.set_start_values(spec.start_values)
                    instance.fmu.initialize(start_time, stop_time)
                except FmuError as error:  # the run cannot begin: nothing to keep
                    why = master._last_error_text(error.instance)
                    name, call, status = error.instance, error.call, error.status
                    raise FmuError(name, call, status, start_time, why) from None
            self._prepare(sink, pace)
        except BaseException:
            self.close()
            raise

    def _prepare(self, sink: RowSink | None, pace) -> None:
        """The recorder and, per phase of the cycle of periods, what is due as callables."""
        master, instances, start_time = self.master, self.instances, self.start_time
        record_every, n_steps = master.record_every, self.n_steps
        rows = n_steps // record_every + 1 + (n_steps % record_every != 0)  # and the end
        self.collector = ColumnCollector() if sink is None else None
        recorder = _Recorder(
            instances, master.chunk_rows, master.limits, sink or self.collector, rows
        )
        self.recorder = recorder
        self.calls = recorder.calls = master._calls
        self.timers = {instance.name: 0.0 for instance in instances}
        for instance in instances:
            instance.read_all(start_time)  # the outputs after initialisation, valid at t0
            if self.profile:
                instance.time_calls(self.timers)
        # What is due in each phase of the cycle of periods, as ready callables (the loop
        # runs 1000 times per simulated second, where attribute lookups would add up):
        # the sampled instances' publishing, whether to record, and per due instance in order
        # (copy_inputs or None without inputs, set_and_step, publish or None if sampled).
        self.cycle = math.lcm(record_every, *(instance.every for instance in instances))
        self.due = [[i for i in instances if phase % i.every == 0] for phase in range(self.cycle)]
        self.publishing = [
            tuple(i.publish for i in phase_due if i.sampled) for phase_due in self.due
        ]
        self.recording = [phase % record_every == 0 for phase in range(self.cycle)]
        self.stepping = [
            tuple(
                (
                    i.copy_inputs if i.copy_plan or i.typed_plan else None,
                    i.set_and_step,
                    None if i.sampled else i.publish,
                )
                for i in phase_due
            )
            for phase_due in self.due
        ]
        advance = master._gauss_seidel if master.algorithm == "gauss-seidel" else master._jacobi
        if pace is not None:  # wrapped once here: the loop is the same either way
            advance = pace(advance)
        self.advance = advance
        self.chunk = max(1, round(1.0 / self.step))  # progress about once per simulated second
        if recorder.text_names and recorder.text_sink is None:
            master._on_log(
                LogMessage(
                    instances[0].name, FMI2_WARNING, MASTER_CATEGORY,
                    f"String outputs not recorded here: {', '.join(recorder.text_names)}",
                )
            )  # fmt: skip
        self.slots = {
            f"{instance.name}.{name}": slot
            for instance in instances
            for name, slot in (*instance.output_slots.items(), *instance.input_slots.items())
        }
        self.external = set(master.external)

    # -- between pieces ------------------------------------------------------------------
    @property
    def time(self) -> float:
        """The instant reached [s]."""
        return self.start_time + self.k * self.step

    def slot(self, name: str) -> tuple[ctypes.Array, int]:
        """Where the loop keeps ``instance.variable``: ``(array, index)``.

        An output's latest value read (a fast instance's after every step only if a
        connection or the master's ``external`` reads it), or an input's value set at the
        next step; resolved once, read or written between pieces without a lookup.
        KeyError for a name the system does not connect.
        """
        if name not in self.slots:
            raise KeyError(f"{name!r}: not a connected or external variable of this system")
        return self.slots[name]

    def value(self, name: str) -> float:
        """The latest value of ``instance.variable`` (:meth:`slot`)."""
        array, index = self.slot(name)
        return array[index]

    def set_input(self, name: str, value: float) -> None:
        """Set one of the master's ``external`` inputs for the steps that follow."""
        if name not in self.external:
            raise KeyError(f"{name!r}: not an external input ({', '.join(sorted(self.external))})")
        array, index = self.slots[name]
        array[index] = value

    def advance_to(self, t: float) -> StopInfo | None:
        """Run the macro steps up to the instant ``t`` [s], a point of the grid between
        the instant reached and the stop time; at the stop time the last row is recorded.

        Returns
        -------
        StopInfo or None
            Why the run ended early, at once or before (None: it goes on, or ended at its
            stop time).
        """
        k_end = round((t - self.start_time) / self.step)
        on_grid = abs(self.start_time + k_end * self.step - t) <= TOLERANCE * self.step
        if not (on_grid and self.k <= k_end <= self.n_steps):
            raise GridError(
                f"advance_to({t!r}): not a point of the grid of the step {self.step!r} s from "
                f"the instant reached, {self.time!r} s, to the stop time {self.stop_time!r} s"
            )
        if self.done:
            return self.stop
        self._piece_began = began = wall_clock.perf_counter()
        try:
            self._steps(k_end)
            t_end = self.start_time + k_end * self.step  # the last instant, on the interval or not
            self.calls.time = t_end
            for publish in self.publishing[k_end % self.cycle]:
                publish(t_end)
            if k_end == self.n_steps:
                self.done = True
                self.recorder.record(t_end)
        except StopSimulation as stopped:
            self.stop = stopped.info
        except FmuTerminated as ended:
            k = self.k
            self.k = k + 1
            self.stop = self.master._end_as_requested(
                ended, self.start_time + k * self.step, self.due[k % self.cycle],
                self.stepping[k % self.cycle], self.publishing[(k + 1) % self.cycle],
                self.recorder.record,
            )  # fmt: skip
        except FmuError as error:
            detail = self.master._last_error_text(error.instance)
            message = str(error) + (f": {detail}" if detail else "")
            self.stop = StopInfo(
                "fmu_error", error.time if error.time is not None else 0.0, message
            )
        except KeyboardInterrupt:
            t_stop = self.time
            message = f"{self._interrupt.describe()} at t = {t_stop:.3f} s"
            self.stop = StopInfo(self._interrupt.reason, t_stop, message)
        except OSError as error:  # the sink could not write (a full disk)
            self.stop = StopInfo(
                "output_error", self.calls.time, f"writing the results failed at t = "
                f"{self.calls.time:.3f} s: {error}",
            )  # fmt: skip
        finally:
            self._loop_seconds += wall_clock.perf_counter() - began
        self.done = self.done or self.stop is not None
        return self.stop

    def _steps(self, k_end: int) -> None:
        """Macro steps ``self.k`` to ``k_end - 1`` in the order of the module's algorithm;
        the stop flag is checked and the progress reported every ``chunk`` steps."""
        h, start_time, calls, cycle = self.step, self.start_time, self.calls, self.cycle
        publishing, recording, stepping = self.publishing, self.recording, self.stepping
        advance, record, chunk = self.advance, self.recorder.record, self.chunk
        interrupt, progress = self._interrupt, self.progress
        steps_done = self.k
        try:
            while steps_done < k_end:
                for k in range(steps_done, min(steps_done - steps_done % chunk + chunk, k_end)):
                    t = start_time + k * h
                    calls.time = t
                    phase = k % cycle
                    for publish in publishing[phase]:  # outputs of doStep(t - H, H) valid now
                        publish(t)
                    if recording[phase]:
                        record(t)
                    advance(stepping[phase], t)
                    steps_done = k + 1
                if interrupt.requested:
                    raise KeyboardInterrupt
                if progress is not None:
                    progress(start_time + steps_done * h)
        finally:
            self.k = steps_done

    @contextmanager
    def watched(self, on_abort: Callable[[MasterResult], int] | None = None) -> Iterator[None]:
        """While the block runs: the stop signals as a flag the loop checks every chunk of
        steps (:class:`pendulum3d.cosim.signals.StopFlag`) and the master's watchdog
        (:class:`pendulum3d.cosim.watchdog.Watchdog`; ``on_abort`` as for :meth:`Master.run`).
        """
        interrupt = StopFlag()
        watchdog = Watchdog(self.calls, interrupt, self.master.call_timeout, self._abort, on_abort)
        self._interrupt = interrupt
        try:
            yield
        finally:
            watchdog.stop()
            interrupt.restore()
            self._interrupt = _Unwatched()

    # -- the result ----------------------------------------------------------------------
    def result(self) -> MasterResult:
        """The run so far: the rows recorded (handed to the sink), the stop, the steps."""
        began = wall_clock.perf_counter()
        if self.stop is None or self.stop.kind != "output_error":
            self.recorder.flush()
        self._loop_seconds += wall_clock.perf_counter() - began  # its sink time is subtracted
        wall_time = self._loop_seconds - self.recorder.sink_seconds
        return self._result(self.stop, self.k, wall_time)

    def _result(self, stop: StopInfo | None, steps: int, wall_time: float) -> MasterResult:
        profile_result = None
        if self.profile:
            profile_result = dict(self.timers)
            profile_result["master"] = wall_time - sum(self.timers.values())
        return MasterResult(
            columns=self.collector.columns() if self.collector is not None else {},
            stop=stop,
            wall_time_s=wall_time,
            simulated_time_s=steps * self.step,
            steps=steps,
            profile=profile_result,
            log=self.master._log,
            rows=self.recorder.handed,
        )

    def _abort(self, kind: str, message: str) -> MasterResult:
        """The run so far, for the watchdog: the recorder is locked for good."""
        recorder, calls = self.recorder, self.calls
        recorder.lock.acquire()
        recorder._flush()
        steps = round((calls.time - self.start_time) / self.step)
        piece = wall_clock.perf_counter() - self._piece_began
        wall_time = self._loop_seconds + piece - recorder.sink_seconds
        for instance in self.instances:
            instance.fmu.remove_files()
        return self._result(StopInfo(kind, calls.time, message), steps, wall_time)

    def close(self) -> None:
        """Free every instance."""
        for instance in self.instances:
            instance.fmu.close()

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class DeclaredFmu:
    """An FMU's declarations as :func:`check_connection` and :func:`algebraic_loops` read
    them, without instantiating it."""

    def __init__(self, path: Path, model_description):
        self.path, self.model_description = Path(path), model_description
        self.variables = {v.name: v for v in model_description.modelVariables}


def check_connection(connection: Connection, fmus: dict) -> None:
    """SystemDefinitionError unless ``connection`` joins an output to an input of the same
    kind of value and the same declared unit (a missing unit matches any)."""
    source_name, source_variable, target_name, target_variable = connection.split()
    ends = []
    for name, variable, role in (
        (source_name, source_variable, "output"),
        (target_name, target_variable, "input"),
    ):
        if name not in fmus:
            raise SystemDefinitionError(
                f"connection {connection.source} -> {connection.target}: no instance {name!r} "
                f"(instances: {', '.join(fmus)})"
            )
        declared = fmus[name].variables.get(variable)
        if declared is None:
            raise SystemDefinitionError(
                f"connection {connection.source} -> {connection.target}: "
                f"{fmus[name].path.name} has no variable {variable!r}"
            )
        ends.append((f"{name}.{variable}", declared, role))
    (source_end, source, _), (target_end, target, _) = ends
    for end, declared, role in ends:
        if declared.causality != role:
            raise SystemDefinitionError(
                f"connection {source_end} -> {target_end}: {end} is "
                f"{'an' if declared.causality[0] in 'aeiou' else 'a'} {declared.causality}, "
                f"the {'source' if role == 'output' else 'target'} must be an {role}"
            )
    kinds = [KINDS.get(v.type, v.type) for v in (source, target)]
    if kinds[0] != kinds[1] or kinds[0] not in KINDS.values():
        raise SystemDefinitionError(
            f"connection {source_end} -> {target_end}: types differ or cannot be connected "
            f"({source_end} is {source.type}, {target_end} is {target.type})"
        )
    units = [_unit(v) for v in (source, target)]
    if units[0] and units[1] and units[0] != units[1]:
        raise SystemDefinitionError(
            f"connection {source_end} -> {target_end}: units differ ({source_end} in "
            f"{units[0]}, {target_end} in {units[1]}; no unit conversion)"
        )


def _unit(variable) -> str:
    """The declared unit of ``variable`` (its own or its declared type's), or ''."""
    unit = getattr(variable, "unit", None)
    if unit is None and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or ""


def feedthrough(description) -> dict[str, set[str]]:
    """Output -> the inputs it depends on directly (ModelStructure), of one FMU.

    FMI 2.0 and 3.0 alike: an output declared without ``dependencies`` depends on every
    input, one with ``dependencies=""`` on none.  Both standards list every output there;
    one left out declares nothing either, and is taken as depending on every input (a
    loop through it is reported, not missed).
    """
    variables = description.modelVariables
    inputs = {v.name for v in variables if v.causality == "input"}
    depends = {v.name: set(inputs) for v in variables if v.causality == "output"}
    for unknown in description.outputs:
        if unknown.dependencies is not None:
            depends[unknown.variable.name] = {v.name for v in unknown.dependencies} & inputs
    return depends


def algebraic_loops(fmus: dict, connections: Sequence[Connection]) -> list[list[str]]:
    """Cycles of direct feedthrough: each as the ``instance.variable`` ports it passes.

    The graph joins each connection's output to its input and, inside an instance, each
    input to the outputs that depend on it directly.  One cycle per strongly connected
    set of ports, starting at its first port in the order of ``fmus``.

    Parameters
    ----------
    fmus : dict
        Instance name -> FmuInstance (or anything with ``model_description``), in order.
    connections : sequence of Connection
    """
    edges: dict[str, list[str]] = {}
    for connection in connections:
        edges.setdefault(connection.source, []).append(connection.target)
    for name, fmu in fmus.items():
        for output, inputs in feedthrough(fmu.model_description).items():
            for variable in sorted(inputs):
                edges.setdefault(f"{name}.{variable}", []).append(f"{name}.{output}")
    rank = {name: k for k, name in enumerate(fmus)}
    loops = []
    for component in _strongly_connected(edges):
        if len(component) < 2:
            continue
        start = min(component, key=lambda port: (rank[port.split(".")[0]], port))
        loops.append(_cycle_through(start, edges, set(component)))
    return sorted(loops, key=lambda loop: (rank[loop[0].split(".")[0]], loop[0]))


def describe_loop(
    loop: list[str], order: list[str], algorithm: str, connections: Sequence[Connection]
) -> str:
    """One line: the instances of ``loop`` (of the system of ``connections``) and where
    the master delays it: under Gauss-Seidel, on each connection of the loop that goes
    back in ``order`` or stays in its instance (an output fed to an input of its own)."""
    instances = list(dict.fromkeys(port.split(".")[0] for port in loop))
    chain = " -> ".join(loop + [loop[0]])
    if algorithm == "jacobi":
        delay = "Jacobi delays every connection by one macro step"
    else:
        rank = {name: k for k, name in enumerate(order)}
        joined = {(c.source, c.target) for c in connections}
        pairs = zip(loop, loop[1:] + loop[:1], strict=True)
        back = [
            (a, b) for a, b in pairs
            if (a, b) in joined and rank[b.split(".")[0]] <= rank[a.split(".")[0]]
        ]  # fmt: skip
        delayed = ", ".join(f"{a} -> {b}" for a, b in back)
        delay = f"run with a one-macro-step delay on {delayed} (Jacobi's delay on that connection)"
    return f"algebraic loop of direct feedthrough through {', '.join(instances)} ({chain}): {delay}"


def _strongly_connected(edges: dict[str, list[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of the directed graph ``edges``."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    nodes = list(dict.fromkeys([*edges, *(t for targets in edges.values() for t in targets)]))
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(edges.get(root, ())))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, successors = work[-1]
            advanced = False
            for successor in successors:
                if successor not in index:
                    index[successor] = low[successor] = len(index)
                    stack.append(successor)
                    on_stack.add(successor)
                    work.append((successor, iter(edges.get(successor, ()))))
                    advanced = True
                    break
                if successor in on_stack:
                    low[node] = min(low[node], index[successor])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                components.append(component)
    return components


def _cycle_through(start: str, edges: dict[str, list[str]], members: set[str]) -> list[str]:
    """A shortest cycle from ``start`` back to it inside ``members`` (breadth first)."""
    previous: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for successor in edges.get(node, ()):
                if successor not in members:
                    continue
                if successor == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(previous[path[-1]])
                    return path[::-1]
                if successor not in previous:
                    previous[successor] = node
                    following.append(successor)
        frontier = following
    return [start]


def output_names(specs: Sequence[InstanceSpec]) -> list[str]:
    """The columns a run of ``specs`` records (``time``, ``instance.variable``), read from
    the model descriptions."""

    names = ["time"]
    for spec in specs:
        description = model_description(spec.path)
        names += [
            f"{spec.name}.{v.name}"
            for v in description.modelVariables
            if v.causality == "output" and v.type == "Real"
        ]
    return names


def timed(function: Callable, timers: dict[str, float], name: str) -> Callable:
    """``function`` wrapped to add the wall time of each call to ``timers[name]``."""
    clock = wall_clock.perf_counter

    def timed_call(*args):
        began = clock()
        try:
            return function(*args)
        finally:
            timers[name] += clock() - began

    return timed_call


def _multiple(value: float, step: float, what: str) -> int:
    """``value / step`` as an int; GridError unless it is a whole number >= 1."""
    n = whole_multiple(value, step)
    if n is None:
        raise GridError(f"{what} = {value!r} s is not a whole multiple of the step {step!r} s")
    return n
