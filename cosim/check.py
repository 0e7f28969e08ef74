"""FMI 2.0 compliance and interoperability checks of our FMUs (``cosim check``).

For each FMU:

* ``fmpy``: ``fmpy.validation.validate_fmu`` (XSD, names, ModelStructure, start values,
  causality/variability, units);
* ``xsd`` and ``semantic``: fmu-manipulation-toolbox's checkers, as ``fmutool -check`` runs
  them (the FMI 2.0 XSD, and the rules the XSD cannot express, FMI 2.0 sections 2.2.7/2.2.8);
* ``master`` and ``libcosim``: a smoke run (load, instantiate, set up, initialise, a few
  ``doStep`` calls, read every Real output and require it finite, terminate, free) in our
  master's FMU wrapper (fmpy) and in OSP libcosim (libcosimpy).

Each smoke run happens in a fresh Python process of its own
(:mod:`pendulum3d.cosim.commands.isolated`): all pythonfmu FMUs of one process share one
interpreter (and one copy of each bundled module), so only a fresh process shows that an
FMU runs the code it carries, and a crash of one importer takes down only that cell of
the table.
"""

from __future__ import annotations

import json
import logging
import math
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from pendulum3d.cosim.fmi import NANOSECONDS
from pendulum3d.cosim.fmu_archive import FmuArchiveError, require_archive
from pendulum3d.fmus.catalogue import FMUS_ROOT

CHECKS = ("fmpy", "xsd", "semantic", "master", "libcosim")
#: Macro steps of a smoke run (at the FMU's own step, see :func:`smoke_step`).
SMOKE_STEPS = 10
#: Seconds a smoke-run process may take before it counts as hung.
SMOKE_TIMEOUT_S = 120.0
#: The module the fresh processes run.
ISOLATED = "pendulum3d.cosim.commands.isolated"


class FmuInputError(ValueError):
    """The file given is not an FMU (missing, unreadable, unsafe, no modelDescription.xml)."""


@dataclass
class FmuCheck:
    """Results of the checks of one FMU.

    Attributes
    ----------
    path : Path
    failures : dict
        Check name (one of :data:`CHECKS`) -> list of problems; empty list = passed.
    """

    path: Path
    failures: dict[str, list[str]] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(not problems for problems in self.failures.values())


def require_fmu(path: Path) -> None:
    """Raise :class:`FmuInputError` unless ``path`` is a safe FMU archive
    (:func:`pendulum3d.cosim.fmu_archive.require_archive`)."""
    try:
        require_archive(path)
    except FmuArchiveError as error:
        raise FmuInputError(f"{path}: {error}") from None


# -- validators ------------------------------------------------------------------------------
def validate_with_fmpy(path: Path) -> list[str]:
    """Problems ``fmpy validate`` finds in the FMU (empty if none)."""
    from fmpy.validation import validate_fmu

    return [str(problem) for problem in validate_fmu(str(path))]


class _ErrorCollector(logging.Handler):
    def __init__(self):
        super().__init__(level=logging.ERROR)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


def validate_with_fmutool(path: Path) -> dict[str, list[str]]:
    """Errors of fmu-manipulation-toolbox's XSD and semantic checkers.

    Returns
    -------
    dict
        ``{"xsd": [...], "semantic": [...]}``, the error messages each checker logged.
    """
    from fmu_manipulation_toolbox.checker import OperationGenericCheck, OperationSemanticCheck
    from fmu_manipulation_toolbox.operations import FMU

    logger = logging.getLogger("fmu_manipulation_toolbox")
    results = {}
    with FMU(str(path)) as fmu:
        for name, checker in (
            ("xsd", OperationGenericCheck()),
            ("semantic", OperationSemanticCheck()),
        ):
            collector = _ErrorCollector()
            logger.addHandler(collector)
            try:
                fmu.apply_operation(checker)
            finally:
                logger.removeHandler(collector)
            results[name] = collector.messages
    return results


# -- smoke runs (each in a process of its own) ------------------------------------------------
def smoke_step(model_description) -> float:
    """Communication step of a smoke run [s].

    The FMU's DefaultExperiment stepSize if it has one, else the start value of a
    ``period`` parameter (the camera's sampling period), else 1 ms (the master's step).
    """
    experiment = model_description.defaultExperiment
    if experiment is not None and experiment.stepSize:
        return float(experiment.stepSize)
    for variable in model_description.modelVariables:
        if variable.name == "period" and variable.causality == "parameter" and variable.start:
            return float(variable.start)
    return 0.001


def _real_outputs(model_description) -> list:
    return [
        v for v in model_description.modelVariables if v.causality == "output" and v.type == "Real"
    ]


def _finite_outputs(values: dict[str, float], step: float) -> str:
    bad = [name for name, value in values.items() if not math.isfinite(value)]
    if bad:
        raise RuntimeError(f"non-finite outputs after {SMOKE_STEPS} steps: {', '.join(bad)}")
    return f"{len(values)} outputs finite after {SMOKE_STEPS} x {step:g} s"


def smoke_run_master(path: Path) -> str:
    """Load, initialise, step, read and terminate the FMU through :class:`cosim.fmi.FmuInstance`.

    Returns
    -------
    str
        A one-line summary; raises on any failure.
    """
    import fmpy

    from pendulum3d.cosim.fmi import FmuInstance

    description = fmpy.read_model_description(str(path))
    step = smoke_step(description)
    outputs = _real_outputs(description)
    instance = FmuInstance(path, "smoke", model_description=description)
    try:
        instance.initialize(0.0, SMOKE_STEPS * step)
        for k in range(SMOKE_STEPS):
            instance.fmu.doStep(currentCommunicationPoint=k * step, communicationStepSize=step)
        values = dict(
            zip(
                [v.name for v in outputs],
                instance.get_reals([v.name for v in outputs]),
                strict=True,
            )
        )
    finally:
        instance.close()
    return _finite_outputs(values, step)


def smoke_run_libcosim(path: Path) -> str:
    """The same smoke run in OSP libcosim (libcosimpy), with its fixed-step algorithm."""
    import fmpy
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    description = fmpy.read_model_description(str(path))
    step = smoke_step(description)
    step_ns = round(step * NANOSECONDS)
    execution = CosimExecution.from_step_size(step_size=step_ns)
    slave = CosimLocalSlave(fmu_path=str(path.resolve()), instance_name="smoke")
    if not slave.ptr():
        raise RuntimeError("libcosim could not load the FMU")
    index = execution.add_local_slave(local_slave=slave)
    if index < 0:
        raise RuntimeError("libcosim could not instantiate the FMU")
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    if not execution.simulate_until(target_time=SMOKE_STEPS * step_ns):
        raise RuntimeError(f"simulate_until failed: {execution.status().error_code}")
    references = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    outputs = [v.name for v in _real_outputs(description)]
    read = observer.last_real_values(index, [references[name] for name in outputs])
    return _finite_outputs(dict(zip(outputs, read, strict=True)), step)


SMOKE_RUNS = {"master": smoke_run_master, "libcosim": smoke_run_libcosim}


def smoke_in_subprocess(kind: str, path: Path) -> tuple[bool, str]:
    """Run smoke run ``kind`` on ``path`` in a fresh Python process.

    Returns
    -------
    (bool, str)
        Whether it passed, and its summary or error (the last line the process wrote).
    """
    command = [sys.executable, "-m", ISOLATED, "smoke", kind, str(path.resolve())]
    try:
        done = subprocess.run(
            command,
            capture_output=True,
            text=True,
            timeout=SMOKE_TIMEOUT_S,
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired:
        return False, f"no answer within {SMOKE_TIMEOUT_S:g} s"
    for line in reversed(done.stdout.splitlines()):
        if line.startswith("{"):
            answer = json.loads(line)
            return answer["ok"], answer["text"]
    tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
    return False, f"process ended with code {done.returncode}: {tail}"


# -- all checks ---------------------------------------------------------------------------------
def check_fmu(path: Path, checks: tuple[str, ...] = CHECKS) -> FmuCheck:
    """Run ``checks`` (a subset of :data:`CHECKS`) on one FMU."""
    require_fmu(path)
    result = FmuCheck(path)
    if "fmpy" in checks:
        result.failures["fmpy"] = _guarded(validate_with_fmpy, path)
    if "xsd" in checks or "semantic" in checks:
        try:
            found = validate_with_fmutool(path)
        except Exception as error:  # noqa: BLE001 - a crashing validator is a failed check
            found = {"xsd": [f"fmutool failed: {error}"], "semantic": [f"fmutool failed: {error}"]}
        for name in ("xsd", "semantic"):
            if name in checks:
                result.failures[name] = found[name]
    for kind in ("master", "libcosim"):
        if kind in checks:
            ok, text = smoke_in_subprocess(kind, path)
            result.failures[kind] = [] if ok else [text]
    return result


def _guarded(function, path: Path) -> list[str]:
    try:
        return function(path)
    except Exception as error:  # noqa: BLE001 - a crashing validator is a failed check
        return [f"{type(error).__name__}: {error}"]


def format_table(results: list[FmuCheck], checks: tuple[str, ...] = CHECKS) -> str:
    """The result table (one row per FMU, one column per check), then every problem found."""
    width = max([len("FMU")] + [len(r.path.name) for r in results])
    lines = [(f"{'FMU':<{width}}  " + "  ".join(f"{name:<8}" for name in checks)).rstrip()]
    lines.append("-" * len(lines[0]))
    for result in results:
        cells = []
        for name in checks:
            problems = result.failures.get(name)
            cells.append("-" if problems is None else ("ok" if not problems else "FAIL"))
        row = f"{result.path.name:<{width}}  " + "  ".join(f"{c:<8}" for c in cells)
        lines.append(row.rstrip())
    passed = sum(result.passed for result in results)
    lines.append(f"{passed} of {len(results)} FMUs passed every check")
    for result in results:
        for name in checks:
            for problem in result.failures.get(name) or []:
                lines.append(f"{result.path.name}: {name}: {problem}")
    return "\n".join(lines)


# -- reference results (fmus/<model identifier>/) -----------------------------------------------
def reference_files(model_identifier: str) -> tuple[Path, Path]:
    """``(<id>_ref.json, <id>_ref.csv)`` of an FMU: the setup and the result it gives."""
    folder = FMUS_ROOT / model_identifier
    return folder / f"{model_identifier}_ref.json", folder / f"{model_identifier}_ref.csv"


def simulate_reference(fmu: Path, setup: dict):
    """Simulate an FMU as its reference setup says, with fmpy.

    Parameters
    ----------
    fmu : Path
    setup : dict
        ``start_values`` (name -> value), ``inputs`` (name -> constant value), ``stop_time``,
        ``step_size`` and ``output_interval`` [s].

    Returns
    -------
    numpy structured array
        ``time`` and every output, one row per output interval.
    """
    import fmpy
    import numpy as np

    signals = None
    if setup["inputs"]:
        names = list(setup["inputs"])
        signals = np.array(
            [(t, *(setup["inputs"][n] for n in names)) for t in (0.0, setup["stop_time"])],
            dtype=[("time", np.float64)] + [(n, np.float64) for n in names],
        )
    return fmpy.simulate_fmu(
        str(fmu),
        stop_time=setup["stop_time"],
        step_size=setup["step_size"],
        output_interval=setup["output_interval"],
        start_values=setup["start_values"],
        input=signals,
    )


def write_reference_result(model_identifier: str, fmu: Path) -> tuple[Path, list[str]]:
    """(Re)write ``<id>_ref.csv`` from ``<id>_ref.json`` by simulating ``fmu``.

    Returns
    -------
    path : Path
        The reference result written.
    changes : list of str
        What differs from the file it replaced, one line per changed column (empty if
        nothing changed).
    """
    import fmpy.util

    setup_file, result_file = reference_files(model_identifier)
    result = simulate_reference(fmu, json.loads(setup_file.read_text()))
    before = _read_reference(result_file) if result_file.is_file() else None
    fmpy.util.write_csv(str(result_file), result)
    after = _read_reference(result_file)
    if before is None:
        return result_file, ["new file"]
    changes = [f"column {name} removed" for name in before if name not in after]
    for name, values in after.items():
        old = before.get(name)
        if old is None:
            changes.append(f"column {name} added")
        elif len(old) != len(values):
            changes.append(f"{name}: {len(values)} rows instead of {len(old)}")
        elif old != values:
            k = max(range(len(values)), key=lambda i: abs(values[i] - old[i]))
            changes.append(
                f"{name}: max |change| {abs(values[k] - old[k]):.3g} at row {k} "
                f"({old[k]!r} -> {values[k]!r})"
            )
    return result_file, changes


def _read_reference(path: Path) -> dict[str, list[float]]:
    """Columns of a reference result CSV: name -> values."""
    import csv

    with open(path, newline="") as file:
        header, *rows = list(csv.reader(file))
    return {name: [float(row[j]) for row in rows] for j, name in enumerate(header)}
