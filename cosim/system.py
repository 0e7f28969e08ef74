"""The closed loop of DESIGN.md section 2: four instances and their connections."""

from __future__ import annotations

from cosim.master import Connection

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
