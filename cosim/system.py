"""The closed loop of the thesis, defined once: instances, FMUs, order, connections, limits.

Four instances: the plant (Pendulum3D.fmu), the camera that measures it, the reference
path and one of the controllers, which closes the loop on the camera's angles and the
cart's stepper-motor position.  Everything that says what the loop *is* lives here and is
used by the scenario loader, ``cosim run``, the direct-call baseline, the SSP export, the
checks and the build.
"""

from __future__ import annotations

from pathlib import Path

from pendulum3d.cosim.master import Connection, InstanceSpec, Limit, SystemDefinitionError
from pendulum3d.plant.model import STATE_NAMES

#: Scenario sections, one per instance, in the order results list their columns.
INSTANCES = ("plant", "camera", "controller", "reference")
#: Model identifier of our FMU for each instance; the controller's comes from its id.
DEFAULT_FMUS = {"plant": "Pendulum3D", "camera": "Camera", "reference": "Reference"}
#: Gauss-Seidel order: the camera samples the plant at t before the plant steps, the
#: controller acts on the measurements at t, the plant integrates [t, t + h] with the new
#: voltages, the reference moves to t + h last so the controller sees r(t).
ORDER = ("camera", "controller", "plant", "reference")

CONNECTIONS = tuple(
    Connection(source, target)
    for source, target in (
        ("plant.ball_X", "camera.ball_X"),
        ("plant.ball_Y", "camera.ball_Y"),
        ("plant.ball_Z", "camera.ball_Z"),
        ("plant.x", "camera.x"),
        ("plant.y", "camera.y"),
        ("camera.psi", "controller.psi"),
        ("camera.vartheta", "controller.vartheta"),
        ("plant.x", "controller.x"),
        ("plant.y", "controller.y"),
        ("reference.r_x", "controller.r_x"),
        ("reference.r_y", "controller.r_y"),
        ("controller.V_x", "plant.V_x"),
        ("controller.V_y", "plant.V_y"),
    )
)

#: Physical values the camera shares with the plant (the table it sees, its own
#: inclinations, the rod length for the angles): instance -> (source instance, names).
#: Copied into the camera's start values unless the scenario sets them on the camera.
SHARED_PARAMETERS = {"camera": ("plant", ("alpha", "beta", "theta", "gamma", "l"))}

#: The plant's states (scenario ``plant.initial``, FMU parameters ``<state>_0``).
PLANT_STATES = STATE_NAMES
#: The angles whose magnitude beyond the fall limit ends a run: the pendulum fell.
FALL_ANGLES = ("plant.psi", "plant.vartheta")
#: Default fall limit [deg] (scenario ``fall_limit_deg``).
DEFAULT_FALL_LIMIT_DEG = 30.0


def interface_of(instance: str) -> dict[str, str]:
    """Variables the loop connects on ``instance``: name -> causality (input/output)."""
    needed = {}
    for connection in CONNECTIONS:
        source_instance, source_variable, target_instance, target_variable = connection.split()
        if source_instance == instance:
            needed[source_variable] = "output"
        if target_instance == instance:
            needed[target_variable] = "input"
    return needed


def share_parameters(start_values: dict[str, dict], foreign: set[str]) -> None:
    """Copy :data:`SHARED_PARAMETERS` between instances' start values, in place.

    Parameters
    ----------
    start_values : dict
        Instance -> parameter name -> value, as the scenario set them.
    foreign : set of str
        Instances whose FMU comes from elsewhere: they get nothing copied.
    """
    for target, (source, names) in SHARED_PARAMETERS.items():
        if target in foreign:
            continue
        for name in names:
            value = start_values[source].get(name)
            if value is not None and name not in start_values[target]:
                start_values[target][name] = value


def fall_limits(fall_limit: float) -> list[Limit]:
    """The limits that end a run when the pendulum fell (``fall_limit`` [rad])."""
    return [Limit(angle, fall_limit, "the pendulum fell") for angle in FALL_ANGLES]


def camera_period(values: dict) -> float | None:
    """The camera's communication period from its parameter ``values`` (defaults included).

    Its frame period, or the master step (None) when its latency is not a whole number of
    frames (e.g. with 6.2's 1 ms transfer delay), so that each measurement is published
    when it becomes visible; the values at the frame instants are the same either way.
    """
    period = values.get("period")
    if period is None:
        return None
    latency = values.get("delay", 0.0) + values.get("transfer_delay", 0.0)
    frames = latency / period
    return period if abs(frames - round(frames)) < 1e-9 else None


def instances_in_order(components: dict, fmu_paths: dict[str, Path]) -> list[InstanceSpec]:
    """The loop's instances in Gauss-Seidel order, ready for the master.

    Parameters
    ----------
    components : dict
        Instance name -> :class:`pendulum3d.cosim.scenario.Component`.
    fmu_paths : dict
        Model identifier -> built FMU of ours (components with ``fmu`` bring their own).
    """
    return [
        InstanceSpec(
            name,
            Path(components[name].fmu or fmu_paths[components[name].model_identifier]),
            dict(components[name].start_values),
            components[name].period,
        )
        for name in ORDER
    ]


def assemble(components: dict, fmu_paths: dict[str, Path], section=None):
    """The instances in Gauss-Seidel order and the connections of a scenario.

    Without a ``system`` section (``section`` None): :func:`instances_in_order` and
    :data:`CONNECTIONS`, the loop exactly.  With one
    (:class:`pendulum3d.cosim.scenario.system_section.SystemSection`): the loop (unless
    ``loop: none``) without the removed connections and those whose input an added
    connection feeds, plus the added instances and connections, in the section's order or
    with each added instance just before the first instance its outputs feed.

    Returns
    -------
    instances : list of InstanceSpec
    connections : list of Connection
    """
    if section is None:
        return instances_in_order(components, fmu_paths), list(CONNECTIONS)
    default = section.loop == "default"
    base = list(CONNECTIONS) if default else []
    for removed in section.remove:
        if removed not in base:
            raise SystemDefinitionError(
                f"system.remove: {removed.source} -> {removed.target} is not a connection "
                "of the loop"
            )
        base.remove(removed)
    fed = {connection.target for connection in section.connections}
    connections = [c for c in base if c.target not in fed] + list(section.connections)
    targets = [c.target for c in connections]
    twice = sorted({t for t in targets if targets.count(t) > 1})
    if twice:
        raise SystemDefinitionError(f"input {twice[0]} is fed by two connections")
    specs = instances_in_order(components, fmu_paths) if default else []
    for name, component in section.components.items():
        specs.append(_spec(name, component, fmu_paths))
    if section.order is not None:
        by_name = {spec.name: spec for spec in specs}
        if sorted(section.order) != sorted(by_name):
            raise SystemDefinitionError(
                f"system.order {section.order} must list every instance once: {', '.join(by_name)}"
            )
        return [by_name[name] for name in section.order], connections
    ordered = specs[: len(specs) - len(section.components)]
    for spec in specs[len(ordered) :]:
        consumers = {
            c.target.split(".")[0] for c in connections if c.source.split(".")[0] == spec.name
        }
        position = next(
            (k for k, other in enumerate(ordered) if other.name in consumers), len(ordered)
        )
        ordered.insert(position, spec)
    return ordered, connections


def _spec(name: str, component, fmu_paths: dict[str, Path]) -> InstanceSpec:
    path = component.fmu or fmu_paths[component.model_identifier]
    return InstanceSpec(name, Path(path), dict(component.start_values), component.period)


def column_order(columns: dict, instances: tuple[str, ...] = INSTANCES) -> dict:
    """``columns`` (``time`` and ``instance.variable``) grouped by instance, as in
    ``instances`` (default :data:`INSTANCES`), then those of any other instance."""
    first = ("time", *(f"{instance}." for instance in instances))
    ordered = {
        name: values
        for group in first
        for name, values in columns.items()
        if name == group or name.startswith(group)
    }
    return {**ordered, **{name: v for name, v in columns.items() if name not in ordered}}
