"""Our FMUs in a host that is not a Python process: a small C program (tests/c_host/).

The program is compiled with the system C compiler, dlopen()s the FMU binary and runs
instantiate / setupExperiment / enter and exit initialisation / doStep x N / getReal /
terminate.  The values it reads must equal those fmpy reads from the same FMU.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import pytest
import pythonfmu

from pendulum3d.cosim.build import build_fmu
from pendulum3d.cosim.native import LINUX_BINARY, PYGLOBAL_LIBRARY, patchelf_executable

HOST_SOURCE = Path(__file__).resolve().parent / "c_host" / "fmu_host.c"
STEP = 0.001
STEPS = 200
#: The host's whole environment: only PYTHONHOME, as the README says an external tool needs
#: (pythonfmu names the embedded interpreter "./PythonFMU", so Python cannot find its prefix
#: from the executable); no PYTHONPATH, no LD_LIBRARY_PATH (the binary's RUNPATH finds
#: libpython).
BARE_ENVIRONMENT = {"PATH": "/usr/bin:/bin", "LANG": "C.UTF-8", "PYTHONHOME": sys.base_prefix}

pytestmark = pytest.mark.skipif(
    not os.path.isdir("/proc") or shutil.which("cc") is None, reason="needs Linux and a C compiler"
)


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    executable = tmp_path_factory.mktemp("c-host") / "fmu_host"
    subprocess.run(
        [
            "cc",
            "-std=c99",
            "-O2",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-o",
            str(executable),
            str(HOST_SOURCE),
            "-ldl",
        ],
        check=True,
    )
    return executable


def _extract(fmu: Path, folder: Path):
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    return fmpy.read_model_description(str(fmu))


def _run_host(host: Path, folder: Path, description, start: dict, read: list[str], mode="global"):
    references = {v.name: v.valueReference for v in description.modelVariables}
    binary = folder / LINUX_BINARY.format(model_identifier=description.coSimulation.modelIdentifier)
    arguments = [
        str(host),
        mode,
        str(binary),
        description.guid,
        (folder / "resources").as_uri(),
        repr(STEP),
        str(STEPS),
    ]
    for name, value in start.items():
        arguments += ["set", str(references[name]), repr(value)]
    for name in read:
        arguments += ["get", str(references[name])]
    return subprocess.run(
        arguments, capture_output=True, text=True, env=BARE_ENVIRONMENT, cwd=folder, timeout=120
    )


def _values(done, description, read: list[str]) -> dict[str, float]:
    assert done.returncode == 0, done.stderr
    lines = done.stdout.split()
    assert lines[-1] == "ok"
    names = {v.valueReference: v.name for v in description.modelVariables}
    pairs = done.stdout.splitlines()[:-1]
    return {names[int(vr)]: float(value) for vr, value in (line.split() for line in pairs)}


def _fmpy_values(fmu: Path, start: dict, read: list[str]) -> dict[str, float]:
    result = fmpy.simulate_fmu(
        str(fmu),
        stop_time=STEP * STEPS,
        step_size=STEP,
        output_interval=STEP * STEPS,
        start_values=start,
        output=read,
    )
    return {name: float(result[name][-1]) for name in read}


@pytest.mark.parametrize("mode", ["local", "global"])  # RTLD_LOCAL as FMI Library and fmi4c
@pytest.mark.parametrize(
    "model, start, read",
    [
        # the plant imports numpy (extension modules resolve against the host's libpython)
        ("Pendulum3D", {"psi_0": 0.03, "vartheta_0": -0.02}, ["psi", "vartheta", "x", "ball_X"]),
        ("Reference", {"ramp_start": 0.0, "ramp_rate": 0.1}, ["r_x", "r_y"]),
    ],
)
def test_c_host_steps_the_fmu_and_reads_what_fmpy_reads(
    host, tmp_path, fmu_dir, model, start, read, mode
):
    fmu = build_fmu(model, fmu_dir)
    description = _extract(fmu, tmp_path)
    done = _run_host(host, tmp_path, description, start, read, mode)
    theirs = _values(done, description, read)
    ours = _fmpy_values(fmu, start, read)
    assert set(theirs) == set(read)
    for name in read:
        assert math.isfinite(theirs[name])
        assert theirs[name] == pytest.approx(ours[name], rel=1e-12, abs=1e-15), name
    if model == "Pendulum3D":
        assert abs(theirs["psi"]) > 0.03  # it fell a little in 0.2 s: the steps were taken
    else:
        assert theirs["r_x"] == pytest.approx(0.1 * STEP * STEPS, rel=1e-9)  # Table 4.1's ramp


def test_the_unpatched_pythonfmu_binary_does_not_load(host, tmp_path, fmu_dir):
    """What the build's libpython NEEDED entry fixes.

    Upstream: https://github.com/NTNU-IHB/PythonFMU/issues/192 and /202.
    """
    fmu = build_fmu("Reference", fmu_dir)
    description = _extract(fmu, tmp_path)
    original = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64"
    binary = tmp_path / LINUX_BINARY.format(model_identifier="Reference")
    shutil.copy2(original / "libpythonfmu-export.so", binary)
    done = _run_host(host, tmp_path, description, {}, ["r_x"])
    assert done.returncode == 1
    assert "undefined symbol" in done.stderr


def test_without_the_pyglobal_companion_only_rtld_global_hosts_load_it(host, tmp_path, fmu_dir):
    """What binaries/linux64/libpendulum3d_pyglobal.so adds: RTLD_LOCAL hosts."""
    fmu = build_fmu("Reference", fmu_dir)
    description = _extract(fmu, tmp_path)
    binary = tmp_path / LINUX_BINARY.format(model_identifier="Reference")
    subprocess.run(
        [patchelf_executable(), "--remove-needed", PYGLOBAL_LIBRARY, str(binary)], check=True
    )
    local = _run_host(host, tmp_path, description, {}, ["r_x"], mode="local")
    assert local.returncode == 1
    assert "undefined symbol" in local.stderr  # an extension module of the standard library
    assert _run_host(host, tmp_path, description, {}, ["r_x"], mode="global").returncode == 0
