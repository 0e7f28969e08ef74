"""Our FMUs in a host that is not a Python process: a small C program (tests/c_host/).

The program is compiled with the system C compiler, dlopen()s one or more FMU binaries and
runs instantiate / setupExperiment / enter and exit initialisation / doStep x N / getReal /
terminate / free, then dlclose()s them and returns from main.  The values it reads must
equal those fmpy reads from the same FMU; under valgrind, two different FMUs of ours read
and write no memory they should not, up to the end of the process; the interpreter the
first FMU starts ends exactly once.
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

from pendulum3d.cosim import native
from pendulum3d.cosim.build import build_fmu, build_source
from pendulum3d.cosim.native import LINUX_BINARY, PYGLOBAL_LIBRARY
from pendulum3d.fmus.catalogue import FmuSource

from .conftest import TESTS

HOST_FOLDER = Path(__file__).resolve().parent / "c_host"
HOST_SOURCE = HOST_FOLDER / "fmu_host.c"
#: What valgrind reports in glibc's loader, not in our code: ld.so's strncmp reads whole
#: words past the end of a short string while it expands an extension module's RUNPATH.
VALGRIND_SUPPRESSIONS = HOST_FOLDER / "valgrind.supp"
STEP = 0.001
STEPS = 200
#: The host's whole environment: only PYTHONHOME, as the README says an external tool needs
#: (the embedded interpreter cannot find its prefix from the host's executable); no
#: PYTHONPATH, no LD_LIBRARY_PATH (the binary's RUNPATH finds libpython).
BARE_ENVIRONMENT = {"PATH": "/usr/bin:/bin", "LANG": "C.UTF-8", "PYTHONHOME": sys.base_prefix}
PLANT = ("Pendulum3D", {"psi_0": 0.03, "vartheta_0": -0.02}, ["psi", "vartheta", "x", "ball_X"])
REFERENCE = ("Reference", {"ramp_start": 0.0, "ramp_rate": 0.1}, ["r_x", "r_y"])

pytestmark = pytest.mark.skipif(
    not os.path.isdir("/proc") or shutil.which("cc") is None, reason="needs Linux and a C compiler"
)


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    executable = tmp_path_factory.mktemp("c-host") / "fmu_host"
    subprocess.run(
        ["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-o", str(executable)]
        + [str(HOST_SOURCE), "-ldl"],
        check=True,
    )
    return executable


def _extract(fmu: Path, folder: Path):
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    return fmpy.read_model_description(str(fmu))


def _fmu_arguments(folder: Path, description, start: dict, read: list[str]) -> list[str]:
    references = {v.name: v.valueReference for v in description.modelVariables}
    binary = folder / LINUX_BINARY.format(model_identifier=description.coSimulation.modelIdentifier)
    arguments = [str(binary), description.guid, (folder / "resources").as_uri()]
    for name, value in start.items():
        arguments += ["set", str(references[name]), repr(value)]
    for name in read:
        arguments += ["get", str(references[name])]
    return arguments + [";"]


def _run_host(host: Path, fmus: list[list[str]], mode="global", prefix=(), environment=None):
    arguments = [*prefix, str(host), mode, repr(STEP), str(STEPS)]
    for fmu in fmus:
        arguments += fmu
    return subprocess.run(
        arguments,
        capture_output=True,
        text=True,
        env={**BARE_ENVIRONMENT, **(environment or {})},
        timeout=600,
    )


def _values(done, descriptions, reads) -> list[dict[str, float]]:
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[-1] == "ok"
    values: list[dict[str, float]] = [{} for _ in descriptions]
    for line in lines[:-1]:
        index, vr, value = line.split()
        names = {v.valueReference: v.name for v in descriptions[int(index)].modelVariables}
        values[int(index)][names[int(vr)]] = float(value)
    for read, got in zip(reads, values, strict=True):
        assert set(got) == set(read)
    return values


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


def _assert_stepped(model: str, values: dict[str, float]) -> None:
    if model == "Pendulum3D":
        assert abs(values["psi"]) > 0.03  # it fell a little in 0.2 s: the steps were taken
    else:
        assert values["r_x"] == pytest.approx(0.1 * STEP * STEPS, rel=1e-9)  # Table 4.1's ramp


@pytest.mark.parametrize("mode", ["local", "global"])  # RTLD_LOCAL as FMI Library and fmi4c
@pytest.mark.parametrize("model, start, read", [PLANT, REFERENCE])
def test_c_host_steps_the_fmu_and_reads_what_fmpy_reads(
    host, tmp_path, fmu_dir, model, start, read, mode
):
    """The plant imports numpy: its extension modules resolve against libpython, which the
    binary links and makes global itself (no companion library in the archive)."""
    fmu = build_fmu(model, fmu_dir)
    with zipfile.ZipFile(fmu) as archive:
        assert not any(name.endswith(PYGLOBAL_LIBRARY) for name in archive.namelist())
    description = _extract(fmu, tmp_path)
    done = _run_host(host, [_fmu_arguments(tmp_path, description, start, read)], mode)
    (theirs,) = _values(done, [description], [read])
    ours = _fmpy_values(fmu, start, read)
    for name in read:
        assert math.isfinite(theirs[name])
        assert theirs[name] == pytest.approx(ours[name], rel=1e-12, abs=1e-15), name
    _assert_stepped(model, theirs)


def _two_fmus(tmp_path, fmu_dir):
    """The plant and the reference, extracted: the host's arguments, descriptions, reads."""
    arguments, descriptions, reads = [], [], []
    for model, start, read in (REFERENCE, PLANT):
        folder = tmp_path / model
        description = _extract(build_fmu(model, fmu_dir), folder)
        arguments.append(_fmu_arguments(folder, description, start, read))
        descriptions.append(description)
        reads.append(read)
    return arguments, descriptions, reads


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="needs valgrind")
@pytest.mark.parametrize("unload", [True, False], ids=["dlclose", "loaded-until-exit"])
def test_two_fmus_in_a_c_host_are_clean_under_valgrind_to_the_end(host, tmp_path, fmu_dir, unload):
    """No invalid read, write or free from loading to the end of the process, whether the
    host unloads the FMUs (the interpreter ends with the last) or exits with them loaded
    (it ends in an exit handler, before the libraries' static destructors).

    PYTHONMALLOC=malloc: valgrind then sees every allocation of Python itself; CPython's
    own reports of uninitialised values (Misc/README.valgrind) are not counted.
    """
    arguments, descriptions, reads = _two_fmus(tmp_path, fmu_dir)
    valgrind = [
        "valgrind", "--error-exitcode=99", "--undef-value-errors=no",
        f"--suppressions={VALGRIND_SUPPRESSIONS}", f"--log-file={tmp_path / 'valgrind.log'}",
    ]  # fmt: skip
    environment = {"PYTHONMALLOC": "malloc"}
    if not unload:
        environment["FMU_HOST_KEEP_LOADED"] = "1"
    done = _run_host(host, arguments, "local", valgrind, environment)
    log = (tmp_path / "valgrind.log").read_text()
    assert done.returncode == 0, log[-4000:]
    assert "ERROR SUMMARY: 0 errors" in log
    values = _values(done, descriptions, reads)
    for (model, _, _), got in zip((REFERENCE, PLANT), values, strict=True):
        _assert_stepped(model, got)


@pytest.mark.parametrize("unload", [True, False], ids=["dlclose", "loaded-until-exit"])
def test_the_interpreter_ends_once_with_the_host(host, tmp_path, fmu_dir, unload):
    """Python's exit handlers run exactly once, so the interpreter the first FMU started is
    finalised once: at the last dlclose, or at the host's exit."""
    marker_source = FmuSource("FinaliseMarker", str(TESTS / "fmus" / "finalise_marker_fmu.py"), ())
    marker_fmu = build_source(marker_source, tmp_path / "built", force=False)[0]
    model, start, read = REFERENCE
    arguments = []
    for fmu, folder, values, names in (
        (build_fmu(model, fmu_dir), tmp_path / model, start, read),
        (marker_fmu, tmp_path / "marker", {}, ["y"]),
    ):
        arguments.append(_fmu_arguments(folder, _extract(fmu, folder), values, names))
    marker = tmp_path / "finalised.txt"
    environment = {"FINALISE_MARKER": str(marker)}
    if not unload:
        environment["FMU_HOST_KEEP_LOADED"] = "1"
    done = _run_host(host, arguments, "local", environment=environment)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "ok"
    assert marker.read_text() == "finalised\n"


@pytest.fixture
def fallback_fmu(tmp_path_factory, monkeypatch):
    """The Reference FMU built without a C compiler: pythonfmu's binary, linked by patchelf."""
    monkeypatch.setenv("CC", "/no/such/compiler")
    native.slave_binary.cache_clear()
    try:
        yield build_fmu("Reference", tmp_path_factory.mktemp("fallback"))
    finally:
        native.slave_binary.cache_clear()


def test_the_unpatched_pythonfmu_binary_does_not_load(host, tmp_path, fmu_dir):
    """What linking libpython fixes (pythonfmu leaves it out).

    Upstream: https://github.com/NTNU-IHB/PythonFMU/issues/192 and /202.
    """
    description = _extract(build_fmu("Reference", fmu_dir), tmp_path)
    original = Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64"
    binary = tmp_path / LINUX_BINARY.format(model_identifier="Reference")
    shutil.copy2(original / "libpythonfmu-export.so", binary)
    done = _run_host(host, [_fmu_arguments(tmp_path, description, {}, ["r_x"])])
    assert done.returncode == 1
    assert "undefined symbol" in done.stderr


def test_the_fallback_binary_loads_only_in_rtld_global_hosts(host, tmp_path, fallback_fmu):
    """Without a C compiler there is no companion library that makes libpython global:
    hosts that load FMUs with RTLD_LOCAL need LD_PRELOAD (the build's warning says so).

    pythonfmu's binary reads freed memory at exit and may abort after its work is done:
    the host ends with _exit() (FMU_HOST_SKIP_EXIT) for it.
    """
    description = _extract(fallback_fmu, tmp_path)
    arguments = [_fmu_arguments(tmp_path, description, {}, ["r_x"])]
    skip_exit = {"FMU_HOST_SKIP_EXIT": "1"}
    local = _run_host(host, arguments, mode="local", environment=skip_exit)
    assert local.returncode != 0 and "ok" not in local.stdout  # an error or a crash
    done = _run_host(host, arguments, mode="global", environment=skip_exit)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "ok"
