"""The command line's overrides of a scenario: --controller, --stop-time, --algorithm."""

from __future__ import annotations

from pendulum3d.cosim.master import ALGORITHMS
from pendulum3d.cosim.scenario.schema import ScenarioError, mapping, number


def apply_overrides(
    document: dict,
    source: str,
    controller: str | None = None,
    stop_time: float | None = None,
    algorithm: str | None = None,
) -> dict:
    """A copy of the scenario ``document`` with the overrides applied.

    The overridden keys are checked here, so a bad value names the option, not the file.
    """
    document = dict(document)
    if stop_time is not None:
        number("command line", "--stop-time", stop_time, positive=True)
        document["stop_time"] = stop_time
    if algorithm is not None:
        if algorithm not in ALGORITHMS:
            raise ScenarioError("command line", "--algorithm", algorithm, " or ".join(ALGORITHMS))
        document["algorithm"] = algorithm
    if controller is not None:
        section = mapping(source, "controller", document.get("controller") or {})
        document["controller"] = {
            "name": controller,
            **{key: value for key, value in section.items() if key != "name"},
        }
    return document
