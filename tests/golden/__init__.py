"""Golden trajectories: every shipped scenario with every controller, recorded once.

The files here are *golden files*: they hold what the package computed when they were
written, not an independent truth.  They exist to prove that a restructuring or a new
option changes no number: ``tests/test_golden_trajectories.py`` reruns each case and
compares every recorded column to the last bit (a SHA-256 of its float64 bytes), and the
1-s samples kept beside the digests say by how much a column moved when it did.

Beside the cases, the file records the versions of the libraries that compute the numbers
(:data:`LIBRARIES`): a golden test that fails names those that differ here, and
``constraints.txt`` at the repository's top holds the versions known to reproduce.

Regenerate (only when a change of numbers is intended, and say so in the commit)::

    python -m tests.golden            # compare and print what changed
    python -m tests.golden --write    # rewrite trajectories.json
"""

from __future__ import annotations

import hashlib
import json
import platform
from importlib.metadata import version
from pathlib import Path

import numpy as np

GOLDEN_FILE = Path(__file__).resolve().parent / "trajectories.json"
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
#: Every scenario shipped with the 0.1.0 loop (newer scenarios get their own tests).
GOLDEN_SCENARIOS = ("regulation", "circle_ramp", "circle_ramp_varying", "tilted")
#: The eight controllers of thesis chapter 4.
GOLDEN_CONTROLLERS = (
    "pid",
    "state_feedback",
    "feedback_linearization",
    "mrac",
    "state_feedback_tracking",
    "mrac_tracking",
    "robust_tracking",
    "feedback_linearization_mrac",
)
#: Metrics that depend on the machine, not on the trajectory.
MACHINE_METRICS = ("wall_time_s", "realtime_factor")
#: The distributions whose code computes the numbers (designs, frames, integration).
LIBRARIES = ("numpy", "scipy", "control", "opencv-python-headless", "fmpy", "pythonfmu", "h5py")


def library_versions() -> dict[str, str]:
    """Python's and each of :data:`LIBRARIES`' version, as installed here."""
    return {"python": platform.python_version(), **{name: version(name) for name in LIBRARIES}}


def version_differences(recorded: dict[str, str]) -> list[str]:
    """``name recorded -> here`` for every library whose version is not the recording's."""
    here = library_versions()
    return [
        f"{name} {recorded.get(name)} -> {here.get(name)}"
        for name in sorted(set(recorded) | set(here))
        if recorded.get(name) != here.get(name)
    ]


def digest(values: np.ndarray) -> str:
    """SHA-256 of a column's float64 bytes: equal digests mean bit-identical columns."""
    return hashlib.sha256(np.ascontiguousarray(values, dtype=np.float64).tobytes()).hexdigest()


def record(columns: dict[str, np.ndarray], metrics: dict) -> dict:
    """What the golden file keeps of one run: digests, 1-s samples and the metrics."""
    time = columns["time"]
    every = max(1, int(round(1.0 / (time[1] - time[0])))) if len(time) > 1 else 1
    return {
        "rows": len(time),
        "digests": {name: digest(values) for name, values in columns.items()},
        "samples": {name: values[::every].tolist() for name, values in columns.items()},
        "metrics": {k: v for k, v in metrics.items() if k not in MACHINE_METRICS},
    }


def run_case(scenario: str, controller: str) -> dict:
    """Run one case through the FMUs and return its :func:`record`."""
    from pendulum3d.cosim.run import run_scenario

    result = run_scenario(SCENARIOS / f"{scenario}.yaml", controller=controller, write=False)
    return record(result.columns, result.metrics)


def case_key(scenario: str, controller: str) -> str:
    return f"{scenario}/{controller}"


def load() -> dict:
    """The golden file: ``{"versions": library_versions(), "cases": {case_key: record}}``."""
    return json.loads(GOLDEN_FILE.read_text())


def differences(golden: dict, fresh: dict) -> list[str]:
    """Lines saying what changed between a golden record and a fresh one (empty if equal)."""
    lines = []
    if golden["rows"] != fresh["rows"]:
        lines.append(f"rows {golden['rows']} -> {fresh['rows']}")
    for name in sorted(set(golden["digests"]) | set(fresh["digests"])):
        if name not in fresh["digests"]:
            lines.append(f"{name}: column gone")
        elif name not in golden["digests"]:
            lines.append(f"{name}: new column")
        elif golden["digests"][name] != fresh["digests"][name]:
            old = np.asarray(golden["samples"][name])
            new = np.asarray(fresh["samples"][name])
            n = min(len(old), len(new))
            moved = float(np.max(np.abs(old[:n] - new[:n]))) if n else float("nan")
            lines.append(f"{name}: differs (largest change at the 1-s samples {moved:.3g})")
    for name in sorted(set(golden["metrics"]) | set(fresh["metrics"])):
        if golden["metrics"].get(name) != fresh["metrics"].get(name):
            lines.append(
                f"metrics.{name}: {golden['metrics'].get(name)!r} -> {fresh['metrics'].get(name)!r}"
            )
    return lines
