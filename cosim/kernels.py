"""One set of BLAS kernels on every x86-64 machine: a scenario's numbers do not depend on the CPU.

NumPy and SciPy each carry an OpenBLAS built for every x86-64 generation
(``DYNAMIC_ARCH``); when the library loads, it picks the kernels of the CPU it finds
(``Haswell`` with AVX2 and FMA, ``SkylakeX`` with AVX-512, ...).  The kernels round
differently: the gains that python-control designs at build time differ from one CPU to
the next by up to 1e-10 relative (an estimator gain of the PID FMU: 0.004412307279925681
with the Haswell kernels, 0.004412307279576977 with Sandybridge's), and the transition
matrices the controllers compute when they are instantiated differ in their last bits.
Through the camera's pixel quantisation those differences grow into other trajectories.

So every process of the package loads OpenBLAS with one fixed kernel set,
:data:`KERNELS`, which every x86-64 CPU that NumPy 2 supports can run (x86-64-v2,
SSE4.2), and one thread, :data:`THREADS` (the thread count changes the last bits as
well).  The matrices of this package are at most a few dozen rows, so neither shows in
the speed (``cosim bench``).  The choice is made by the environment variables
``OPENBLAS_CORETYPE`` and ``OPENBLAS_NUM_THREADS``, which OpenBLAS reads once, when it is
loaded: :func:`pin` must run before NumPy is imported, and ``pendulum3d.cosim`` calls it
first of all.  Child processes (study workers, checks) inherit them.

NumPy's own SIMD loops, OpenCV's SIMD dispatch and glibc's libm variants were measured
and change no number of this package (docs/testing.md); they are left as the CPU selects.

``PENDULUM3D_NATIVE_BLAS=1`` keeps the CPU's own kernels and threads (faster for large
matrices in the same process, at the price of machine-dependent last bits).

This module imports nothing but the standard library (it runs before NumPy) and is also a
pytest plugin: ``-p pendulum3d.cosim.kernels`` loads it before the plugins that import
NumPy (pyproject.toml).
"""

from __future__ import annotations

import ctypes
import os
import platform
import sys
from functools import cache

#: The OpenBLAS kernel set of every process of the package on x86-64 (x86-64-v2).
KERNELS = "Nehalem"
#: OpenBLAS's threads in every process of the package: one.  The thread count changes the
#: last bits too (robust_tracking's law in a process with OPENBLAS_NUM_THREADS=1, as a Dask
#: worker's environment has it, against the default of one thread per core: 12 columns of
#: 3 s of circle_ramp differ), and the default depends on the machine's cores.
THREADS = "1"
#: Set (to anything but 0 or empty) to keep the CPU's own kernels and thread count.
NATIVE_VARIABLE = "PENDULUM3D_NATIVE_BLAS"
#: Names under which the OpenBLAS builds of NumPy, SciPy and Linux distributions report
#: their kernel set.
_CORENAME_SYMBOLS = (
    "scipy_openblas_get_corename64_",
    "scipy_openblas_get_corename",
    "openblas_get_corename64_",
    "openblas_get_corename",
)


def native() -> bool:
    """Whether the user asked for the CPU's own kernels (:data:`NATIVE_VARIABLE`)."""
    return os.environ.get(NATIVE_VARIABLE, "") not in ("", "0")


def applies() -> bool:
    """Whether this process pins the kernels: x86-64, and not :func:`native`."""
    return platform.machine().lower() in ("x86_64", "amd64") and not native()


def pin() -> None:
    """Make OpenBLAS load :data:`KERNELS` with :data:`THREADS` in this process and its children.

    Without effect on a library already loaded: call it before NumPy is imported.
    """
    if applies():
        os.environ["OPENBLAS_CORETYPE"] = KERNELS
        os.environ["OPENBLAS_NUM_THREADS"] = THREADS


def loaded_kernels() -> dict[str, str]:
    """The OpenBLAS libraries loaded in this process and the kernel set each uses.

    Returns
    -------
    dict
        Library file -> kernel set name (``Nehalem``, ``Haswell``, ...); empty where no
        OpenBLAS is loaded or it does not say.
    """
    try:
        with open("/proc/self/maps") as maps:
            paths = {line.split()[-1] for line in maps if "openblas" in line.lower()}
    except OSError:  # not Linux
        return {}
    kernels = {}
    for path in sorted(paths):
        if not path.startswith("/"):
            continue
        library = ctypes.CDLL(path)  # already loaded: the same handle
        for symbol in _CORENAME_SYMBOLS:
            corename = getattr(library, symbol, None)
            if corename is not None:
                corename.restype = ctypes.c_char_p
                kernels[path] = corename().decode()
                break
    return kernels


def unpinned() -> dict[str, str]:
    """The loaded OpenBLAS libraries that do not use :data:`KERNELS` where they should.

    Non-empty when NumPy (or SciPy) was imported before ``pendulum3d.cosim`` in a process
    that pins: the numbers may then differ in their last bits from another machine's.
    """
    if not applies():
        return {}
    return {path: name for path, name in loaded_kernels().items() if name != KERNELS}


@cache
def warn_if_unpinned() -> None:
    """Say once per process, on stderr, if :func:`unpinned` finds a library."""
    found = unpinned()
    if found:
        names = ", ".join(sorted(set(found.values())))
        print(
            f"warning: OpenBLAS was loaded with the {names} kernels before pendulum3d.cosim "
            f"could pin {KERNELS}: the numbers may differ in their last bits from another "
            f"machine's (import pendulum3d.cosim before NumPy, or set "
            f"OPENBLAS_CORETYPE={KERNELS})",
            file=sys.stderr,
        )
