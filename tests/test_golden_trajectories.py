"""Golden files: every shipped scenario with every controller, bit-identical to its record.

These tests compare against golden files (``tests/golden/trajectories.json``), which hold
what the package computed when they were written, not an independent truth: they catch
any change of numbers, intended or not.  A failure names the libraries whose versions
differ from the recording's (``pip install -c constraints.txt -e ".[test]"`` installs
those).  When a change of numbers is intended, ``python -m tests.golden`` prints what
changed and ``--write`` records the new numbers.
"""

from __future__ import annotations

import pytest

from tests.golden import (
    GOLDEN_CONTROLLERS,
    GOLDEN_SCENARIOS,
    case_key,
    differences,
    library_versions,
    load,
    run_case,
    version_differences,
)

GOLDEN = load()


@pytest.mark.parametrize("scenario", GOLDEN_SCENARIOS)
@pytest.mark.parametrize("controller", GOLDEN_CONTROLLERS)
def test_golden_trajectories_are_bit_identical(scenario, controller, fmu_dir):
    """Every recorded column of the run equals the golden file's to the last bit."""
    fresh = run_case(scenario, controller)
    changed = differences(GOLDEN["cases"][case_key(scenario, controller)], fresh)
    versions = version_differences(GOLDEN["versions"])
    cause = (
        "recorded with other versions: " + "; ".join(versions)
        if versions
        else "the library versions are the recording's"
    )
    assert not changed, f"{case_key(scenario, controller)} changed ({cause}):\n" + "\n".join(
        changed
    )


def test_a_failure_names_the_libraries_whose_versions_differ_from_the_recording():
    from importlib.metadata import version

    recorded = {**library_versions(), "numpy": "0.0.1"}
    del recorded["scipy"]
    assert version_differences(recorded) == [
        f"numpy 0.0.1 -> {version('numpy')}",
        f"scipy None -> {version('scipy')}",
    ]
    assert version_differences(library_versions()) == []
