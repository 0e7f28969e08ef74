"""Building FMUs: staleness by source digest, and what the FMUs import at run time."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from pendulum3d.cosim import build, native
from pendulum3d.cosim.build import build_source, built_digest, package_name, renamed, source_digest
from pendulum3d.cosim.native import LINUX_BINARY
from pendulum3d.fmus.catalogue import FMUS, FmuSource
from pendulum3d.plant.model import PendulumModel, PendulumParameters

from .conftest import TESTS


def test_rebuilds_only_when_the_sources_change(tmp_path):
    script = tmp_path / "ramp_copy_fmu.py"
    shutil.copy(TESTS / "fmus" / "ramp_source_fmu.py", script)
    script.write_text(script.read_text().replace("class RampSource", "class RampCopy"))
    spec = FmuSource("RampCopy", str(script), ())
    path, rebuilt = build_source(spec, tmp_path / "out", force=False)
    assert rebuilt and built_digest(path) == source_digest(spec)
    assert build_source(spec, tmp_path / "out", force=False) == (path, False)
    assert build_source(spec, tmp_path / "out", force=True) == (path, True)
    script.write_text(script.read_text().replace("slope * t", "slope times t"))
    assert build_source(spec, tmp_path / "out", force=False) == (path, True)
    digest = built_digest(path)
    package, module = package_name(digest), f"ramp_copy_fmu_{digest[:16]}"
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        glue = archive.read(f"resources/{package}/fmus/glue.py").decode()
        shell = archive.read(f"resources/{module}.py").decode()
        slave_module = archive.read("resources/slavemodule.txt").decode()
    assert "modelDescription.xml" in names and "resources/ramp_copy_fmu.py" not in names
    assert not any("/cosim/" in name or name.startswith("resources/pendulum3d/") for name in names)
    assert slave_module == module
    assert f"from {package}.fmus.glue import ModelSlave" in shell
    assert "from pythonfmu import" in glue and "from pendulum3d." not in glue + shell


def test_imports_of_the_package_are_renamed_and_nothing_else():
    text = (
        "from pendulum3d.plant.model import f\n"
        "    import pendulum3d.camera as camera\n"
        "import pendulum3d_other\n"
        'author = "pendulum3d-cosim"  # from pendulum3d.plant\n'
    )
    assert renamed(text, "pendulum3d_0123") == (
        "from pendulum3d_0123.plant.model import f\n"
        "    import pendulum3d_0123.camera as camera\n"
        "import pendulum3d_other\n"
        'author = "pendulum3d-cosim"  # from pendulum3d.plant\n'
    )


def _linux_binary(path) -> bytes:
    with zipfile.ZipFile(path) as archive:
        return archive.read(LINUX_BINARY.format(model_identifier=Path(path).stem))


def test_without_a_c_compiler_the_fmu_carries_pythonfmus_binary(tmp_path, monkeypatch, capsys):
    """The fallback: pythonfmu's binary, linked to libpython, and one warning line."""
    spec = FmuSource("RampSource", str(TESTS / "fmus" / "ramp_source_fmu.py"), ())
    ours = _linux_binary(build_source(spec, tmp_path / "ours", force=True)[0])
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    native.slave_binary.cache_clear()
    try:
        capsys.readouterr()
        fallback = build_source(spec, tmp_path / "fallback", force=True)[0]
        warnings = capsys.readouterr().err.splitlines()
    finally:
        native.slave_binary.cache_clear()
    assert len(warnings) == 1 and warnings[0].startswith("warning: no C compiler: ")
    theirs = _linux_binary(fallback)
    assert b"PySlaveInstance" in theirs and b"PySlaveInstance" not in ours  # pythonfmu's C++
    assert b"fmi2_do_step_on_grid" in ours
    with zipfile.ZipFile(fallback) as archive:
        assert archive.read("binaries/win64/RampSource.dll")  # Windows: pythonfmu's, both ways


def test_every_fmu_shell_needs_numpy_only():
    """The FMUs run in the host's Python: design libraries must not be imported there."""
    code = (
        "import sys\n"
        + "".join(f"sys.path.insert(0, {str(s.folder)!r})\n" for s in FMUS.values())
        + "".join(f"import {s.shell.removesuffix('.py')}\n" for s in FMUS.values())
        + "heavy = ('control', 'scipy', 'fmpy', 'matplotlib')\n"
        + "bad = sorted(m for m in heavy if m in sys.modules)\n"
        + "print(','.join(bad))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == ""


#: Two Pendulum3D builds in one process (argv: the two FMUs, then "import" to import the
#: package first); prints psi at 0.3 s of each, fallen from psi_0 = 0.03 rad.  It ends with
#: os._exit: pythonfmu's binary (the fallback) may abort the process at exit, after the
#: runs, when it reads memory it has freed.
TWO_BUILDS_RUN = """
import os, sys
if sys.argv[3] == "import":
    import pendulum3d.plant.model  # the host's own copy, imported first
import fmpy
for fmu in sys.argv[1:3]:
    result = fmpy.simulate_fmu(fmu, stop_time=0.3, step_size=0.001, start_values={"psi_0": 0.03})
    print(repr(float(result["psi"][-1])))
sys.stdout.flush()
os._exit(0)
"""


@pytest.fixture(scope="module", params=["ours", "pythonfmu"])
def two_plant_builds(request, tmp_path_factory) -> tuple[Path, Path]:
    """Pendulum3D.fmu as it is and built from a plant whose g is 5 instead of 9.81, with
    our binary and with pythonfmu's (no C compiler)."""
    root = tmp_path_factory.mktemp("changed-package")
    shutil.copytree(build.PACKAGE_ROOT / "plant", root / "plant")
    model = root / "plant" / "model.py"
    model.write_text(model.read_text().replace("    g: float = 9.81\n", "    g: float = 5.0\n"))
    with pytest.MonkeyPatch.context() as patch:
        if request.param == "pythonfmu":
            patch.setenv("CC", str(root / "no-compiler"))
        native.slave_binary.cache_clear()
        try:
            original = build_source(FMUS["Pendulum3D"], tmp_path_factory.mktemp("original"), True)
            patch.setattr(build, "PACKAGE_ROOT", root)
            changed = build_source(FMUS["Pendulum3D"], tmp_path_factory.mktemp("changed"), True)
        finally:
            native.slave_binary.cache_clear()
    assert built_digest(changed[0]) != built_digest(original[0])
    carried = _linux_binary(changed[0])
    assert (b"PySlaveInstance" in carried) == (request.param == "pythonfmu")
    return original[0], changed[0]


def _psi_after(g: float) -> float:
    model = PendulumModel(PendulumParameters(g=g), [0.03, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(300):
        model.step(0.0, 0.0, 0.001)
    return model.state[0]


@pytest.mark.parametrize("first", ["import", "no-import"])
def test_two_builds_of_an_fmu_run_side_by_side_each_with_its_own_code(two_plant_builds, first):
    """In one process, with or without the host's pendulum3d imported first."""
    completed = subprocess.run(
        [sys.executable, "-c", TWO_BUILDS_RUN, *map(str, two_plant_builds), first],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    psi_original, psi_changed = map(float, completed.stdout.split()[-2:])
    assert psi_original == pytest.approx(_psi_after(9.81), rel=1e-12)
    assert psi_changed == pytest.approx(_psi_after(5.0), rel=1e-12)
    assert abs(psi_original - psi_changed) > 0.01  # it falls slower under g = 5


def test_the_fmi_access_imports_no_model_package():
    """FMUs run their own code, so cosim/fmi.py need not import the host's models first."""
    code = (
        "import sys, pendulum3d.cosim.fmi\n"
        "print(sorted(m for m in sys.modules if m.split('.')[:2] in (\n"
        "    ['pendulum3d', 'plant'], ['pendulum3d', 'camera'], ['pendulum3d', 'controllers'])))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"
