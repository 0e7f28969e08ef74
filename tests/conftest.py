"""Shared fixtures: FMUs built once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

from pendulum3d.cosim.build import build_source, default_fmu_dir
from pendulum3d.fmus.catalogue import FmuSource

TESTS = Path(__file__).resolve().parent
SCENARIOS = TESTS.parent / "scenarios"


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    """The package's FMU folder; ``cosim.run`` builds what is missing or stale into it."""
    return default_fmu_dir()


@pytest.fixture(scope="session")
def test_fmus(tmp_path_factory) -> dict[str, Path]:
    """The master's small test system (tests/fmus): a ramp source and a sample-and-hold."""
    out = tmp_path_factory.mktemp("test-fmus")
    specs = [
        FmuSource("RampSource", str(TESTS / "fmus" / "ramp_source_fmu.py"), ()),
        FmuSource("SampleHold", str(TESTS / "fmus" / "sample_hold_fmu.py"), ()),
    ]
    return {spec.model_identifier: build_source(spec, out, force=True)[0] for spec in specs}


def pytest_terminal_summary(terminalreporter, config):
    """The order's seed also under ``-q`` (CI), where pytest-randomly's header is not shown."""
    if config.pluginmanager.hasplugin("randomly"):
        seed = config.getoption("randomly_seed")
        terminalreporter.write_line(
            f"test order shuffled by pytest-randomly, seed {seed} "
            f"(replay: python -m pytest -p randomly --randomly-seed={seed})"
        )
