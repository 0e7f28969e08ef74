"""Fixed-step, multi-rate co-simulation master for FMI 2.0 co-simulation FMUs.

The algorithm, per macro step k from t_k to t_k + h:

1. every slow instance (period H = n h, e.g. the camera at 8 ms) due at t_k publishes the
   outputs of its previous ``doStep(t_k - H, H)``: they are valid from t_k on, never
   earlier;
2. at recording steps the outputs of all instances at t_k are stored (and checked for NaN
   and for the configured limits, e.g. a fallen pendulum);
3. Gauss-Seidel (default): the due instances in the system's order each take their inputs
   from the latest outputs, ``doStep(t_k, H)``, and (fast instances) publish their outputs
   at once, so later instances in the order see them within the same macro step.
   Jacobi: every due instance takes its inputs from the outputs at t_k, all step, then all
   publish; a consumer placed after its producer in the Gauss-Seidel order therefore sees
   the producer's output one macro step later.

Everything the loop needs is resolved before it starts: value references and ctypes
arrays per instance, a copy plan per input, and a schedule of prebuilt closures for each
phase of the cycle of rates.  The loop itself does no lookups by name and no allocation
beyond Python floats.
"""

from __future__ import annotations

import ctypes
import math
import signal
import time as wall_clock
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.fmi import (
    FMI2_WARNING,
    FmuError,
    FmuInstance,
    LogMessage,
    RealArray,
    ReferenceArray,
    real_array,
    reference_array,
)

ALGORITHMS = ("gauss-seidel", "jacobi")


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
        Communication period of this instance [s]; None for the master step.
    """

    name: str
    path: Path
    start_values: dict = field(default_factory=dict)
    period: float | None = None


@dataclass(frozen=True)
class Limit:
    """Stop the run when ``abs(column) > bound``; ``reason`` names what happened."""

    column: str
    bound: float
    reason: str


@dataclass(frozen=True)
class StopInfo:
    """Why and when a run ended early."""

    kind: str  # "limit", "nan", "fmu_error", "interrupted"
    time: float
    message: str


@dataclass
class MasterResult:
    """Recorded trajectories and run statistics.

    Attributes
    ----------
    columns : dict
        ``"time"`` and ``"instance.variable"`` -> 1-D array, one entry per recorded instant.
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
    log : list of LogMessage
        What the FMUs logged with status warning or worse.
    """

    columns: dict[str, np.ndarray]
    stop: StopInfo | None
    wall_time_s: float
    simulated_time_s: float
    steps: int
    profile: dict[str, float] | None = None
    log: list[LogMessage] = field(default_factory=list)


class StopSimulation(Exception):  # noqa: N818 - a stop, not an error
    """Raised inside the loop to end the run cleanly."""

    def __init__(self, info: StopInfo):
        super().__init__(info.message)
        self.info = info


class _Instance:
    """Per-instance arrays and schedule data, prepared before the loop."""

    def __init__(self, spec: InstanceSpec, fmu: FmuInstance, n: int):
        self.spec, self.fmu, self.n = spec, fmu, n
        self.period_multiple = n
        outputs = [
            v.name
            for v in fmu.model_description.modelVariables
            if v.causality == "output" and v.type == "Real"
        ]
        self.outputs = outputs
        self.hot: list[str] = []  # outputs read after every doStep (connected ones)
        self.inputs: list[str] = []
        self.copy_plan: list[tuple[int, object, int]] = []


def _real_output_order(instance: _Instance) -> list[str]:
    """Hot outputs first, then the record-only ones (a slow instance reads all of them)."""
    rest = [name for name in instance.outputs if name not in instance.hot]
    return instance.hot + rest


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
        also kept in :attr:`MasterResult.log`).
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
    ):
        if algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm {algorithm!r}: allowed {', '.join(ALGORITHMS)}")
        self.specs = list(instances)
        self.connections = list(connections)
        self.step = step
        self.algorithm = algorithm
        self.record_every = _multiple(output_interval, step, "output_interval")
        self.limits = list(limits)
        self._log_sink = log
        self._kept_log: list[LogMessage] = []

    # -- public ----------------------------------------------------------------------------
    def run(
        self,
        stop_time: float,
        start_time: float = 0.0,
        progress: Callable[[float], None] | None = None,
        profile: bool = False,
    ) -> MasterResult:
        """Instantiate, initialise, simulate to ``stop_time`` and free every instance.

        Parameters
        ----------
        progress : callable, optional
            Called with the simulated time about every simulated second.
        profile : bool
            Time each instance's FMI calls separately (adds a little overhead).
        """
        n_steps = _multiple(stop_time - start_time, self.step, "stop_time")
        instances: list[_Instance] = []
        try:
            for spec in self.specs:
                fmu = FmuInstance(spec.path, spec.name, log=self._on_log)
                n = 1 if spec.period is None else _multiple(spec.period, self.step, spec.name)
                instances.append(_Instance(spec, fmu, n))
            by_name = {instance.spec.name: instance for instance in instances}
            self._resolve_connections(by_name)
            for instance in instances:
                instance.fmu.set_start_values(instance.spec.start_values)
                instance.fmu.initialize(start_time, stop_time)
            return self._simulate(instances, n_steps, start_time, progress, profile)
        finally:
            for instance in instances:
                instance.fmu.close()

    # -- preparation ---------------------------------------------------------------------------
    def _on_log(self, message: LogMessage) -> None:
        if message.status >= FMI2_WARNING:
            self._kept_log.append(message)
        if self._log_sink is not None:
            self._log_sink(message)

    def _resolve_connections(self, by_name: dict[str, _Instance]) -> None:
        for connection in self.connections:
            source_name, source_variable, target_name, target_variable = connection.split()
            for name, variable, role in (
                (source_name, source_variable, "output"),
                (target_name, target_variable, "input"),
            ):
                if name not in by_name:
                    raise KeyError(f"connection {connection}: no instance {name!r}")
                declared = by_name[name].fmu.variables.get(variable)
                if declared is None or declared.causality != role:
                    raise KeyError(
                        f"connection {connection.source} -> {connection.target}: "
                        f"{by_name[name].spec.path.name} has no {role} {variable!r}"
                    )
            source = by_name[source_name]
            if source_variable not in source.hot:
                source.hot.append(source_variable)
            by_name[target_name].inputs.append(target_variable)
        for instance in by_name.values():
            order = _real_output_order(instance)
            instance.output_order = order
            instance.out_references = reference_array(
                [instance.fmu.value_reference(n) for n in order]
            )
            instance.out_values = real_array(len(order))
            instance.in_references = reference_array(
                [instance.fmu.value_reference(n) for n in instance.inputs]
            )
            instance.in_values = real_array(len(instance.inputs))
        for connection in self.connections:
            source_name, source_variable, target_name, target_variable = connection.split()
            source, target = by_name[source_name], by_name[target_name]
            target.copy_plan.append(
                (
                    target.inputs.index(target_variable),
                    source.out_values,
                    source.output_order.index(source_variable),
                )
            )

    # -- the loop ----------------------------------------------------------------------------
    def _simulate(self, instances, n_steps, start_time, progress, profile) -> MasterResult:
        h = self.step
        n_records = n_steps // self.record_every + 1
        names = ["time"]
        slices = []
        for instance in instances:
            first = len(names)
            names += [f"{instance.spec.name}.{n}" for n in instance.output_order]
            view = np.frombuffer(instance.out_values, dtype=np.float64)
            slices.append((first, len(names), view))
        records = np.full((n_records, len(names)), np.nan)
        row_counter = [0]
        limit_columns = [(names.index(lim.column), lim.bound, lim) for lim in self.limits]
        timers: dict[str, float] = {instance.spec.name: 0.0 for instance in instances}

        def reader(instance: _Instance, first: int = 0, last: int | None = None):
            """Read outputs ``first:last`` of ``output_order`` into ``out_values``."""
            last = len(instance.output_order) if last is None else last
            get_real, component = instance.fmu.get_real_function, instance.fmu.component_pointer
            references = (ReferenceArray * (last - first)).from_buffer(
                instance.out_references, first * ctypes.sizeof(ReferenceArray)
            )
            values = (RealArray * (last - first)).from_buffer(
                instance.out_values, first * ctypes.sizeof(RealArray)
            )
            size = ctypes.c_size_t(last - first)
            name = instance.spec.name

            def read_outputs(t):
                status = get_real(component, references, size, values)
                if status > FMI2_WARNING:
                    raise FmuError(name, "fmi2GetReal", status, t)

            return read_outputs

        def read_all(instance: _Instance):
            return reader(instance)

        # a fast instance reads its connected outputs after every step and the others only
        # before a recording instant (the plant: 5 values instead of 11 at every step)
        record_only_reads = [
            reader(i, len(i.hot))
            for i in instances
            if i.n == 1 and len(i.hot) < len(i.output_order)
        ]

        def record(t):
            for read in record_only_reads:
                read(t)
            row = row_counter[0]
            values = records[row]
            values[0] = t
            for first, last, view in slices:
                values[first:last] = view
            row_counter[0] = row + 1
            if not np.isfinite(values).all():
                bad = [names[j] for j in np.flatnonzero(~np.isfinite(values))]
                raise StopSimulation(
                    StopInfo("nan", t, f"non-finite value in {', '.join(bad)} at t = {t:.6g} s")
                )
            for column, bound, limit in limit_columns:
                if abs(values[column]) > bound:
                    raise StopSimulation(
                        StopInfo(
                            "limit",
                            t,
                            f"{limit.reason} at t = {t:.3f} s (|{limit.column}| > {bound:.6g})",
                        )
                    )

        # initial outputs (valid at start_time)
        for instance in instances:
            read_all(instance)(start_time)
        schedule, publish_slow = self._schedule(
            instances,
            {
                i.spec.name: (read_all(i) if i.n > 1 else reader(i, 0, len(i.hot)))
                for i in instances
            },
            record,
            timers if profile else None,
        )
        cycle = len(schedule)
        chunk = max(1, round(1.0 / h))  # report progress about once per simulated second
        stop: StopInfo | None = None
        steps_done = 0
        interrupted = _deferred_interrupt()
        started = wall_clock.perf_counter()
        try:
            for chunk_start in range(0, n_steps, chunk):
                for k in range(chunk_start, min(chunk_start + chunk, n_steps)):
                    t = start_time + k * h
                    for action in schedule[k % cycle]:
                        action(t)
                    steps_done = k + 1
                if interrupted:
                    raise KeyboardInterrupt
                if progress is not None:
                    progress(start_time + steps_done * h)
            t_end = start_time + n_steps * h
            if n_steps % self.record_every == 0:  # the last instant, as every other one
                for action in publish_slow[n_steps % cycle]:
                    action(t_end)
                record(t_end)
        except StopSimulation as stopped:
            stop = stopped.info
        except FmuError as error:
            detail = self._last_error_text(error.instance)
            message = str(error) + (f": {detail}" if detail else "")
            stop = StopInfo("fmu_error", error.time if error.time is not None else 0.0, message)
        except KeyboardInterrupt:
            t_stop = start_time + steps_done * h
            stop = StopInfo("interrupted", t_stop, f"interrupted (Ctrl-C) at t = {t_stop:.3f} s")
        finally:
            interrupted.restore()
        wall_time = wall_clock.perf_counter() - started
        used = records[: row_counter[0]]
        index = {name: j for j, name in enumerate(names)}
        ordered = ["time"] + [  # each instance's outputs in their declared order
            f"{i.spec.name}.{output}" for i in instances for output in i.outputs
        ]
        columns = {name: used[:, index[name]].copy() for name in ordered}
        profile_result = None
        if profile:
            profile_result = dict(timers)
            profile_result["master"] = wall_time - sum(timers.values())
        return MasterResult(
            columns=columns,
            stop=stop,
            wall_time_s=wall_time,
            simulated_time_s=steps_done * h,
            steps=steps_done,
            profile=profile_result,
            log=list(self._kept_log),
        )

    def _last_error_text(self, instance_name: str) -> str:
        for message in reversed(self._kept_log):
            if message.instance == instance_name:
                return message.text.strip().splitlines()[-1] if message.text.strip() else ""
        return ""

    def _schedule(self, instances, publishers, record, timers):
        """Actions for each phase of the cycle lcm(periods, recording interval).

        Returns
        -------
        schedule : list of list of callable
            Everything done in a macro step of that phase.
        publish_slow : list of list of callable
            Only the publishing of slow instances due in that phase.
        """
        cycle = math.lcm(self.record_every, *(instance.n for instance in instances))
        steps = {instance.spec.name: self._step_actions(instance, timers) for instance in instances}
        publish = dict(publishers)
        if timers is not None:
            publish = {name: _timed(action, timers, name) for name, action in publish.items()}
        schedule, publish_slow = [], []
        for phase in range(cycle):
            due = [instance for instance in instances if phase % instance.n == 0]
            publish_slow.append([publish[i.spec.name] for i in due if i.n > 1])
            actions = list(publish_slow[-1])  # slow instances' outputs are valid from now
            if phase % self.record_every == 0:
                actions.append(record)
            copy_and_step = [a for i in due for a in steps[i.spec.name]]
            fast_reads = [publish[i.spec.name] for i in due if i.n == 1]
            if self.algorithm == "gauss-seidel":
                for instance in due:
                    actions += steps[instance.spec.name]
                    if instance.n == 1:
                        actions.append(publish[instance.spec.name])
            else:
                actions += copy_and_step + fast_reads
            schedule.append(actions)
        return schedule, publish_slow

    def _step_actions(self, instance: _Instance, timers):
        """Closures that copy the instance's inputs, set them and step it."""
        component = instance.fmu.component_pointer
        set_real = instance.fmu.set_real_function
        do_step = instance.fmu.do_step_function
        in_references, in_values = instance.in_references, instance.in_values
        n_inputs = len(instance.inputs)
        size = ctypes.c_size_t(n_inputs)
        plan = tuple(instance.copy_plan)
        period = instance.n * self.step
        name = instance.spec.name

        def copy_inputs(t):
            for target_index, source_values, source_index in plan:
                in_values[target_index] = source_values[source_index]

        def set_and_step(t):
            if n_inputs:
                status = set_real(component, in_references, size, in_values)
                if status > FMI2_WARNING:
                    raise FmuError(name, "fmi2SetReal", status, t)
            status = do_step(component, t, period, 1)
            if status > FMI2_WARNING:
                raise FmuError(name, "fmi2DoStep", status, t)

        if timers is not None:
            set_and_step = _timed(set_and_step, timers, name)
        return [copy_inputs, set_and_step] if plan else [set_and_step]


class _deferred_interrupt(list):  # noqa: N801 - used like a flag
    """Turn SIGINT into a flag the loop checks between chunks of steps.

    A KeyboardInterrupt raised at an arbitrary bytecode would land inside an FMU's Python
    code (pythonfmu slaves run in this interpreter) and leave that FMU broken; the flag
    stops the run cleanly within one chunk (about one simulated second) instead.  Outside
    the main thread the default handling is kept.
    """

    def __init__(self):
        super().__init__()
        self._previous = None
        try:
            self._previous = signal.signal(signal.SIGINT, lambda signum, frame: self.append(1))
        except ValueError:  # not the main thread
            pass

    def restore(self) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


def _timed(action, timers: dict[str, float], name: str):
    clock = wall_clock.perf_counter

    def timed_action(t):
        began = clock()
        try:
            action(t)
        finally:
            timers[name] += clock() - began

    return timed_action


def _multiple(value: float, step: float, what: str) -> int:
    """``value / step`` as an int; ValueError unless it is a whole number >= 1."""
    ratio = value / step
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-6 * max(1.0, ratio):
        raise ValueError(f"{what} = {value!r} s is not a whole multiple of the step {step!r} s")
    return n
