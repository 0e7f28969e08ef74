"""Building FMUs: staleness by source digest, and what the FMUs import at run time."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

from cosim.build import FmuSpec, build_spec, built_digest, fmu_specs, source_digest

from .conftest import TESTS


def test_rebuilds_only_when_the_sources_change(tmp_path):
    script = tmp_path / "ramp_copy_fmu.py"
    shutil.copy(TESTS / "fmus" / "ramp_source_fmu.py", script)
    script.write_text(script.read_text().replace("class RampSource", "class RampCopy"))
    spec = FmuSpec("RampCopy", str(script), None)
    path, rebuilt = build_spec(spec, tmp_path / "out", force=False)
    assert rebuilt and built_digest(path) == source_digest(spec)
    assert build_spec(spec, tmp_path / "out", force=False) == (path, False)
    assert build_spec(spec, tmp_path / "out", force=True) == (path, True)
    script.write_text(script.read_text().replace("slope * t", "slope times t"))
    assert build_spec(spec, tmp_path / "out", force=False) == (path, True)
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
    assert "modelDescription.xml" in names and "resources/cosim/slave.py" in names
    assert "resources/cosim/master.py" not in names  # only the glue is bundled


def test_every_fmu_shell_needs_numpy_only():
    """The FMUs run in the host's Python: design libraries must not be imported there."""
    modules = [spec.script.removesuffix(".py").replace("/", ".") for spec in fmu_specs().values()]
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in modules)
        + "heavy = ('control', 'scipy', 'fmpy', 'matplotlib')\n"
        + "bad = sorted(m for m in heavy if m in sys.modules)\n"
        + "print(','.join(bad))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == ""
