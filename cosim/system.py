"""The closed loop of the thesis, defined once: instances, FMUs, order, connections, limits.

Four instances: the plant (Pendulum3D.fmu), the camera that measures it, the reference
path and one of the controllers, which closes the loop on the camera's angles and the
cart's stepper-motor position.  Everything that says what the loop *is* lives here and is
used by the scenario loader, ``cosim run``, the direct-call baseline, the SSP export, the
checks and the build.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pendulum3d.cosim.master import Connection, InstanceSpec, Limit, SystemDefinitionError
from pendulum3d.plant.double_model import STATE_NAMES as DOUBLE_STATE_NAMES
from pendulum3d.plant.model import STATE_NAMES

#: Scenario sections, one per instance, in the order results list their columns.
INSTANCES = ("plant", "camera", "controller", "reference")
#: Model identifier of our FMU for each instance; the controller's comes from its id.
DEFAULT_FMUS = {"plant": "Pendulum3D", "camera": "Camera", "reference": "Reference"}
#: Our bridge to a controller outside the process, in the controller's place when a
#: scenario has a ``controller.remote`` section.
REMOTE_CONTROLLER = "RemoteController"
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


#: The double pendulum's loop (thesis 6.2, docs/double-pendulum.md): its plant and camera
#: in the loop's places, for the controllers registered with ``plant="DoublePendulum3D"``,
#: and the connections of the upper ball and the upper link's angles besides the loop's.
DOUBLE_PLANT = "DoublePendulum3D"
DOUBLE_FMUS = {"plant": DOUBLE_PLANT, "camera": "DoubleCamera"}
DOUBLE_CONNECTIONS = tuple(
    Connection(source, target)
    for source, target in (
        ("plant.ball_2_X", "camera.ball_2_X"),
        ("plant.ball_2_Y", "camera.ball_2_Y"),
        ("plant.ball_2_Z", "camera.ball_2_Z"),
        ("camera.psi_2", "controller.psi_2"),
        ("camera.vartheta_2", "controller.vartheta_2"),
    )
)


@dataclass(frozen=True)
class Share:
    """``target.parameter`` takes the sum of ``source``'s ``source_parameters``.

    One physical value, given once: the scenario sets it on the source (or leaves the
    source's default) and the target follows, unless the scenario sets it there too.
    """

    target: str
    parameter: str
    source: str
    source_parameters: tuple[str, ...]


#: What the instances share: the camera sees the plant's table, its own inclinations and
#: the rod length; the controllers' delay compensation (thesis 6.2) knows the camera's
#: sampling period and its latency (frame delay plus 6.2's transfer delay).
SHARED_PARAMETERS = (
    *(Share("camera", name, "plant", (name,)) for name in ("alpha", "beta", "theta", "gamma", "l")),
    # the double pendulum's camera sees both rods (declared by DoubleCamera only)
    *(Share("camera", name, "plant", (name,)) for name in ("l_1", "l_2")),
    Share("controller", "camera_period", "camera", ("period",)),
    Share("controller", "camera_delay", "camera", ("delay", "transfer_delay")),
)

#: The plant's states (scenario ``plant.initial``, FMU parameters ``<state>_0``); those of
#: the double pendulum add the upper link's.
PLANT_STATES = STATE_NAMES
DOUBLE_PLANT_STATES = DOUBLE_STATE_NAMES
#: The columns every run of the loop records, whichever FMUs it uses: the plant's state and
#: ball, the measurements, the voltages and the reference (what the direct-call baseline
#: records; ``cosim run`` records every output of every instance besides).
LOOP_COLUMNS = (
    "time",
    *(f"plant.{name}" for name in (*STATE_NAMES, "ball_X", "ball_Y", "ball_Z")),
    "camera.psi",
    "camera.vartheta",
    "camera.u",
    "camera.v",
    "controller.V_x",
    "controller.V_y",
    "reference.r_x",
    "reference.r_y",
)
#: The angles whose magnitude beyond the fall limit ends a run: the pendulum fell.
FALL_ANGLES = ("plant.psi", "plant.vartheta")
#: The double pendulum's: both links' angles.
DOUBLE_FALL_ANGLES = (*FALL_ANGLES, "plant.psi_2", "plant.vartheta_2")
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


def share_parameters(components: dict, tables: dict[str, dict]) -> None:
    """Apply :data:`SHARED_PARAMETERS` to the components' start values, in place.

    Parameters
    ----------
    components : dict
        Instance -> :class:`pendulum3d.cosim.scenario.Component`, with the start values the
        scenario set.
    tables : dict
        Instance -> its FMU's parameters (:class:`pendulum3d.cosim.fmu_archive.Parameter`
        by name, with their defaults).  Only our own FMUs receive shared values, and only
        parameters they declare.
    """
    for share in SHARED_PARAMETERS:
        target = components[share.target]
        if target.fmu is not None or share.parameter not in tables[share.target]:
            continue
        if share.parameter in target.start_values:
            continue
        values = components[share.source].start_values
        table = tables[share.source]
        parts = [
            values[name] if name in values else table[name].default
            for name in share.source_parameters
            if name in values or name in table
        ]
        if len(parts) == len(share.source_parameters) and None not in parts:
            target.start_values[share.parameter] = sum(parts) if len(parts) > 1 else parts[0]


def fall_limits(fall_limit: float, components: dict | None = None) -> list[Limit]:
    """The limits that end a run when the pendulum fell (``fall_limit`` [rad]): on the
    four angles when the plant of ``components`` is the double pendulum."""
    plant = (components or {}).get("plant")
    double = plant is not None and plant.model_identifier == DOUBLE_PLANT
    angles = DOUBLE_FALL_ANGLES if double else FALL_ANGLES
    return [Limit(angle, fall_limit, "the pendulum fell") for angle in angles]


def remote_limits(components: dict) -> list[Limit]:
    """The limit that ends a run whose remote controller was lost (the bridge's output
    ``lost`` turns 1 after its ``lost_after`` misses in a row): ``stop_reason:
    remote_lost``; none for a controller in the process."""
    controller = components.get("controller")
    if controller is None or controller.model_identifier != REMOTE_CONTROLLER:
        return []
    return [Limit("controller.lost", 0.5, "the remote controller was lost", "remote_lost")]


def camera_period(values: dict, step: float) -> float | None:
    """The camera's communication period from its parameter ``values`` (defaults included).

    The camera is a sampled instance (:class:`pendulum3d.cosim.master.InstanceSpec`): each
    measurement reaches the controller from the communication point at which it becomes
    visible on, never within the step before.  Its frame period when its latency is a
    whole number (one or more) of frames; the master ``step`` [s] when it is no whole
    number (e.g. with 6.2's 1 ms transfer delay).  Without latency, None: a fast instance,
    whose frame taken at ``t`` Gauss-Seidel passes on to the controller within the step
    from ``t`` (as a sampled instance it would be seen one step later).  The values at the
    frame instants are the same in every case.
    """
    period = values.get("period")
    if period is None:
        return None
    latency = values.get("delay", 0.0) + values.get("transfer_delay", 0.0)
    if latency == 0.0:
        return None
    frames = latency / period
    return period if abs(frames - round(frames)) < 1e-9 else step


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
