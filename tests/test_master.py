"""The master's ordering, multi-rate publishing and fault handling on a small test system."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pendulum3d.cosim.fmi import EXTRACTIONS, Extractions
from pendulum3d.cosim.master import Connection, InstanceSpec, Limit, Master

STEP = 0.001


def _run(test_fmus, algorithm, stop=0.02, hold_values=None, slow_period=0.004, limits=()):
    instances = [
        InstanceSpec("source", test_fmus["RampSource"], {"slope": 2.0}),
        InstanceSpec("hold", test_fmus["SampleHold"], dict(hold_values or {})),
        InstanceSpec("slow", test_fmus["SampleHold"], {}, period=slow_period),
    ]
    connections = [Connection("source.y", "hold.u"), Connection("source.y", "slow.u")]
    master = Master(instances, connections, STEP, algorithm, output_interval=STEP, limits=limits)
    return master.run(stop)


def test_gauss_seidel_and_jacobi_differ_by_one_step(test_fmus):
    gauss_seidel = _run(test_fmus, "gauss-seidel")
    jacobi = _run(test_fmus, "jacobi")
    time = gauss_seidel.columns["time"]
    np.testing.assert_allclose(time, np.arange(21) * STEP, atol=1e-12)
    # the source is ahead of the hold in the order: Gauss-Seidel passes its new output on
    # within the macro step, Jacobi one macro step later
    np.testing.assert_allclose(gauss_seidel.columns["hold.y"], 2.0 * time, atol=1e-12)
    np.testing.assert_allclose(jacobi.columns["hold.y"][1:], 2.0 * time[:-1], atol=1e-12)
    np.testing.assert_allclose(
        gauss_seidel.columns["hold.y"][1:] - jacobi.columns["hold.y"][1:], 2.0 * STEP, atol=1e-12
    )


@pytest.mark.parametrize("algorithm, seen", [("gauss-seidel", 1), ("jacobi", 0)])
def test_slow_instance_publishes_at_the_end_of_its_period(test_fmus, algorithm, seen):
    result = _run(test_fmus, algorithm, slow_period=0.004)
    time, slow = result.columns["time"], result.columns["slow.y"]
    for k, t in enumerate(time):
        last_step_start = 0.004 * (np.floor(t / 0.004 + 1e-9) - 1)  # doStep(t0, 0.004) ...
        expected = 0.0 if last_step_start < 0 else 2.0 * (last_step_start + seen * STEP)
        assert slow[k] == pytest.approx(expected, abs=1e-12), f"t = {t}"  # ... visible at t0+H
    assert result.columns["slow.steps"][-1] == pytest.approx(5.0)  # doStep at 0, 4, ..., 16 ms


@pytest.mark.parametrize("period, late", [(None, 0), (STEP, 1)])
def test_an_instance_given_a_period_of_one_step_publishes_at_its_end(test_fmus, period, late):
    """Given a period, even the master step, an instance is sampled: what it outputs at the
    end of a step reaches the next instance in the Gauss-Seidel order only from then on
    (the camera with a latency of no whole number of frames), not within the step."""
    instances = [
        InstanceSpec("source", test_fmus["RampSource"], {"slope": 2.0}),
        InstanceSpec("middle", test_fmus["SampleHold"], {}, period=period),
        InstanceSpec("last", test_fmus["SampleHold"], {}),
    ]
    connections = [Connection("source.y", "middle.u"), Connection("middle.y", "last.u")]
    result = Master(instances, connections, STEP, "gauss-seidel", output_interval=STEP).run(0.01)
    time = result.columns["time"]
    np.testing.assert_allclose(result.columns["middle.y"], 2.0 * time, atol=1e-12)
    np.testing.assert_allclose(
        result.columns["last.y"][1:], 2.0 * (time[1:] - late * STEP), atol=1e-12
    )


def test_fmu_error_stops_cleanly_with_results_so_far(test_fmus):
    result = _run(test_fmus, "gauss-seidel", hold_values={"fail_at": 0.0105})
    assert result.stop.kind == "fmu_error"
    assert "hold" in result.stop.message and "fmi2DoStep" in result.stop.message
    assert result.stop.time == pytest.approx(0.011)
    assert result.columns["time"][-1] == pytest.approx(0.011)


def test_nan_stops_the_run_and_says_which_signal(test_fmus):
    result = _run(test_fmus, "gauss-seidel", hold_values={"nan_at": 0.005})
    assert result.stop.kind == "nan"
    assert "hold.y" in result.stop.message
    assert result.stop.time == pytest.approx(0.006)
    assert np.isnan(result.columns["hold.y"][-1])
    assert np.isfinite(result.columns["hold.y"][:-1]).all()


def test_limit_stops_the_run(test_fmus):
    result = _run(test_fmus, "gauss-seidel", limits=[Limit("source.y", 0.015, "ramp too high")])
    assert result.stop.kind == "limit"
    assert result.stop.time == pytest.approx(0.008)  # 2 * 0.008 = 0.016 > 0.015
    assert "ramp too high" in result.stop.message


def test_step_must_divide_the_periods(test_fmus):
    with pytest.raises(ValueError, match="whole multiple"):
        _run(test_fmus, "gauss-seidel", slow_period=0.0025)


def test_extraction_folders_are_reused_but_never_shared(test_fmus, tmp_path):
    archive = tmp_path / "RampSource.fmu"
    archive.write_bytes(test_fmus["RampSource"].read_bytes())
    extractions = Extractions()
    first, second = extractions.take(archive), extractions.take(archive)
    assert first != second  # two live instances: two copies of the binary
    assert (Path(first) / "modelDescription.xml").is_file()
    extractions.give_back(archive, first)
    assert extractions.take(archive) == first  # a closed instance's folder, not unzipped again
    extractions.give_back(archive, first)
    stat = archive.stat()
    os.utime(archive, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))  # "rebuilt"
    third = extractions.take(archive)
    assert third not in (first, second) and not Path(first).exists()
    extractions.give_back(archive, third)
    extractions.clear()
    assert not Path(third).exists()


def test_runs_on_reused_extractions_equal_the_first(test_fmus):
    first = _run(test_fmus, "gauss-seidel")
    assert EXTRACTIONS._free[test_fmus["SampleHold"].resolve()][1]  # given back, not removed
    again = _run(test_fmus, "gauss-seidel")
    for name, values in first.columns.items():
        np.testing.assert_array_equal(again.columns[name], values, err_msg=name)


def test_a_run_leaves_no_extraction_behind(tmp_path):
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    completed = subprocess.run(
        [sys.executable, "-m", "pendulum3d.cosim.cli", "run", "regulation", "--stop-time",
         "0.05", "--out", str(tmp_path / "out")],
        capture_output=True, text=True, env={**os.environ, "TMPDIR": str(scratch)},
    )  # fmt: skip
    assert completed.returncode == 0, completed.stderr
    assert list(scratch.iterdir()) == []
