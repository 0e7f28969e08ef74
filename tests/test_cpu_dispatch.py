"""The same numbers on any CPU: other CPUs emulated on this one by the libraries' dispatch.

NumPy's and SciPy's OpenBLAS, NumPy's own SIMD loops, OpenCV and glibc's libm each choose
their kernels from the CPU they run on, and each can be told to choose as an older CPU
would (``OPENBLAS_CORETYPE``, ``NPY_DISABLE_CPU_FEATURES``, ``OPENCV_CPU_DISABLE``,
``GLIBC_TUNABLES``); OpenBLAS's thread count follows the machine's cores
(``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS``).  A short image-camera scenario is built
and run in a fresh process under each such setting, FMUs included (the build designs the
gains), and every recorded column must have the same SHA-256 as the run with the CPU's
own choice.
"""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from pendulum3d.cosim.kernels import KERNELS, NATIVE_VARIABLE, applies, loaded_kernels
from pendulum3d.cosim.results import read_mat
from tests.golden import digest

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "tilted.yaml"
#: The tilted scenario's image camera and calibration, with design-heavy laws and MPC.
CONTROLLERS = ("state_feedback", "robust_tracking", "mpc")
STOP_TIME = "1.5"


def _cpu_flags() -> set[str]:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    line = next((line for line in text.splitlines() if line.startswith("flags")), "")
    return set(line.split(":", 1)[-1].split())


def _openblas_kernels() -> list[str]:
    """OpenBLAS kernel sets this CPU can run, newest last."""
    flags = _cpu_flags()
    kernels = ["Nehalem"]
    if "avx" in flags:
        kernels.append("Sandybridge")
    if {"avx2", "fma"} <= flags:
        kernels.append("Haswell")
    if {"avx512f", "avx512bw", "avx512vl", "avx512dq"} <= flags:
        kernels.append("SkylakeX")
    return kernels


def _numpy_dispatch() -> list[str]:
    """The features NumPy dispatches to at run time (those it allows to be disabled)."""
    code = "from numpy._core._multiarray_umath import __cpu_dispatch__ as d; print(*d)"
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    return completed.stdout.split()


def _settings() -> dict[str, dict[str, str]]:
    settings = {f"OPENBLAS_CORETYPE={k}": {"OPENBLAS_CORETYPE": k} for k in _openblas_kernels()}
    settings["OPENBLAS_L2_SIZE=256"] = {"OPENBLAS_L2_SIZE": "256"}
    for threads in ("1", "2"):  # one per core by default; a Dask worker sets 1
        settings[f"OPENBLAS_NUM_THREADS={threads}"] = {"OPENBLAS_NUM_THREADS": threads}
    settings["OMP_NUM_THREADS=1"] = {"OMP_NUM_THREADS": "1"}
    dispatch = _numpy_dispatch()
    for newest in range(len(dispatch)):  # the newest first, then down to the baseline
        disabled = " ".join(dispatch[newest:])
        settings[f"NPY_DISABLE_CPU_FEATURES={disabled}"] = {"NPY_DISABLE_CPU_FEATURES": disabled}
    avx512 = "AVX512_SKX,AVX512_COMMON"
    for features in (f"{avx512},AVX2,FMA3", f"{avx512},AVX2,FMA3,AVX"):
        settings[f"OPENCV_CPU_DISABLE={features}"] = {"OPENCV_CPU_DISABLE": features}
    tunables = "glibc.cpu.hwcaps=-AVX512F,-AVX2,-FMA,-AVX"
    settings[f"GLIBC_TUNABLES={tunables}"] = {"GLIBC_TUNABLES": tunables}
    return settings


def _run(name: str, environment: dict[str, str], folder: Path) -> dict[str, str]:
    """Build and run every case under ``environment``; column -> digest."""
    here = folder / name.replace("=", "_").replace(" ", "_").replace(",", "_")
    env = {**os.environ, "COSIM_FMU_DIR": str(here / "fmus"), **environment}
    digests = {}
    for controller in CONTROLLERS:
        out = here / controller
        command = [
            sys.executable, "-m", "pendulum3d.cosim", "run", str(SCENARIO), "--no-plot",
            "--controller", controller, "--stop-time", STOP_TIME, "--out", str(out),
        ]  # fmt: skip
        completed = subprocess.run(command, env=env, capture_output=True, text=True)
        assert completed.returncode == 0, f"{name}: {completed.stderr}"
        assert "warning: OpenBLAS" not in completed.stderr, completed.stderr
        columns = read_mat(out / "results.mat")
        digests |= {f"{controller}: {k}": digest(v) for k, v in columns.items()}
    return digests


def test_this_process_computes_with_the_pinned_kernels():
    """The suite's own process (pytest's plugin -p pendulum3d.cosim.kernels) is pinned."""
    import numpy  # noqa: F401  (loads NumPy's OpenBLAS if nothing has yet)

    kernels = loaded_kernels()
    if not applies():
        pytest.skip("the kernels are pinned on x86-64 only, and not with PENDULUM3D_NATIVE_BLAS")
    assert kernels, "no OpenBLAS found in /proc/self/maps"
    assert set(kernels.values()) == {KERNELS}, kernels


@pytest.mark.slow
def test_every_emulated_cpu_gives_the_same_digests_of_every_column(tmp_path):
    settings = _settings()
    with ThreadPoolExecutor(2) as pool:
        own = pool.submit(_run, "own", {}, tmp_path)
        others = {name: pool.submit(_run, name, env, tmp_path) for name, env in settings.items()}
        reference = own.result()
        differing = {
            name: sorted(k for k in reference if run.result().get(k) != reference[k])
            for name, run in others.items()
        }
    assert len(reference) > 2 * 30  # every column of both runs
    assert not {name: columns for name, columns in differing.items() if columns}


@pytest.mark.slow
def test_with_the_cpus_own_kernels_the_numbers_would_differ(tmp_path):
    """The check above can fail: without the pin, two kernel sets give other trajectories."""
    kernels = _openblas_kernels()
    if len(kernels) < 2:
        pytest.skip("this CPU runs one OpenBLAS kernel set only (no AVX)")
    native = {NATIVE_VARIABLE: "1"}
    old = _run("native-old", {**native, "OPENBLAS_CORETYPE": kernels[0]}, tmp_path)
    new = _run("native-new", {**native, "OPENBLAS_CORETYPE": kernels[-1]}, tmp_path)
    assert [k for k in old if old[k] != new[k]]
