"""Build every FMU of the package with pythonfmu, skipping those whose sources are unchanged.

Each FMU bundles its slave script, the pure-model package it calls, the shared glue
(``cosim/slave.py``) and, for controllers, ``parameters.json`` with the gains designed
from the thesis's weights.  A SHA-256 digest of all of that is stored inside the FMU
(``resources/build-digest.txt``); an FMU whose digest matches the sources is not rebuilt.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import pythonfmu

from controllers.common import flatten_parameters
from controllers.registry import CONTROLLERS
from cosim.slave import PARAMETERS_FILE

#: Root of the source tree (the folder holding plant/, camera/, controllers/, cosim/).
SOURCE_ROOT = Path(__file__).resolve().parents[1]
DIGEST_FILE = "build-digest.txt"
#: The glue bundled into every FMU as package ``cosim`` (nothing else of the master).
GLUE_FILES = ("slave.py",)


@dataclass(frozen=True)
class FmuSpec:
    """How to build one FMU.

    Attributes
    ----------
    model_identifier : str
        FMU model identifier, slave class name and file stem (``Pendulum3D``).
    script : str
        Slave script relative to :data:`SOURCE_ROOT` (``plant/pendulum3d_fmu.py``), or an
        absolute path.
    package : str or None
        The pure-model package the slave imports, bundled into ``resources/``.
    controller_id : str or None
        For controller FMUs, the id whose ``design_<id>()`` is baked in.
    """

    model_identifier: str
    script: str
    package: str | None
    controller_id: str | None = None

    @property
    def script_path(self) -> Path:
        return SOURCE_ROOT / self.script


def fmu_specs() -> dict[str, FmuSpec]:
    """Every FMU the package ships, keyed by model identifier."""
    specs = [
        FmuSpec("Pendulum3D", "plant/pendulum3d_fmu.py", "plant"),
        FmuSpec("Camera", "camera/camera_fmu.py", "camera"),
        FmuSpec("Reference", "controllers/reference_fmu.py", "controllers"),
    ]
    specs += [
        FmuSpec(info.model_identifier, f"controllers/{info.script}", "controllers", info.id)
        for info in CONTROLLERS.values()
    ]
    return {spec.model_identifier: spec for spec in specs}


def default_fmu_dir() -> Path:
    """``$COSIM_FMU_DIR`` if set, else ``fmus/`` of the source tree."""
    return Path(os.environ.get("COSIM_FMU_DIR", SOURCE_ROOT / "fmus"))


def baked_parameters(spec: FmuSpec) -> dict[str, float]:
    """Parameter start values designed at build time (controllers only)."""
    if spec.controller_id is None:
        return {}
    info = CONTROLLERS[spec.controller_id]
    module = importlib.import_module(f"controllers.{info.module}")
    design = getattr(module, f"design_{info.id}")
    return flatten_parameters(design())


def _package_files(package: str | None, script: Path) -> list[Path]:
    if package is None:
        return []
    root = SOURCE_ROOT / package
    return sorted(
        path
        for path in root.rglob("*")
        if path.is_file()
        and path.suffix in {".py", ".json", ".md", ".npz"}
        and "__pycache__" not in path.parts
        and path != script
    )


def source_digest(spec: FmuSpec) -> str:
    """SHA-256 over the sources that go into the FMU.

    The baked gains are computed from the design code, which is part of the sources, so
    they need not (and, to keep ``cosim run`` from importing python-control, must not) be
    computed to decide whether to rebuild.
    """
    digest = hashlib.sha256()
    digest.update(f"pythonfmu {pythonfmu.__version__}\n".encode())
    files = [spec.script_path, *(SOURCE_ROOT / "cosim" / name for name in GLUE_FILES)]
    files += _package_files(spec.package, spec.script_path)
    for path in files:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def built_digest(fmu_path: Path) -> str | None:
    """The digest stored in a built FMU, or None if absent or unreadable."""
    try:
        with zipfile.ZipFile(fmu_path) as archive:
            return archive.read(f"resources/{DIGEST_FILE}").decode().strip()
    except (OSError, KeyError, zipfile.BadZipFile):
        return None


def _stage(spec: FmuSpec, staging: Path, baked: dict[str, float], digest: str) -> list[Path]:
    """Copy what the FMU bundles into ``staging``; return pythonfmu's project files."""
    project_files = []
    if spec.package is not None:
        package_dir = staging / spec.package
        for path in _package_files(spec.package, spec.script_path):
            target = package_dir / path.relative_to(SOURCE_ROOT / spec.package)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, target)
        project_files.append(package_dir)
    if spec.package != "cosim":
        glue_dir = staging / "cosim"
        glue_dir.mkdir()
        (glue_dir / "__init__.py").write_text("")
        for name in GLUE_FILES:
            shutil.copy2(SOURCE_ROOT / "cosim" / name, glue_dir / name)
        project_files.append(glue_dir)
    (staging / DIGEST_FILE).write_text(digest + "\n")
    project_files.append(staging / DIGEST_FILE)
    if baked:
        (staging / PARAMETERS_FILE).write_text(json.dumps(baked, indent=1, sort_keys=True))
        project_files.append(staging / PARAMETERS_FILE)
    return project_files


def build_fmu(model_identifier: str, out_dir: Path | str | None = None, force: bool = False):
    """Build one FMU unless an up-to-date one exists.

    Parameters
    ----------
    model_identifier : str
        A key of :func:`fmu_specs`.
    out_dir : path, optional
        Destination folder (default :func:`default_fmu_dir`).
    force : bool
        Rebuild even if the FMU is up to date.

    Returns
    -------
    pathlib.Path
        Path of the FMU (``<out_dir>/<model_identifier>.fmu``).
    """
    return build_spec(fmu_specs()[model_identifier], out_dir, force)[0]


def build_spec(spec: FmuSpec, out_dir: Path | str | None, force: bool) -> tuple[Path, bool]:
    """Build the FMU described by ``spec``; return its path and whether it was rebuilt."""
    out_dir = Path(out_dir) if out_dir is not None else default_fmu_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{spec.model_identifier}.fmu"
    digest = source_digest(spec)
    if not force and target.is_file() and built_digest(target) == digest:
        return target, False
    baked = baked_parameters(spec)
    saved_path = list(sys.path)  # pythonfmu inserts the script folder into sys.path
    with tempfile.TemporaryDirectory(prefix=f"build-{spec.model_identifier}-") as temp:
        staging = Path(temp) / "stage"
        staging.mkdir()
        project_files = _stage(spec, staging, baked, digest)
        try:
            built = pythonfmu.FmuBuilder.build_FMU(
                spec.script_path, dest=Path(temp) / "out", project_files=project_files
            )
        finally:
            sys.path[:] = saved_path
        os.replace(built, target)  # atomic: never a half-written FMU in out_dir
    return target, True


def build_all(
    out_dir: Path | str | None = None,
    force: bool = False,
    report: Callable[[str, Path, bool], None] | None = None,
    only: Iterable[str] | None = None,
) -> dict[str, Path]:
    """Build every FMU (or those in ``only``) that is missing or stale.

    Parameters
    ----------
    report : callable, optional
        Called as ``report(model_identifier, path, rebuilt)`` after each FMU.
    only : iterable of str, optional
        Model identifiers to build (default: all).

    Returns
    -------
    dict
        Model identifier -> FMU path.
    """
    paths = {}
    wanted = None if only is None else set(only)
    for identifier, spec in fmu_specs().items():
        if wanted is not None and identifier not in wanted:
            continue
        if not spec.script_path.is_file():
            raise FileNotFoundError(f"{spec.script}: slave script of {identifier} is missing")
        path, rebuilt = build_spec(spec, out_dir, force)
        paths[identifier] = path
        if report is not None:
            report(identifier, path, rebuilt)
    return paths
