"""Build every FMU of the package with pythonfmu, skipping those whose sources are unchanged.

Each FMU bundles its slave script, the pure-model package it calls, the shared glue
(``cosim/slave.py``) and, for controllers, ``parameters.json`` with the gains designed
from the thesis's weights.  A SHA-256 digest of all of that is stored inside the FMU
(``resources/build-digest.txt``); an FMU whose digest matches the sources is not rebuilt.

After pythonfmu has written the archive, two things are added to it:

* ``documentation/``: the readme of ``docs/fmus/<model identifier>/`` followed by tables of
  every variable (unit, start value, range) rendered from the FMU's own model description,
  as ``readme.md`` and ``index.html``, plus the reference result files of that folder;
* the Linux binary gets ``libpython`` as a NEEDED library and the build interpreter's
  library folder as RUNPATH (with the ``patchelf`` executable of the PyPI wheel), so that
  a host that is not a Python process can load it (pythonfmu leaves the Python symbols
  unresolved: upstream PythonFMU issues #192 and #202).
"""

from __future__ import annotations

import hashlib
import html
import importlib
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import xml.etree.ElementTree as ElementTree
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
#: Per-FMU readme sources and reference results: ``docs/fmus/<model identifier>/``.
DOCS_ROOT = SOURCE_ROOT / "docs" / "fmus"
#: The Linux binary inside an FMU, relative to the archive root.
LINUX_BINARY = "binaries/linux64/{model_identifier}.so"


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
    digest.update(f"libpython {libpython()} compiler {c_compiler() is not None}\n".encode())
    files = [spec.script_path, *(SOURCE_ROOT / "cosim" / name for name in GLUE_FILES)]
    files += _package_files(spec.package, spec.script_path)
    files += _documentation_sources(spec.model_identifier)
    files.append(Path(__file__))  # the post-processing below is part of every FMU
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
        finished = Path(temp) / "finished.fmu"
        _post_process(spec.model_identifier, Path(built), finished, Path(temp))
        os.replace(finished, target)  # atomic: never a half-written FMU in out_dir
    return target, True


# -- post-processing of the archive pythonfmu wrote -----------------------------------------
def libpython() -> tuple[str, str] | None:
    """The shared libpython of the build interpreter: ``(soname, folder)``.

    None if this Python was built without ``--enable-shared`` (there is then no libpython
    to link; the FMUs still load in Python hosts).
    """
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    folder = sysconfig.get_config_var("LIBDIR") or ""
    if not sysconfig.get_config_var("Py_ENABLE_SHARED") or ".so" not in soname:
        return None
    return soname, folder


def patchelf_executable() -> str:
    """Path of ``patchelf`` (from the PyPI wheel beside this interpreter, else on PATH)."""
    beside = Path(sysconfig.get_path("scripts")) / "patchelf"
    if beside.is_file():
        return str(beside)
    found = shutil.which("patchelf")
    if found is None:
        raise RuntimeError("patchelf not found: `pip install patchelf` (a dependency of ours)")
    return found


#: Companion library of every Linux FMU binary, beside it in ``binaries/linux64/``.
PYGLOBAL_LIBRARY = "libpendulum3d_pyglobal.so"
#: Its source: at load, re-open the (already loaded) libpython with RTLD_GLOBAL.  Python's
#: extension modules (math, NumPy, ...) do not link libpython; they find its symbols only
#: in the global scope, where a host that dlopen()s the FMU with RTLD_LOCAL (FMI Library,
#: fmi4c) does not put the FMU's dependencies.
PYGLOBAL_SOURCE = r"""
#include <dlfcn.h>
__attribute__((constructor)) static void pendulum3d_libpython_global(void)
{
    dlopen(LIBPYTHON, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD);
}
"""


def c_compiler() -> str | None:
    """The system C compiler (``$CC``, else ``cc``), or None."""
    return shutil.which(os.environ.get("CC", "cc"))


def link_libpython(binary: Path) -> dict[str, bytes]:
    """Make the Linux FMU binary load in hosts that are not Python processes.

    Records libpython as NEEDED and, as RUNPATH, the binary's own folder and libpython's
    folder (RUNPATH, not RPATH, so ``LD_LIBRARY_PATH`` still overrides it on another
    machine); with a C compiler also :data:`PYGLOBAL_LIBRARY` as NEEDED. Without a shared
    libpython the binary is left as it is, with a warning.

    Returns
    -------
    dict
        Extra files for ``binaries/linux64/`` (name -> content).
    """
    linked = libpython()
    if linked is None:
        print(
            f"warning: {sys.executable} has no shared libpython; {binary.name} will load "
            "only in Python hosts",
            file=sys.stderr,
        )
        return {}
    soname, folder = linked
    needed = ["--add-needed", soname]
    extra = {}
    compiler = c_compiler()
    if compiler is None:
        print(
            "warning: no C compiler: hosts that load FMUs with RTLD_LOCAL will need "
            f"LD_PRELOAD={folder}/{soname}",
            file=sys.stderr,
        )
    else:
        source = binary.parent / "pyglobal.c"
        library = binary.parent / PYGLOBAL_LIBRARY
        source.write_text(PYGLOBAL_SOURCE)
        subprocess.run(
            [compiler, "-shared", "-fPIC", "-O2", f'-DLIBPYTHON="{soname}"', "-o", str(library)]
            + [str(source), "-ldl"],
            check=True,
            capture_output=True,
        )
        needed += ["--add-needed", PYGLOBAL_LIBRARY]
        extra[PYGLOBAL_LIBRARY] = library.read_bytes()
    subprocess.run(
        [patchelf_executable(), *needed, "--set-rpath", f"$ORIGIN:{folder}", str(binary)],
        check=True,
        capture_output=True,
    )
    return extra


def _documentation_sources(model_identifier: str) -> list[Path]:
    folder = DOCS_ROOT / model_identifier
    if not folder.is_dir():
        return []
    return sorted(path for path in folder.iterdir() if path.is_file())


def _post_process(model_identifier: str, built: Path, target: Path, temp: Path) -> None:
    """Copy ``built`` to ``target`` with the patched binary and the documentation added."""
    binary_name = LINUX_BINARY.format(model_identifier=model_identifier)
    with zipfile.ZipFile(built) as source:
        binary = temp / Path(binary_name).name
        binary.write_bytes(source.read(binary_name))
        companions = link_libpython(binary)
        description = source.read("modelDescription.xml")
        with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as archive:
            for entry in source.infolist():
                if entry.filename.startswith("documentation/"):
                    continue
                data = binary.read_bytes() if entry.filename == binary_name else source.read(entry)
                archive.writestr(entry, data, zipfile.ZIP_DEFLATED)
            for name, data in companions.items():
                archive.writestr(str(Path(binary_name).parent / name), data)
            for name, data in fmu_documentation(model_identifier, description).items():
                archive.writestr(f"documentation/{name}", data)


def fmu_documentation(model_identifier: str, model_description: bytes) -> dict[str, bytes]:
    """The files of an FMU's ``documentation/`` folder.

    Parameters
    ----------
    model_identifier : str
    model_description : bytes
        The FMU's modelDescription.xml (the variable tables are rendered from it, so they
        always state the FMU's real start values, including baked gains).

    Returns
    -------
    dict
        File name -> content: ``readme.md``, ``index.html`` and the reference result files
        of ``docs/fmus/<model_identifier>/``.
    """
    root = ElementTree.fromstring(model_description)
    rows = []
    for variable in root.find("ModelVariables"):
        typed = variable[0]
        rows.append(
            (
                variable.get("name"),
                variable.get("causality", "local"),
                typed.tag,
                typed.get("unit", ""),
                typed.get("start", ""),
                typed.get("min", ""),
                typed.get("max", ""),
                variable.get("description", ""),
            )
        )
    header = ("name", "causality", "type", "unit", "start", "min", "max", "description")
    sources = _documentation_sources(model_identifier)
    readme = DOCS_ROOT / model_identifier / "readme.md"
    text = readme.read_text() if readme.is_file() else f"# {model_identifier}\n"
    text = text.rstrip() + "\n\n"
    html_tables = []
    for causality in ("input", "output", "parameter", "local"):
        selected = [row for row in rows if row[1] == causality]
        if not selected:
            continue
        title = f"{causality.capitalize()}s"
        text += f"## {title}\n\n| {' | '.join(header)} |\n|{'---|' * len(header)}\n"
        text += "".join(f"| {' | '.join(c.replace('|', '/') for c in row)} |\n" for row in selected)
        text += "\n"
        cells = "".join(
            "<tr>" + "".join(f"<td>{html.escape(cell)}</td>" for cell in row) + "</tr>\n"
            for row in selected
        )
        heads = "".join(f"<th>{name}</th>" for name in header)
        html_tables.append(f"<h2>{title}</h2>\n<table>\n<tr>{heads}</tr>\n{cells}</table>")
    page = (
        f'<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>{model_identifier}</title>'
        "</head><body>\n"
        f"<pre>{html.escape(readme.read_text() if readme.is_file() else model_identifier)}</pre>\n"
        + "\n".join(html_tables)
        + "\n</body></html>\n"
    )
    files = {"readme.md": text.encode(), "index.html": page.encode()}
    for path in sources:
        if path.name != "readme.md":
            files[path.name] = path.read_bytes()
    return files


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
