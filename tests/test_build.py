"""Building FMUs: staleness by source digest, and what the FMUs import at run time."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

from pendulum3d.cosim.build import build_source, built_digest, source_digest
from pendulum3d.fmus.catalogue import FMUS, FmuSource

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
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
    assert "modelDescription.xml" in names and "resources/pendulum3d/fmus/glue.py" in names
    assert not any(name.startswith("resources/pendulum3d/cosim/") for name in names)
    assert "resources/pendulum3d/__init__.py" not in names  # a namespace, shared by our FMUs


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
