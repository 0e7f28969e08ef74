"""Build every FMU of the package with pythonfmu, skipping those whose sources are unchanged.

Each FMU bundles its shell (``fmus/<ModelIdentifier>/<shell>.py``), the model packages it
imports and the glue, and, for controllers, ``parameters.json`` with the gains designed
from the thesis's weights.  A SHA-256 digest of all of that is stored inside the FMU
(``resources/build-digest.txt``); an FMU whose digest matches the sources is not rebuilt.

The bundled modules live in a package of their own, named after the digest
(``resources/pendulum3d_<digest>/``: ``fmus/glue.py``, ``plant/...``), their imports of
``pendulum3d.`` renamed to it; the shell is the top-level module ``<shell>_<digest>``
(pythonfmu's binary, the fallback, finds the slave class only in a top-level module).
All Python FMUs of a process share one interpreter and one set of module names: so each
FMU runs the code it carries, beside another build of the same FMU, beside the host's own
``pendulum3d`` and beside another vendor's FMU.

After pythonfmu has written the archive, its Linux binary is replaced by the package's own
(:func:`pendulum3d.cosim.native.slave_binary`; without a C compiler pythonfmu's, linked to
libpython) and ``documentation/`` is added (:mod:`pendulum3d.cosim.fmudoc`).  The Windows
binary stays pythonfmu's.

Built FMUs go to ``$COSIM_FMU_DIR`` if set, else to ``fmus/`` of the working folder
(in a source checkout, beside the FMUs' sources); never into the installed package.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Callable, Iterable
from functools import lru_cache
from pathlib import Path

import pythonfmu

from pendulum3d.controllers.common import flatten_parameters
from pendulum3d.cosim import fmudoc, kernels, native
from pendulum3d.cosim.fmu_archive import FileVersion, file_version
from pendulum3d.fmus.catalogue import FMUS, FMUS_ROOT, FmuSource
from pendulum3d.fmus.glue import PARAMETERS_FILE

#: The installed ``pendulum3d`` folder (holding plant/, camera/, controllers/, fmus/ ...).
PACKAGE_ROOT = FMUS_ROOT.parent
DIGEST_FILE = "build-digest.txt"
#: pythonfmu's name of the module that holds the slave class, in ``resources/``.
SLAVE_MODULE_FILE = "slavemodule.txt"
#: Characters of the digest in the name of an FMU's package of bundled modules.
PACKAGE_DIGITS = 16
#: The start of an import of the package (``from pendulum3d.plant import``).
_IMPORT = re.compile(r"^(\s*(?:from|import)\s+)pendulum3d(?=[.\s])", re.MULTILINE)


def default_fmu_dir() -> Path:
    """``$COSIM_FMU_DIR`` if set, else ``fmus/`` of the working folder (absolute)."""
    return Path(os.environ.get("COSIM_FMU_DIR", "fmus")).resolve()


def baked_parameters(source: FmuSource) -> dict[str, float]:
    """Parameter start values designed at build time (controllers only)."""
    if source.controller is None:
        return {}
    return flatten_parameters(source.controller.design())


def _package_files(package: str) -> list[Path]:
    root = PACKAGE_ROOT / package
    return sorted(
        path
        for path in root.rglob("*")
        if path.is_file()
        and path.suffix in {".py", ".json", ".md", ".npz"}
        and "__pycache__" not in path.parts
    )


def _bundled(source: FmuSource) -> list[tuple[Path, Path]]:
    """(file, path inside the FMU's package) of everything bundled besides the shell."""
    files = [(FMUS_ROOT / name, Path("fmus", name)) for name in source.glue]
    for package in source.packages:
        files += [
            (path, Path(package, path.relative_to(PACKAGE_ROOT / package)))
            for path in _package_files(package)
        ]
    return files


def package_name(digest: str) -> str:
    """The package that holds an FMU's bundled modules in its ``resources/``."""
    return f"pendulum3d_{digest[:PACKAGE_DIGITS]}"


def shell_module(shell: str, digest: str) -> str:
    """The name of an FMU's shell module in its ``resources/`` (``pendulum3d_plant_<digest>``)."""
    return f"{Path(shell).stem}_{digest[:PACKAGE_DIGITS]}"


def renamed(text: str, package: str) -> str:
    """``text`` (a bundled module) with its imports of ``pendulum3d.`` made ``package``'s."""
    return _IMPORT.sub(rf"\g<1>{package}", text)


def source_digest(source: FmuSource) -> str:
    """SHA-256 over the sources that go into the FMU.

    The baked gains are computed from the design code, which is part of the sources, so
    they need not (and, to keep ``cosim run`` from importing python-control, must not) be
    computed to decide whether to rebuild.  The files are read again only when one of them
    changes (modification time or size): a study checks the same FMUs for every case.
    """
    # the BLAS kernels decide the designed gains' last bits (pendulum3d.cosim.kernels)
    header = (
        f"pythonfmu {pythonfmu.__version__}\n"
        f"libpython {native.libpython()} compiler {native.c_compiler() is not None}\n"
        f"blas kernels {' '.join(sorted(set(kernels.loaded_kernels().values())))} "
        f"threads {os.environ.get('OPENBLAS_NUM_THREADS')}\n"
    )
    files = [(source.shell_path, Path(source.shell)), *_bundled(source)]
    files += [(path, Path("resources", inside)) for path, inside in source.resource_files]
    files += [
        (path, Path(path.name)) for path in fmudoc.documentation_sources(source.model_identifier)
    ]
    # the post-processing and the binary are part of every FMU
    files += [
        (Path(module.__file__), Path(module.__name__))
        for module in (sys.modules[__name__], native, fmudoc)
    ]
    files.append((native.SLAVE_SOURCE, Path(native.SLAVE_SOURCE.name)))
    versions = tuple((file_version(path), name.as_posix()) for path, name in files)
    return _digest(header, versions)


@lru_cache(maxsize=64)
def _digest(header: str, files: tuple[tuple[FileVersion, str], ...]) -> str:
    """SHA-256 of ``header`` and each (file, name inside the FMU) of ``files``."""
    digest = hashlib.sha256(header.encode())
    for (path, _, _), name in files:
        digest.update(name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def built_digest(fmu_path: Path) -> str | None:
    """The digest stored in a built FMU, or None if absent or unreadable."""
    try:
        return _built_digest(file_version(fmu_path))
    except (OSError, KeyError, zipfile.BadZipFile):
        return None


@lru_cache(maxsize=64)
def _built_digest(version: FileVersion) -> str:
    with zipfile.ZipFile(version[0]) as archive:
        return archive.read(f"resources/{DIGEST_FILE}").decode().strip()


def _stage(source: FmuSource, staging: Path, baked: dict[str, float], digest: str) -> list[Path]:
    """Copy what the FMU bundles into ``staging`` (its imports renamed); return pythonfmu's
    project files."""
    package = staging / package_name(digest)
    for path, inside in _bundled(source):
        target = package / inside
        target.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix == ".py":
            target.write_text(renamed(path.read_text(), package.name))
        else:
            shutil.copy2(path, target)
    (package / "__init__.py").write_text(
        f'"""The modules of one build of a pendulum3d FMU (digest {digest})."""\n'
    )
    project_files = [package]
    for path, inside in source.resource_files:  # resources/<top folder>/...
        target = staging / inside
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(renamed(path.read_text(), package.name))
    project_files += sorted(
        {staging / Path(inside).parts[0] for _, inside in source.resource_files}
    )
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
        A key of :data:`pendulum3d.fmus.catalogue.FMUS`.
    out_dir : path, optional
        Destination folder (default :func:`default_fmu_dir`).
    force : bool
        Rebuild even if the FMU is up to date.

    Returns
    -------
    pathlib.Path
        Path of the FMU (``<out_dir>/<model_identifier>.fmu``).
    """
    return build_source(FMUS[model_identifier], out_dir, force)[0]


def build_source(source: FmuSource, out_dir: Path | str | None, force: bool) -> tuple[Path, bool]:
    """Build the FMU described by ``source``; return its path and whether it was rebuilt."""
    out_dir = Path(out_dir) if out_dir is not None else default_fmu_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / source.file_name
    digest = source_digest(source)
    if not force and target.is_file() and built_digest(target) == digest:
        return target, False
    baked = baked_parameters(source)
    saved_path = list(sys.path)  # pythonfmu inserts the script folder into sys.path
    with tempfile.TemporaryDirectory(prefix=f"build-{source.model_identifier}-") as temp:
        staging = Path(temp) / "stage"
        staging.mkdir()
        project_files = _stage(source, staging, baked, digest)
        try:
            built = pythonfmu.FmuBuilder.build_FMU(
                source.shell_path, dest=Path(temp) / "out", project_files=project_files
            )
        finally:
            sys.path[:] = saved_path
        finished = Path(temp) / "finished.fmu"
        _post_process(source, Path(built), finished, Path(temp), digest)
        os.replace(finished, target)  # atomic: never a half-written FMU in out_dir
    return target, True


def _post_process(source: FmuSource, built: Path, target: Path, temp: Path, digest: str) -> None:
    """Copy ``built`` to ``target`` with our binary (or pythonfmu's linked to libpython),
    the shell renamed (:func:`shell_module`), and the documentation."""
    model_identifier = source.model_identifier
    binary_name = native.LINUX_BINARY.format(model_identifier=model_identifier)
    shell_name, package = source.shell_path.name, package_name(digest)
    module = shell_module(shell_name, digest)
    with zipfile.ZipFile(built) as source:
        own = native.slave_binary()
        binary = temp / Path(binary_name).name
        if own is None:
            binary.write_bytes(source.read(binary_name))
            companions = native.link_libpython(binary)
        else:
            binary.write_bytes(own)
            companions = {}
        description = source.read("modelDescription.xml")
        replaced = {
            binary_name: binary.read_bytes(),
            f"resources/{SLAVE_MODULE_FILE}": module.encode(),
        }
        with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as archive:
            for entry in source.infolist():
                if entry.filename.startswith("documentation/"):
                    continue
                if entry.filename == f"resources/{shell_name}":
                    text = renamed(source.read(entry).decode(), package)
                    archive.writestr(f"resources/{module}.py", text)
                    continue
                data = replaced.get(entry.filename) or source.read(entry)
                archive.writestr(entry, data, zipfile.ZIP_DEFLATED)
            for name, data in companions.items():
                archive.writestr(str(Path(binary_name).parent / name), data)
            for name, data in fmudoc.fmu_documentation(model_identifier, description).items():
                archive.writestr(f"documentation/{name}", data)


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
    for identifier, source in FMUS.items():
        if wanted is not None and identifier not in wanted:
            continue
        path, rebuilt = build_source(source, out_dir, force)
        paths[identifier] = path
        if report is not None:
            report(identifier, path, rebuilt)
    return paths
