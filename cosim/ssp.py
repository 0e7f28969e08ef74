"""A scenario's system as an SSP 1.0 archive (``cosim export SCENARIO --ssp FILE``).

The archive holds ``SystemStructure.ssd`` and the FMUs under ``resources/``.  The SSD
describes the same system :func:`pendulum3d.cosim.run.run_scenario` simulates: the
instances and connections of :func:`pendulum3d.cosim.system.assemble` (the four of
:data:`pendulum3d.cosim.system.ORDER` with :data:`pendulum3d.cosim.system.CONNECTIONS`,
and whatever a ``system`` section adds) in Gauss-Seidel order, and as
ParameterBindings (inline ParameterValues) every start value the scenario sets, seed and
designed gains included.  The default experiment carries start and stop time and, in the
OSP annotation that OSP libcosim reads, the fixed master step; the camera's period is its
``osp:StepSizeHint``.

OSP libcosim's fixed-step algorithm steps all due instances from the same communication
point and transfers outputs afterwards: it is a Jacobi master, so its trajectories agree
with ``cosim run --algorithm jacobi``, not with the default Gauss-Seidel order.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time as wall_clock
import zipfile
from pathlib import Path
from xml.etree.ElementTree import Element, SubElement, register_namespace, tostring

import fmpy

from pendulum3d.cosim.fmi import KINDS, NANOSECONDS
from pendulum3d.cosim.run import our_fmus
from pendulum3d.cosim.scenario import Scenario, load_scenario
from pendulum3d.cosim.system import assemble
from pendulum3d.fmus.glue import UNITS

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
#: libcosim's parser looks elements up by these literal prefixes.
PREFIXES = {"ssd": SSD, "ssc": SSC, "ssv": SSV, "osp": OSP}
SSD_FILE = "SystemStructure.ssd"
FMU_MIME_TYPE = "application/x-fmu-sharedlibrary"
#: Default columns of :func:`run_ssp_in_libcosim`: the plant's trajectory.
PLANT_COLUMNS = ("plant.x", "plant.y", "plant.psi", "plant.vartheta")

for _prefix, _uri in PREFIXES.items():
    register_namespace(_prefix, _uri)


def _tag(prefix: str, name: str) -> str:
    return f"{{{PREFIXES[prefix]}}}{name}"


def _number(value: float) -> str:
    return repr(float(value))  # shortest text that reads back to the same double


def system_structure(scenario: Scenario, fmu_paths: dict[str, Path]) -> tuple[bytes, dict]:
    """The SSD of a scenario and the FMUs it references.

    Parameters
    ----------
    scenario : Scenario
    fmu_paths : dict
        Model identifier -> built FMU (as :func:`pendulum3d.cosim.build.build_all` returns).

    Returns
    -------
    ssd : bytes
        SystemStructure.ssd (UTF-8).
    resources : dict
        Archive name (``resources/<file>.fmu``) -> FMU path on disk.
    """
    instances, connections = assemble(scenario.components, fmu_paths, scenario.system)
    used: dict[str, set[str]] = {spec.name: set() for spec in instances}
    for connection in connections:
        source, source_variable, target, target_variable = connection.split()
        used[source].add(source_variable)
        used[target].add(target_variable)

    root = Element(
        _tag("ssd", "SystemStructureDescription"),
        {"version": "1.0", "name": scenario.name},
    )
    if scenario.description:
        root.set("description", scenario.description)
    system = SubElement(root, _tag("ssd", "System"), {"name": scenario.name})
    elements = SubElement(system, _tag("ssd", "Elements"))
    resources: dict[str, Path] = {}
    units: set[str] = set()
    for spec in instances:
        archive_name = f"resources/{spec.path.name}"
        if resources.get(archive_name, spec.path) != spec.path:
            raise ValueError(f"two different FMUs named {spec.path.name} in one system")
        resources[archive_name] = spec.path
        description = fmpy.read_model_description(str(spec.path))
        variables = {v.name: v for v in description.modelVariables}
        component = SubElement(
            elements,
            _tag("ssd", "Component"),
            {"name": spec.name, "type": FMU_MIME_TYPE, "source": archive_name},
        )
        connectors = SubElement(component, _tag("ssd", "Connectors"))
        declared = [v for v in description.modelVariables if v.causality in ("input", "output")]
        declared += [variables[name] for name in spec.start_values if name not in used[spec.name]]
        for variable in declared:
            connector = SubElement(
                connectors,
                _tag("ssd", "Connector"),
                {"name": variable.name, "kind": variable.causality},
            )
            ssp_type = ssp_type_of(variable)
            typed = SubElement(connector, _tag("ssc", ssp_type))
            if ssp_type == "Real" and variable.unit:
                typed.set("unit", variable.unit)
                units.add(variable.unit)
        if spec.start_values:
            bindings = SubElement(component, _tag("ssd", "ParameterBindings"))
            binding = SubElement(bindings, _tag("ssd", "ParameterBinding"))
            values = SubElement(binding, _tag("ssd", "ParameterValues"))
            parameter_set = SubElement(
                values,
                _tag("ssv", "ParameterSet"),
                {"version": "1.0", "name": f"{scenario.name}.{spec.name}"},
            )
            parameters = SubElement(parameter_set, _tag("ssv", "Parameters"))
            for name, value in spec.start_values.items():
                _parameter(parameters, variables[name], value)
        if spec.period is not None:
            annotation = _osp_annotation(component, "ssd")
            SubElement(annotation, _tag("osp", "StepSizeHint"), {"value": _number(spec.period)})

    listing = SubElement(system, _tag("ssd", "Connections"))
    for connection in connections:
        source, source_variable, target, target_variable = connection.split()
        SubElement(
            listing,
            _tag("ssd", "Connection"),
            {
                "startElement": source,
                "startConnector": source_variable,
                "endElement": target,
                "endConnector": target_variable,
            },
        )
    _units(root, units)
    experiment = SubElement(
        root,
        _tag("ssd", "DefaultExperiment"),
        {"startTime": "0.0", "stopTime": _number(scenario.stop_time)},
    )
    algorithm = SubElement(_osp_annotation(experiment, "ssd"), _tag("osp", "Algorithm"))
    SubElement(
        algorithm, _tag("osp", "FixedStepAlgorithm"), {"baseStepSize": _number(scenario.step)}
    )
    return tostring(root, encoding="UTF-8", xml_declaration=True), resources


def _units(root: Element, used: set[str]) -> None:
    """``<ssd:Units>``: every unit a connector names, with its SI base-unit exponents."""
    if not used:
        return
    units = SubElement(root, _tag("ssd", "Units"))
    for name in sorted(used):
        unit = SubElement(units, _tag("ssc", "Unit"), {"name": name})
        exponents = {key: str(value) for key, value in UNITS.get(name, {}).items()}
        SubElement(unit, _tag("ssc", "BaseUnit"), exponents)


def _osp_annotation(parent: Element, prefix: str) -> Element:
    annotations = SubElement(parent, _tag(prefix, "Annotations"))
    return SubElement(
        annotations, _tag("ssc", "Annotation"), {"type": "com.opensimulationplatform"}
    )


def ssp_type_of(variable) -> str:
    """SSP 1.0's type of an FMI 2.0 or 3.0 variable: Real, Integer, Boolean or String."""
    kind = KINDS.get(variable.type, variable.type)
    if kind in ("Float64", "Float32"):
        return "Real"
    if kind in ("Boolean", "String"):
        return kind
    return "Integer"  # Integer, Enumeration, the FMI 3.0 integer types


def _parameter(parameters: Element, variable, value) -> None:
    parameter = SubElement(parameters, _tag("ssv", "Parameter"), {"name": variable.name})
    kind = ssp_type_of(variable)
    if kind == "Real":
        attributes = {"value": _number(value)}
        if variable.unit:
            attributes["unit"] = variable.unit
        SubElement(parameter, _tag("ssv", "Real"), attributes)
    elif kind == "Integer":
        SubElement(parameter, _tag("ssv", "Integer"), {"value": str(int(value))})
    elif kind == "Boolean":
        SubElement(parameter, _tag("ssv", "Boolean"), {"value": "true" if value else "false"})
    else:
        SubElement(parameter, _tag("ssv", "String"), {"value": str(value)})


def export_ssp(
    scenario: Path | str | dict | Scenario,
    ssp_path: Path | str,
    *,
    controller: str | None = None,
    stop_time: float | None = None,
    fmu_dir: Path | str | None = None,
) -> Path:
    """Write the scenario's system as an SSP 1.0 archive (building missing or stale FMUs).

    Parameters
    ----------
    scenario : path, dict or Scenario
    ssp_path : path
        The ``.ssp`` file to write (replaced atomically: never half-written).
    controller, stop_time : optional
        Overrides, as for ``cosim run``.
    fmu_dir : path, optional
        Where our FMUs are built (default ``fmus/``).

    Returns
    -------
    pathlib.Path
        ``ssp_path``.

    Raises
    ------
    pendulum3d.cosim.scenario.ScenarioError
        On a bad scenario.
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(
            scenario, controller=controller, stop_time=stop_time, fmu_dir=fmu_dir
        )
    ssd, resources = system_structure(scenario, our_fmus(scenario, fmu_dir))
    ssp_path = Path(ssp_path)
    ssp_path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{ssp_path.name}.", dir=ssp_path.parent)
    os.close(handle)
    try:
        with zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr(SSD_FILE, ssd)
            for name, path in resources.items():
                archive.write(path, name)
        os.replace(temporary, ssp_path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return ssp_path


# -- running an SSP file in OSP libcosim -------------------------------------------------------
def run_ssp_in_libcosim(
    ssp_path: Path | str,
    stop_time: float,
    output_interval: float,
    columns: tuple[str, ...] = PLANT_COLUMNS,
) -> tuple[dict[str, list[float]], float]:
    """Simulate an SSP archive with OSP libcosim (``CosimExecution.from_ssp_file``).

    Run this in a process of its own (:func:`run_ssp_in_subprocess`) when pythonfmu FMUs of
    the same names are loaded in the calling process (they would share its modules).

    Parameters
    ----------
    ssp_path : path
    stop_time, output_interval : float
        [s]; the recorded instants are ``output_interval, 2 output_interval, ..., stop_time``
        (libcosim's observer has no values before the first step, so t = 0 is missing).
    columns : tuple of str
        ``instance.variable`` of the Real variables to record.

    Returns
    -------
    columns : dict
        ``time`` and each column -> list of float.
    wall_time_s : float
        Wall time of the simulation (loading and initialisation excluded).
    """
    from libcosimpy.CosimEnums import CosimExecutionState
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(ssp_path=str(Path(ssp_path).resolve()))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    slaves = {info.name.decode(): info.index for info in execution.slave_infos()}
    reads: dict[int, tuple[list[str], list[int]]] = {}
    for column in columns:
        instance, variable = column.split(".", 1)
        index = slaves[instance]
        references = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
        names, refs = reads.setdefault(index, ([], []))
        names.append(column)
        refs.append(references[variable])
    recorded: dict[str, list[float]] = {"time": [], **{column: [] for column in columns}}
    interval_ns = round(output_interval * NANOSECONDS)
    n_records = round(stop_time / output_interval)
    wall_time = 0.0
    for k in range(1, n_records + 1):  # the observer holds no values before the first step
        started = wall_clock.perf_counter()
        if not execution.simulate_until(target_time=k * interval_ns):
            raise RuntimeError(f"libcosim stopped at t = {(k - 1) * output_interval:g} s")
        wall_time += wall_clock.perf_counter() - started
        recorded["time"].append(k * output_interval)
        for index, (names, refs) in reads.items():
            for name, value in zip(names, observer.last_real_values(index, refs), strict=True):
                recorded[name].append(value)
    if execution.status().state == CosimExecutionState.ERROR.value:
        raise RuntimeError(f"libcosim error: {execution.status().error_code}")
    return recorded, wall_time


def run_ssp_in_subprocess(
    ssp_path: Path | str,
    stop_time: float,
    output_interval: float,
    columns: tuple[str, ...] = PLANT_COLUMNS,
    timeout: float = 1800.0,
) -> tuple[dict[str, list[float]], float]:
    """:func:`run_ssp_in_libcosim` in a fresh Python process (same arguments and result)."""
    command = [
        sys.executable,
        "-m",
        "pendulum3d.cosim.commands.isolated",
        "libcosim",
        str(Path(ssp_path).resolve()),
        _number(stop_time),
        _number(output_interval),
        *columns,
    ]
    done = subprocess.run(
        command, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL
    )
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or not lines:
        tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"libcosim run failed (exit {done.returncode}): {tail}")
    answer = json.loads(lines[-1])
    return answer["columns"], answer["wall_time_s"]
