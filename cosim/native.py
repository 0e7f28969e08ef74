"""The Linux binary of the package's Python FMUs: our own, or pythonfmu's made loadable.

:func:`slave_binary` compiles ``csrc/fmi2_python_slave.c``, the package's FMI 2.0
co-simulation binary for pythonfmu slaves, with the system C compiler against the build
interpreter's libpython (NEEDED by its soname, found through RUNPATH).  Without a compiler,
Python headers or a shared libpython, the build falls back to pythonfmu's prebuilt binary
(one warning line): pythonfmu leaves its Python symbols unresolved (upstream PythonFMU
https://github.com/NTNU-IHB/PythonFMU/issues/192 and /202), so :func:`link_libpython`
records libpython as NEEDED (with the ``patchelf`` executable of the PyPI wheel) and adds a
tiny companion library that puts libpython into the global symbol scope.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from functools import lru_cache
from pathlib import Path

#: The Linux binary inside an FMU, relative to the archive root.
LINUX_BINARY = "binaries/linux64/{model_identifier}.so"
#: The source of the package's own binary (package data).
SLAVE_SOURCE = Path(__file__).resolve().parent / "csrc" / "fmi2_python_slave.c"
#: Companion library of pythonfmu's Linux binary (the fallback), beside it in
#: ``binaries/linux64/``.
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


def c_compiler() -> str | None:
    """The system C compiler (``$CC``, else ``cc``), or None."""
    return shutil.which(os.environ.get("CC", "cc"))


@lru_cache(maxsize=1)
def slave_binary() -> bytes | None:
    """The package's own FMU binary, compiled once per process; None (with one warning
    line on stderr) where it cannot be built, and the build uses pythonfmu's binary."""
    linked, compiler = libpython(), c_compiler()
    include = Path(sysconfig.get_paths()["include"])
    if linked is None or compiler is None or not (include / "Python.h").is_file():
        missing = (
            f"{sys.executable} has no shared libpython: the FMUs carry pythonfmu's binary, "
            "which loads only in Python hosts" if linked is None
            else "no C compiler: the FMUs carry pythonfmu's binary (hosts that load them with "
            f"RTLD_LOCAL need LD_PRELOAD={linked[1]}/{linked[0]})" if compiler is None
            else f"no Python.h in {include}: the FMUs carry pythonfmu's binary"
        )  # fmt: skip
        print(f"warning: {missing}", file=sys.stderr)
        return None
    soname, folder = linked
    with tempfile.TemporaryDirectory(prefix="fmi2-python-slave-") as temp:
        library = Path(temp) / "slave.so"
        done = subprocess.run(
            [compiler, "-shared", "-fPIC", "-O2", "-fvisibility=hidden", f"-I{include}"]
            + [f'-DLIBPYTHON_SONAME="{soname}"', "-o", str(library), str(SLAVE_SOURCE)]
            + [f"-L{folder}", f"-l:{soname}", f"-Wl,--enable-new-dtags,-rpath,{folder}", "-ldl"],
            capture_output=True,
            text=True,
        )
        if done.returncode != 0:
            first = (done.stderr.strip().splitlines() or ["(no message)"])[0]
            print(
                f"warning: {compiler} failed ({first}): the FMUs carry pythonfmu's binary",
                file=sys.stderr,
            )
            return None
        return library.read_bytes()


def link_libpython(binary: Path) -> dict[str, bytes]:
    """Make pythonfmu's Linux binary (the fallback) load in hosts that are not Python processes.

    Records libpython as NEEDED and, as RUNPATH, the binary's own folder and libpython's
    folder (RUNPATH, not RPATH, so ``LD_LIBRARY_PATH`` still overrides it on another
    machine); with a C compiler also :data:`PYGLOBAL_LIBRARY` as NEEDED. Without a shared
    libpython the binary is left as it is.  :func:`slave_binary` has said why the build
    falls back; this adds no line of its own.

    Returns
    -------
    dict
        Extra files for ``binaries/linux64/`` (name -> content).
    """
    linked = libpython()
    if linked is None:
        return {}
    soname, folder = linked
    needed = ["--add-needed", soname]
    extra = {}
    compiler = c_compiler()
    if compiler is not None:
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
