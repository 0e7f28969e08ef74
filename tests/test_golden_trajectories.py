"""Golden files: every shipped scenario with every controller, bit-identical to its record.

These tests compare against golden files (``tests/golden/trajectories.json``), which hold
what the package computed when they were written, not an independent truth: they catch
any change of numbers, intended or not.  When a change of numbers is intended,
``python -m tests.golden`` prints what changed and ``--write`` records the new numbers.
"""

from __future__ import annotations

import pytest

from tests.golden import (
    GOLDEN_CONTROLLERS,
    GOLDEN_SCENARIOS,
    case_key,
    differences,
    load,
    run_case,
)

GOLDEN = load()


@pytest.mark.parametrize("scenario", GOLDEN_SCENARIOS)
@pytest.mark.parametrize("controller", GOLDEN_CONTROLLERS)
def test_golden_trajectories_are_bit_identical(scenario, controller, fmu_dir):
    """Every recorded column of the run equals the golden file's to the last bit."""
    fresh = run_case(scenario, controller)
    changed = differences(GOLDEN[case_key(scenario, controller)], fresh)
    assert not changed, f"{case_key(scenario, controller)} changed:\n" + "\n".join(changed)
