"""The controllers of thesis chapter 4: identifiers, design functions, laws, problem class.

Each entry holds the design function and the control-law class themselves, so every caller
of ``design_state_feedback`` can be found by searching for the name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pendulum3d.controllers.double_state_feedback import (
    DoubleStateFeedbackLaw,
    design_double_state_feedback,
    design_double_state_feedback_tracking,
)
from pendulum3d.controllers.feedback_linearization import (
    FeedbackLinearizationLaw,
    FeedbackLinearizationMracLaw,
    design_feedback_linearization,
    design_feedback_linearization_mrac,
)
from pendulum3d.controllers.mpc import MpcLaw, design_mpc
from pendulum3d.controllers.mrac import MracLaw, MracTrackingLaw, design_mrac, design_mrac_tracking
from pendulum3d.controllers.pid import PidLaw, design_pid
from pendulum3d.controllers.robust_tracking import RobustTrackingLaw, design_robust_tracking
from pendulum3d.controllers.state_feedback import (
    StateFeedbackLaw,
    design_state_feedback,
    design_state_feedback_tracking,
)
from pendulum3d.controllers.universal_tracking import (
    UniversalTrackingLaw,
    design_universal_tracking,
)

PROBLEMS = ("regulation", "tracking")


@dataclass(frozen=True)
class ControllerInfo:
    """One controller.

    Attributes
    ----------
    id : str
        Stable identifier used in scenario files and on the command line.
    model_identifier : str
        Its FMU's model identifier (also the FMU file name and the slave class name).
    design : callable
        ``design(**options) -> dict`` of gain arrays, from the thesis's weights; the
        build bakes its result into the FMU's parameters.
    law : type
        The control law, with ``reset()`` and
        ``step(psi, vartheta, x, y, r_x, r_y, h) -> (V_x, V_y)``.
    section : str
        Thesis section that defines the controller (or, for those beyond the thesis, the
        section whose method it extends: 6.2 for ``mpc``, 4.1.3 for ``universal_tracking``).
    problem : {"regulation", "tracking"}
        The control problem of 4.2 the controller was designed for.
    title : str
        Human-readable name as in the thesis's figure legends.
    plant : str
        Model identifier of the plant FMU the controller balances: ``Pendulum3D``, or
        ``DoublePendulum3D`` for the double pendulum's controllers, whose law's ``step``
        takes the upper link's angles ``psi_2, vartheta_2`` after ``vartheta``.
    """

    id: str
    model_identifier: str
    design: Callable[..., dict]
    law: type
    section: str
    problem: str
    title: str
    plant: str = "Pendulum3D"


CONTROLLERS: dict[str, ControllerInfo] = {
    info.id: info
    for info in (
        ControllerInfo("pid", "Pid", design_pid, PidLaw, "4.2.1.1", "regulation", "PID"),
        ControllerInfo(
            "state_feedback",
            "StateFeedback",
            design_state_feedback,
            StateFeedbackLaw,
            "4.2.1.2",
            "regulation",
            "State Feedback",
        ),
        ControllerInfo(
            "feedback_linearization",
            "FeedbackLinearization",
            design_feedback_linearization,
            FeedbackLinearizationLaw,
            "4.2.1.3",
            "regulation",
            "Non-linear",
        ),
        ControllerInfo("mrac", "Mrac", design_mrac, MracLaw, "4.2.1.4", "regulation", "MRAC"),
        ControllerInfo(
            "state_feedback_tracking",
            "StateFeedbackTracking",
            design_state_feedback_tracking,
            StateFeedbackLaw,
            "4.2.2.1",
            "tracking",
            "State Feedback",
        ),
        ControllerInfo(
            "mrac_tracking",
            "MracTracking",
            design_mrac_tracking,
            MracTrackingLaw,
            "4.2.2.2",
            "tracking",
            "MRAC",
        ),
        ControllerInfo(
            "robust_tracking",
            "RobustTracking",
            design_robust_tracking,
            RobustTrackingLaw,
            "4.2.2.3",
            "tracking",
            "Robust Tracking",
        ),
        ControllerInfo(
            "feedback_linearization_mrac",
            "FeedbackLinearizationMrac",
            design_feedback_linearization_mrac,
            FeedbackLinearizationMracLaw,
            "4.2.2.4",
            "tracking",
            "Non-linear-MRAC",
        ),
        ControllerInfo("mpc", "Mpc", design_mpc, MpcLaw, "6.2", "tracking", "MPC"),
        ControllerInfo(
            "universal_tracking",
            "UniversalTracking",
            design_universal_tracking,
            UniversalTrackingLaw,
            "4.1.3",
            "tracking",
            "Universal Tracking",
        ),
        ControllerInfo(
            "double_state_feedback",
            "DoubleStateFeedback",
            design_double_state_feedback,
            DoubleStateFeedbackLaw,
            "6.2",
            "regulation",
            "Double State Feedback",
            "DoublePendulum3D",
        ),
        ControllerInfo(
            "double_state_feedback_tracking",
            "DoubleStateFeedbackTracking",
            design_double_state_feedback_tracking,
            DoubleStateFeedbackLaw,
            "6.2",
            "tracking",
            "Double State Feedback",
            "DoublePendulum3D",
        ),
    )
}


def controller_title(controller_id: str) -> str:
    """The label of a controller in plots: the thesis's name of one of :data:`CONTROLLERS`,
    else ``controller_id`` itself (a user's own law or FMU)."""
    info = CONTROLLERS.get(controller_id)
    return controller_id if info is None else info.title
