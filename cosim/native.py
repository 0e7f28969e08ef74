"""Make a pythonfmu binary load in hosts that are not Python processes.

pythonfmu leaves the Python symbols of its Linux binary unresolved (upstream PythonFMU
https://github.com/NTNU-IHB/PythonFMU/issues/192 and /202), so a C host that is not
itself a Python process cannot load it.  :func:`link_libpython` records the build
interpreter's libpython as NEEDED (with the ``patchelf`` executable of the PyPI wheel)
and adds a tiny companion library that puts libpython into the global symbol scope.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

#: The Linux binary inside an FMU, relative to the archive root.
LINUX_BINARY = "binaries/linux64/{model_identifier}.so"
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
