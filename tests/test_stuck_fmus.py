"""FMUs whose doStep never returns: Ctrl-C twice, SIGTERM, SIGHUP and ``--call-timeout``
end the run with the results so far, for an FMU stuck in Python code (pythonfmu) and one
stuck in native code (a C FMU compiled here from tests/c_fmus/stuck/)."""

from __future__ import annotations

import csv
import json
import os
import select
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
import yaml

from pendulum3d.cosim.build import build_source
from pendulum3d.fmus.catalogue import FmuSource

from .conftest import SCENARIOS, TESTS

STUCK_AT = 0.5  # s, the FMUs' default
#: Rows up to and with t = 0.5 s at 10 ms: the recording at t precedes the step at t.
ROWS = 51
#: Generous: the run starts in a few seconds, the watchdog acts within about 2 s.
PROCESS_TIMEOUT = 120


@pytest.fixture(scope="module")
def stuck_python(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("stuck-python")
    source = FmuSource("StuckPython", str(TESTS / "fmus" / "stuck_controller_fmu.py"), ())
    return build_source(source, out, force=True)[0]


@pytest.fixture(scope="module")
def stuck_native(tmp_path_factory) -> Path:
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler (cc) to build tests/c_fmus/stuck")
    sources = TESTS / "c_fmus" / "stuck"
    out = tmp_path_factory.mktemp("stuck-native")
    binary = out / "StuckNative.so"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(
        [compiler, "-shared", "-fPIC", "-O1", f"-I{headers}", str(sources / "stuck.c"),
         "-o", str(binary)],
        check=True,
    )  # fmt: skip
    fmu = out / "StuckNative.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.write(sources / "modelDescription.xml", "modelDescription.xml")
        archive.write(binary, "binaries/linux64/StuckNative.so")
    return fmu


@pytest.fixture(params=["python", "native"])
def stuck_fmu(request) -> Path:
    return request.getfixturevalue(f"stuck_{request.param}")


def _scenario(tmp_path, fmu: Path) -> Path:
    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document.update(stop_time=1000.0)
    document["camera"]["mode"] = "geometric"
    document["plant"]["initial"] = {"psi_deg": 0.0, "vartheta_deg": 0.0}  # at rest, 0 V
    document["controller"]["fmu"] = str(fmu)
    path = tmp_path / "stuck.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def _start(tmp_path, fmu, *options) -> tuple[subprocess.Popen, Path]:
    out = tmp_path / "out"
    command = [sys.executable, "-m", "pendulum3d.cosim", "run", str(_scenario(tmp_path, fmu))]
    process = subprocess.Popen(
        [*command, "--out", str(out), "--no-plot", *options],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    return process, out


def _wait_for(process: subprocess.Popen, text: str, seen: list[str]) -> None:
    """Read stderr lines (kept in ``seen``) until one holds ``text``."""
    while True:
        ready, _, _ = select.select([process.stderr], [], [], PROCESS_TIMEOUT)
        line = process.stderr.readline() if ready else ""
        if not line:
            pytest.fail(f"no line with {text!r} on stderr; got:\n{''.join(seen)}")
        seen.append(line)
        if text in line:
            return


def _finish(process: subprocess.Popen, seen: list[str]) -> str:
    """Wait for the end; everything the run wrote on stderr."""
    _, rest = process.communicate(timeout=PROCESS_TIMEOUT)
    return "".join(seen) + rest


def _check_partial_results(out: Path, stop_reason: str) -> None:
    """Complete files up to t = 0.5 s, swapped into place; the plant at rest (0 V)."""
    assert (out / ".cosim-run").is_file()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".out.")]  # no staging
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and metrics["stop_reason"] == stop_reason
    assert metrics["simulated_time_s"] == pytest.approx(STUCK_AT)
    with open(out / "results.csv", newline="") as file:
        rows = list(csv.reader(file))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    assert data.shape == (ROWS, len(header))
    np.testing.assert_allclose(data[:, 0], 0.01 * np.arange(ROWS), atol=1e-12)
    assert np.all(data[:, header.index("controller.V_x")] == 0.0)
    assert np.all(data[:, header.index("plant.psi")] == 0.0)  # upright, no voltage
    mat73 = pytest.importorskip("mat73", reason="mat73 reads MAT-file v7.3 (test extra)")
    content = mat73.loadmat(str(out / "results.mat"))
    np.testing.assert_allclose(content["time"], data[:, 0], atol=1e-12)
    np.testing.assert_allclose(content["plant"]["x"], data[:, header.index("plant.x")])


def test_second_ctrl_c_aborts_inside_the_stuck_call(tmp_path, stuck_fmu):
    process, out = _start(tmp_path, stuck_fmu)
    seen: list[str] = []
    _wait_for(process, f"stuck at t = {STUCK_AT:.3f} s", seen)
    process.send_signal(signal.SIGINT)
    _wait_for(process, "controller is inside fmi2DoStep since t = 0.5 s", seen)
    assert "press Ctrl-C again to abort" in seen[-1]
    process.send_signal(signal.SIGINT)
    error = _finish(process, seen)
    assert process.returncode == 130, error
    assert "aborted (second Ctrl-C): controller is inside fmi2DoStep since t = 0.5 s" in error
    assert "results up to then are kept" in error
    _check_partial_results(out, "aborted")


@pytest.mark.parametrize(
    ("signum", "code", "reason", "name"),
    [(signal.SIGTERM, 143, "terminated", "SIGTERM"), (signal.SIGHUP, 129, "hangup", "SIGHUP")],
)
def test_sigterm_and_sighup_end_the_stuck_call_at_once(
    tmp_path, stuck_fmu, processes, hangup_by_default, signum, code, reason, name
):
    """As a service manager ends it: one signal, the results so far, 128 + the signal."""
    process, out = _start(tmp_path, stuck_fmu)
    seen: list[str] = []
    _wait_for(process, f"stuck at t = {STUCK_AT:.3f} s", seen)
    process.send_signal(signum)
    error = _finish(process, seen)
    assert process.returncode == code, error
    line = f"cosim run: error: {reason} ({name}): controller is inside fmi2DoStep since t = 0.5 s"
    assert [e for e in error.splitlines() if e.startswith("cosim")] == [
        f"{line}; results up to then are kept"
    ]
    _check_partial_results(out, reason)
    assert processes.left() == []


def test_call_timeout_ends_the_run(tmp_path, stuck_fmu):
    process, out = _start(tmp_path, stuck_fmu, "--call-timeout", "1")
    error = _finish(process, [])
    assert process.returncode == 1, error
    assert "controller: fmi2DoStep did not return within the call timeout of 1 s" in error
    _check_partial_results(out, "fmu_timeout")
    metrics = json.loads((out / "metrics.json").read_text())
    assert "called at t = 0.5 s" in metrics["stop_message"]


def test_call_timeout_from_the_scenario(tmp_path, stuck_python):
    path = _scenario(tmp_path, stuck_python)
    document = yaml.safe_load(path.read_text())
    document["call_timeout"] = 1.0
    path.write_text(yaml.safe_dump(document))
    out = tmp_path / "from-scenario"
    completed = subprocess.run(
        [sys.executable, "-m", "pendulum3d.cosim", "run", str(path), "--out", str(out),
         "--no-plot"],
        capture_output=True, text=True, timeout=PROCESS_TIMEOUT, env=dict(os.environ),
    )  # fmt: skip
    assert completed.returncode == 1, completed.stderr
    assert yaml.safe_load((out / "scenario.yaml").read_text())["call_timeout"] == 1.0
    assert json.loads((out / "metrics.json").read_text())["stop_reason"] == "fmu_timeout"


@pytest.mark.parametrize("value", [0, -1.0, "soon", float("inf")])
def test_bad_call_timeout_is_one_line_exit_2(tmp_path, capsys, value):
    from pendulum3d.cosim.cli import main

    document = yaml.safe_load((SCENARIOS / "regulation.yaml").read_text())
    document["call_timeout"] = value
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(document))
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err.strip()
    assert "\n" not in error and f"{path}: call_timeout: {value!r} is not allowed: " in error
    assert main(["run", str(SCENARIOS / "regulation.yaml"), "--call-timeout", "0"]) == 2
    assert "--call-timeout: 0.0 is not allowed: a number > 0" in capsys.readouterr().err


def test_sigterm_writes_a_system_run_that_keeps_its_rows_in_memory(tmp_path, stuck_native):
    """``system.loop: none`` (as an SSP file's run): the rows so far written by the
    watchdog too, with the summary and exit 143."""
    document = {
        "name": "alone",
        "stop_time": 1000.0,
        "output_interval": 0.01,
        "system": {"loop": "none", "instances": {"controller": {"fmu": str(stuck_native)}}},
    }
    path = tmp_path / "alone.yaml"
    path.write_text(yaml.safe_dump(document))
    out = tmp_path / "out"
    process = subprocess.Popen(
        [sys.executable, "-m", "pendulum3d.cosim", "run", str(path), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    seen: list[str] = []
    _wait_for(process, f"stuck at t = {STUCK_AT:.3f} s", seen)
    process.send_signal(signal.SIGTERM)
    output, error = process.communicate(timeout=PROCESS_TIMEOUT)
    assert process.returncode == 143, error
    assert "terminated (SIGTERM): controller is inside fmi2DoStep since t = 0.5 s" in error
    assert f"results in {out}/" in output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["stop_reason"] == "terminated" and metrics["steps"] == 500
    table = np.loadtxt(out / "results.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 0], 0.01 * np.arange(ROWS), atol=1e-12)
