"""The list of the package's FMUs, declared once: everything else loops over it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pendulum3d.controllers.registry import CONTROLLERS, ControllerInfo

#: This folder: ``<ModelIdentifier>/`` per FMU beside the glue modules.
FMUS_ROOT = Path(__file__).resolve().parent
#: The glue every FMU bundles, beside its shell (``pendulum3d/fmus/<file>`` in resources).
GLUE_FILES = ("glue.py", "controller.py")


@dataclass(frozen=True)
class FmuSource:
    """What one FMU is made of.

    Attributes
    ----------
    model_identifier : str
        FMU model identifier, slave class name and file stem (``Pendulum3D``).
    shell : str
        The shell's file name in ``fmus/<model_identifier>/``; shell module names are
        unique, since every pythonfmu slave of a process shares one interpreter.
    packages : tuple of str
        The model packages the shell imports (``plant``, ``camera``, ``controllers``),
        bundled into the FMU's resources as ``pendulum3d.<package>``.
    controller : ControllerInfo or None
        For controller FMUs, the controller whose design the build bakes in.
    glue : tuple of str
        The glue modules of ``fmus/`` it bundles (``pendulum3d/fmus/<file>`` in resources).
    resource_files : tuple of (Path, str)
        Further Python files, each with its path inside ``resources/`` (a user's control
        law); their imports of ``pendulum3d.`` are renamed as the bundled modules' are.
    """

    model_identifier: str
    shell: str
    packages: tuple[str, ...]
    controller: ControllerInfo | None = None
    glue: tuple[str, ...] = GLUE_FILES
    resource_files: tuple[tuple[Path, str], ...] = ()

    @property
    def folder(self) -> Path:
        """``fmus/<model_identifier>/``: shell, readme and reference result."""
        return FMUS_ROOT / self.model_identifier

    @property
    def shell_path(self) -> Path:
        return self.folder / self.shell

    @property
    def file_name(self) -> str:
        """The built FMU's file name (``Pendulum3D.fmu``)."""
        return f"{self.model_identifier}.fmu"


FMUS: dict[str, FmuSource] = {
    source.model_identifier: source
    for source in (
        FmuSource("Pendulum3D", "pendulum3d_plant.py", ("plant",)),
        FmuSource("DoublePendulum3D", "pendulum3d_double_plant.py", ("plant",)),
        FmuSource("Camera", "pendulum3d_camera.py", ("camera", "plant")),
        FmuSource("DoubleCamera", "pendulum3d_double_camera.py", ("camera", "plant")),
        FmuSource("Reference", "pendulum3d_reference.py", ("controllers",)),
        FmuSource("AngleFilter", "pendulum3d_angle_filter.py", ("camera",)),
        FmuSource("RemoteController", "pendulum3d_remote_controller.py", ("remote",)),
        *(
            FmuSource(info.model_identifier, f"pendulum3d_{info.id}.py", ("controllers",), info)
            for info in CONTROLLERS.values()
        ),
    )
}


def slave_classes() -> dict[str, type]:
    """Model identifier -> the shell's slave class, imported into this process.

    For the direct-call baseline, which runs the shells' own initialisation and then their
    pure models without FMI; importing the shells pulls in pythonfmu and OpenCV.
    """
    from pendulum3d.fmus.AngleFilter.pendulum3d_angle_filter import AngleFilter
    from pendulum3d.fmus.Camera.pendulum3d_camera import Camera
    from pendulum3d.fmus.DoubleCamera.pendulum3d_double_camera import DoubleCamera
    from pendulum3d.fmus.DoublePendulum3D.pendulum3d_double_plant import DoublePendulum3D
    from pendulum3d.fmus.DoubleStateFeedback.pendulum3d_double_state_feedback import (
        DoubleStateFeedback,
    )
    from pendulum3d.fmus.DoubleStateFeedbackTracking.pendulum3d_double_state_feedback_tracking import (  # noqa: E501
        DoubleStateFeedbackTracking,
    )
    from pendulum3d.fmus.FeedbackLinearization.pendulum3d_feedback_linearization import (
        FeedbackLinearization,
    )
    from pendulum3d.fmus.FeedbackLinearizationMrac.pendulum3d_feedback_linearization_mrac import (
        FeedbackLinearizationMrac,
    )
    from pendulum3d.fmus.Mpc.pendulum3d_mpc import Mpc
    from pendulum3d.fmus.Mrac.pendulum3d_mrac import Mrac
    from pendulum3d.fmus.MracTracking.pendulum3d_mrac_tracking import MracTracking
    from pendulum3d.fmus.Pendulum3D.pendulum3d_plant import Pendulum3D
    from pendulum3d.fmus.Pid.pendulum3d_pid import Pid
    from pendulum3d.fmus.Reference.pendulum3d_reference import Reference
    from pendulum3d.fmus.RemoteController.pendulum3d_remote_controller import RemoteController
    from pendulum3d.fmus.RobustTracking.pendulum3d_robust_tracking import RobustTracking
    from pendulum3d.fmus.StateFeedback.pendulum3d_state_feedback import StateFeedback
    from pendulum3d.fmus.StateFeedbackTracking.pendulum3d_state_feedback_tracking import (
        StateFeedbackTracking,
    )
    from pendulum3d.fmus.UniversalTracking.pendulum3d_universal_tracking import (
        UniversalTracking,
    )

    classes = (
        Pendulum3D, Camera, Reference, Pid, StateFeedback, FeedbackLinearization, Mrac,
        StateFeedbackTracking, MracTracking, RobustTracking, FeedbackLinearizationMrac, Mpc,
        UniversalTracking, AngleFilter, RemoteController, DoublePendulum3D,
        DoubleCamera, DoubleStateFeedback, DoubleStateFeedbackTracking,
    )  # fmt: skip
    return {slave.__name__: slave for slave in classes}
