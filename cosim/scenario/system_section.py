"""The ``system`` section of a scenario: more instances, other connections, another order.

Without it a scenario runs the loop of :mod:`pendulum3d.cosim.system` exactly.  With it::

    system:
      loop: default            # or none: only the instances and connections below
      instances:
        filter: {fmu: AngleFilter, start: {T: 0.004}}   # a model identifier of ours
        noise: {fmu: path/to/Other.fmu, period: 0.008}  # or an FMU file (relative paths
                                                        # from the scenario file)
      connections:             # an input has one source: a connection to an input the
        - {source: camera.psi, target: filter.psi_measured}    # loop already feeds
        - {source: filter.psi, target: controller.psi}         # replaces that one
      remove:                  # connections of the default loop to drop (the input then
        - {source: plant.y, target: controller.y}              # keeps its start value)
      order: [camera, filter, controller, plant, reference]    # Gauss-Seidel order
      algebraic_loops: delay   # or refuse

Without ``order`` each added instance steps just before the first instance its outputs
feed (the filter before the controller), or last.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pendulum3d.cosim.fmi import UnsupportedFmuError, check_supported
from pendulum3d.cosim.fmu_archive import (
    FmuArchiveError,
    Parameter,
    parameter_table,
    read_description,
)
from pendulum3d.cosim.master import LOOP_POLICIES, Connection
from pendulum3d.cosim.scenario.schema import (
    Component,
    ScenarioError,
    mapping,
    multiple_of_step,
    number,
    section_values,
    unknown_key,
)
from pendulum3d.fmus.catalogue import FMUS

SYSTEM_KEYS = ("loop", "instances", "connections", "remove", "order", "algebraic_loops")
INSTANCE_KEYS = ("fmu", "period", "start")
LOOPS = ("default", "none")
#: FMI 3.0 types whose values a scenario writes as whole numbers or as numbers.
_WHOLE = {"Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64"}
_FLOAT = {"Float64", "Float32"}


@dataclass
class SystemSection:
    """A validated ``system`` section.

    Attributes
    ----------
    loop : {"default", "none"}
    components : dict
        Added instance name -> :class:`~pendulum3d.cosim.scenario.schema.Component`.
    connections : list of Connection
        Added connections.
    remove : list of Connection
        Connections of the default loop to drop.
    order : list of str or None
        The Gauss-Seidel order of every instance, if given.
    algebraic_loops : {"delay", "refuse"}
    """

    loop: str = "default"
    components: dict[str, Component] = field(default_factory=dict)
    connections: list[Connection] = field(default_factory=list)
    remove: list[Connection] = field(default_factory=list)
    order: list[str] | None = None
    algebraic_loops: str = "delay"


def read_system(
    source: str, value: Any, step: float, reserved: tuple[str, ...], built: dict[str, Path]
) -> SystemSection:
    """Validate a scenario's ``system`` section (FMUs of ours already in ``built``).

    Parameters
    ----------
    source : str
        The scenario file (for messages and relative FMU paths).
    value : Any
        The section as read.
    step : float
        The master step [s] (periods are whole multiples of it).
    reserved : tuple of str
        Instance names of the default loop (not allowed for added instances).
    built : dict
        Model identifier -> our built FMU.
    """
    section = mapping(source, "system", value)
    for key in section:
        if key not in SYSTEM_KEYS:
            raise unknown_key(source, f"system.{key}", key, SYSTEM_KEYS)
    loop = section.get("loop", "default")
    if loop not in LOOPS:
        raise ScenarioError(source, "system.loop", loop, " or ".join(LOOPS))
    policy = section.get("algebraic_loops", "delay")
    if policy not in LOOP_POLICIES:
        raise ScenarioError(source, "system.algebraic_loops", policy, " or ".join(LOOP_POLICIES))
    result = SystemSection(loop=loop, algebraic_loops=policy)
    instances = mapping(source, "system.instances", section.get("instances") or {})
    for name, entry in instances.items():
        key = f"system.instances.{name}"
        if not name.isidentifier():
            raise ScenarioError(source, key, name, "an instance name (letters, digits, _)")
        if loop == "default" and name in reserved:
            raise ScenarioError(
                source, key, name,
                f"a new instance name ({', '.join(reserved)} are the loop's; their sections "
                "set them)",
            )  # fmt: skip
        result.components[name] = _component(source, key, entry, step, built)
    result.connections = _connections(source, "system.connections", section.get("connections"))
    result.remove = _connections(source, "system.remove", section.get("remove"))
    if "order" in section:
        order = section["order"]
        if not isinstance(order, list) or not all(isinstance(n, str) for n in order):
            raise ScenarioError(source, "system.order", order, "a list of instance names")
        result.order = list(order)
    return result


def _component(source: str, key: str, entry: Any, step: float, built: dict) -> Component:
    entry = mapping(source, key, entry)
    for name in entry:
        if name not in INSTANCE_KEYS:
            raise unknown_key(source, f"{key}.{name}", name, INSTANCE_KEYS)
    fmu = entry.get("fmu")
    if not isinstance(fmu, str) or not fmu:
        raise ScenarioError(
            source, f"{key}.fmu", fmu,
            f"a model identifier of ours ({', '.join(FMUS)}) or a path to an .fmu file",
        )  # fmt: skip
    if fmu in FMUS:
        path, foreign = built[fmu], None
    else:
        path = Path(fmu)
        if not path.is_absolute() and source != "<scenario>":
            path = Path(source).parent / path
        foreign = path
    try:
        description = read_description(path)
        check_supported(description, path)
    except (FmuArchiveError, UnsupportedFmuError) as error:
        raise ScenarioError(source, f"{key}.fmu", fmu, str(error)) from None
    except (OSError, ValueError) as error:  # a path the file system refuses (a NUL byte)
        raise ScenarioError(source, f"{key}.fmu", fmu, f"a readable FMU file ({error})") from None
    period = None
    if entry.get("period") is not None:
        period = number(source, f"{key}.period", entry["period"], positive=True)
        multiple_of_step(source, f"{key}.period", period, step)
    table = start_table(description)
    start = section_values(
        source, f"{key}.start", mapping(source, f"{key}.start", entry.get("start") or {}), table
    )
    return Component(description.coSimulation.modelIdentifier, foreign, start, period)


def start_table(description) -> dict[str, Parameter]:
    """What a scenario may set on an FMU: its parameters and its inputs' start values,
    FMI 3.0 types as the FMI 2.0 kinds the schema checks (Real, Integer, ...)."""
    table = dict(parameter_table(description))
    for variable in description.modelVariables:
        if variable.causality == "input":
            table[variable.name] = Parameter(
                variable.name, variable.type, variable.unit or "", None, None, (), variable.start
            )
    return as_fmi2_kinds(table)


def as_fmi2_kinds(table: dict[str, Parameter]) -> dict[str, Parameter]:
    """``table`` with FMI 3.0 types as the kinds the schema checks: Float64 and Float32 as
    Real, the integer types as Integer."""
    converted = {}
    for name, parameter in table.items():
        kind = parameter.kind
        kind = "Integer" if kind in _WHOLE else "Real" if kind in _FLOAT else kind
        converted[name] = Parameter(
            parameter.name, kind, parameter.unit, parameter.minimum, parameter.maximum,
            parameter.choices, parameter.default,
        )  # fmt: skip
    return converted


def _connections(source: str, key: str, value: Any) -> list[Connection]:
    if value is None:
        return []
    if not isinstance(value, list):
        raise ScenarioError(source, key, value, "a list of {source: a.x, target: b.u}")
    connections = []
    for k, entry in enumerate(value):
        where = f"{key}[{k}]"
        entry = mapping(source, where, entry)
        for name in entry:
            if name not in ("source", "target"):
                raise unknown_key(source, f"{where}.{name}", name, ("source", "target"))
        ends = []
        for end in ("source", "target"):
            text = entry.get(end)
            if not isinstance(text, str) or "." not in text.strip(".") or " " in text:
                raise ScenarioError(source, f"{where}.{end}", text, "instance.variable")
            ends.append(text)
        connections.append(Connection(*ends))
    return connections
