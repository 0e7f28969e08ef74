"""The controllers of thesis chapter 4: stable identifiers, FMU names and problem class."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ControllerInfo:
    """One controller FMU.

    Attributes
    ----------
    id : str
        Stable identifier used in scenario files and on the command line.
    model_identifier : str
        FMU model identifier (also the FMU file name and the slave class name).
    module : str
        Module of ``controllers`` holding the design function and the control law.
    section : str
        Thesis section that defines the controller.
    problem : {"regulation", "tracking"}
        The control problem of 4.2 the controller was designed for.
    title : str
        Human-readable name as in the thesis's figure legends.
    """

    id: str
    model_identifier: str
    module: str
    section: str
    problem: str
    title: str

    @property
    def script(self) -> str:
        """File name of the FMU shell inside ``controllers/``."""
        return f"{self.id}_fmu.py"


CONTROLLERS: dict[str, ControllerInfo] = {
    info.id: info
    for info in (
        ControllerInfo("pid", "Pid", "pid", "4.2.1.1", "regulation", "PID"),
        ControllerInfo(
            "state_feedback",
            "StateFeedback",
            "state_feedback",
            "4.2.1.2",
            "regulation",
            "State Feedback",
        ),
        ControllerInfo(
            "feedback_linearization",
            "FeedbackLinearization",
            "feedback_linearization",
            "4.2.1.3",
            "regulation",
            "Non-linear",
        ),
        ControllerInfo("mrac", "Mrac", "mrac", "4.2.1.4", "regulation", "MRAC"),
        ControllerInfo(
            "state_feedback_tracking",
            "StateFeedbackTracking",
            "state_feedback",
            "4.2.2.1",
            "tracking",
            "State Feedback",
        ),
        ControllerInfo(
            "mrac_tracking",
            "MracTracking",
            "mrac",
            "4.2.2.2",
            "tracking",
            "MRAC",
        ),
        ControllerInfo(
            "robust_tracking",
            "RobustTracking",
            "robust_tracking",
            "4.2.2.3",
            "tracking",
            "Robust Tracking",
        ),
        ControllerInfo(
            "feedback_linearization_mrac",
            "FeedbackLinearizationMrac",
            "feedback_linearization",
            "4.2.2.4",
            "tracking",
            "Non-linear-MRAC",
        ),
        ControllerInfo(
            "universal_tracking",
            "UniversalTracking",
            "universal_tracking",
            "new",
            "tracking",
            "Universal Tracking",
        ),
    )
}
