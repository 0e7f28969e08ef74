"""``cosim bench``: our master against OSP libcosim and a direct-call baseline.

One run on one machine measures circle_ramp (120 s at 1 ms, image camera, robust tracker):

(a) ``master``: the four FMUs under our master (:func:`cosim.run.run_scenario`);
(b) ``libcosim``: the same FMUs and connections in OSP libcosim through the SSP export
    (``cosim.ssp``), with a last-value observer read every output interval, and (b')
    without any observer;
(c) ``direct``: the same model and control code in one Python loop (:mod:`cosim.direct`);

plus the whole ``cosim run --no-plot`` process, the cost of single FMI calls into a
Python FMU (the plant, and a slave whose step does nothing), and (``--compare``)
``cosim compare`` of all eight controllers on both circle scenarios.  Wall times are the
best of ``--repeat`` runs, (a) and (c) alternating run by run; the split per FMU comes
from the best of as many runs with ``profile=True`` (the timers add about 1 us per
step).  Prints a table and writes everything as JSON.  The package imports are deferred
to the functions that use them, so that ``cosim --help`` stays fast.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

#: The shipped scenarios (package data).
SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
SCENARIO = SCENARIOS / "circle_ramp.yaml"
CONTROLLER = "robust_tracking"
COMPARE_SCENARIOS = ("circle_ramp.yaml", "circle_ramp_varying.yaml")
DEFAULT_JSON = Path("results") / "benchmark" / "benchmark.json"

#: Performance targets: (key, description, limit, "max" or "min").
TARGETS = (
    ("master_realtime_factor", "simulation loop, real-time factor (a)", 25.0, "min"),
    ("process_wall_time_s", "`cosim run --no-plot` process [s]", 6.0, "max"),
    ("libcosim_over_master", "libcosim / our master (b)/(a)", 5.0, "min"),
    ("libcosim_no_observer_over_master", "libcosim without observer / ours (b')/(a)", 5.0, "min"),
    ("master_over_direct", "FMI-coupled / direct-call (a)/(c)", 1.8, "max"),
    ("master_outside_over_inside", "master outside / inside FMU calls", 0.30, "max"),
    ("compare_wall_time_s", "`cosim compare` 8 controllers x 2 circles [s]", 60.0, "max"),
)


# -- (a) our master and (c) the direct-call baseline ------------------------------------------
def measure_loops(scenario, repeat: int) -> tuple[dict, dict]:
    """Best wall times of (a) the master loop and (c) the direct loop, and the per-FMU
    split of each one's best profiled run.  The two alternate run by run, so that a
    change of the machine's load during the measurement reaches both sides of their ratio
    (one block of each let the direct loop's wall time alone move by 60 % between blocks).
    """
    from pendulum3d.cosim.direct import run_direct
    from pendulum3d.cosim.run import run_scenario

    def fastest(profile: bool):
        master_runs, direct_runs = [], []
        for _ in range(repeat):
            master_runs.append(run_scenario(scenario, write=False, profile=profile))
            direct_runs.append(run_direct(scenario, profile=profile))
        return (
            min(master_runs, key=lambda run: run.metrics["wall_time_s"]),
            min(direct_runs, key=lambda run: run.metrics["wall_time_s"]),
        )

    (master, direct), (master_profiled, direct_profiled) = fastest(False), fastest(True)
    steps = direct_profiled.metrics["steps"]
    split = {name: 1e6 * seconds / steps for name, seconds in direct_profiled.profile.items()}
    return (
        _summary(master.metrics, master_profiled.metrics["profile_us_per_step"]),
        _summary(direct.metrics, split),
    )


def _summary(metrics: dict, split_us: dict[str, float]) -> dict:
    steps = metrics["steps"]
    inside = sum(value for name, value in split_us.items() if name != "master")
    return {
        "wall_time_s": metrics["wall_time_s"],
        "realtime_factor": metrics["realtime_factor"],
        "steps": steps,
        "us_per_step": 1e6 * metrics["wall_time_s"] / steps,
        "profile_us_per_step": split_us,
        "inside_us_per_step": inside,
        "outside_over_inside": split_us["master"] / inside if inside > 0 else None,
        "max_abs_psi_deg": metrics["max_abs_psi_deg"],
        "rms_tracking_error_m": metrics["rms_tracking_error_m"],
    }


# -- (b) OSP libcosim through the SSP export --------------------------------------------------
def measure_libcosim(scenario, stop_time: float, observer: bool = True) -> dict:
    """Time OSP libcosim on the SSP export of the scenario, in a fresh process.

    With ``observer`` this is :func:`cosim.ssp.run_ssp_in_subprocess`: libcosim's master
    with a last-value observer, the plant read back at every output interval as our master
    records (its wall time excludes the reading).  Without, :func:`libcosim_run` only steps
    the system to the stop time (no result can be read back).  The libcosim time includes
    what the pythonfmu FMUs cost inside it, as (a) does.
    """
    from pendulum3d.cosim.ssp import export_ssp, run_ssp_in_subprocess

    steps = round(stop_time / scenario.step)
    with tempfile.TemporaryDirectory(prefix="bench-ssp-") as folder:
        ssp = export_ssp(scenario, Path(folder) / f"{scenario.name}.ssp")
        try:
            if observer:
                columns, wall = run_ssp_in_subprocess(ssp, stop_time, scenario.output_interval)
                result = {"max_abs_psi_deg": math.degrees(max(map(abs, columns["plant.psi"])))}
            else:
                result = _in_subprocess("libcosim_run", str(ssp), repr(stop_time))
                if result.get("status", "ok") != "ok":
                    return result
                wall = result["wall_time_s"]
        except RuntimeError as error:
            return {"status": f"failed: {error}"}
    return {
        **result,
        "status": "ok",
        "source": "SSP export (cosim.ssp.export_ssp)",
        "observer": "last value, read every output interval" if observer else "none",
        "simulated_time_s": stop_time,
        "wall_time_s": wall,
        "realtime_factor": stop_time / wall,
        "us_per_step": 1e6 * wall / steps,
    }


def _best(measure, repeat: int, *arguments, **options) -> dict:
    """The fastest of ``repeat`` calls of ``measure`` (the first failure is returned)."""
    results = []
    for _ in range(repeat):
        result = measure(*arguments, **options)
        if result.get("status") != "ok":
            return result
        results.append(result)
    return min(results, key=lambda result: result["wall_time_s"])


def _in_subprocess(function: str, *arguments: str) -> dict:
    """``function(*arguments)`` of this module in a fresh process; its dict result."""
    code = (
        f"import json, sys; from pendulum3d.cosim.bench import {function}; "
        f"print(json.dumps({function}(*sys.argv[1:])))"
    )
    command = [sys.executable, "-c", code, *arguments]
    completed = subprocess.run(command, capture_output=True, text=True, check=False)
    lines = [line for line in completed.stdout.splitlines() if line.startswith("{")]
    if not lines:
        tail = (completed.stderr.strip().splitlines() or ["no output"])[-1]
        return {"status": f"failed (exit {completed.returncode}): {tail}"}
    return json.loads(lines[-1])


def libcosim_run(ssp_path: str, stop_time: str) -> dict:
    """Step an SSP archive in libcosim to ``stop_time`` [s], no observer; its wall time.

    The archive's OSP annotation gives the master step and the camera's step size hint,
    as for :func:`cosim.ssp.run_ssp_in_libcosim`.
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)  # its debug log would dominate the time
    execution = CosimExecution.from_ssp_file(str(Path(ssp_path).resolve()))
    started = time.perf_counter()
    completed = execution.simulate_until(round(float(stop_time) * 1e9))  # integer ns
    wall = time.perf_counter() - started
    if not completed:
        return {"status": "failed: libcosim simulate_until returned an error"}
    return {"wall_time_s": wall}


# -- the whole process and cosim compare -------------------------------------------------------
def _cosim_command() -> list[str]:
    script = shutil.which("cosim")
    return [script] if script else [sys.executable, "-m", "pendulum3d.cosim"]


def measure_process(scenario_path: Path, repeat: int) -> dict:
    """Best wall time of ``cosim run SCENARIO --no-plot`` as a user types it (FMUs built)."""
    times = []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory(prefix="bench-run-") as folder:
            command = [*_cosim_command(), "run", str(scenario_path), "--no-plot"]
            command += ["--out", str(Path(folder) / "out")]
            started = time.perf_counter()
            completed = subprocess.run(command, capture_output=True, text=True, check=False)
            times.append(time.perf_counter() - started)
        if completed.returncode != 0:
            return {"status": f"failed: {completed.stderr.strip()[-300:]}"}
    return {
        "status": "ok",
        "command": f"cosim run {scenario_path.name} --no-plot",
        "wall_time_s": min(times),
    }


def measure_compare() -> dict:
    """Wall time of ``cosim compare`` with all eight controllers, each circle scenario."""
    from pendulum3d.controllers.registry import CONTROLLERS

    controllers = ",".join(CONTROLLERS)
    times = {}
    with tempfile.TemporaryDirectory(prefix="bench-compare-") as folder:
        for name in COMPARE_SCENARIOS:
            command = [*_cosim_command(), "compare", str(SCENARIOS / name)]
            command += ["--controllers", controllers, "--out", str(Path(folder) / name)]
            started = time.perf_counter()
            completed = subprocess.run(command, capture_output=True, text=True, check=False)
            times[name] = time.perf_counter() - started
            if completed.returncode != 0:
                return {"status": f"failed: {completed.stderr.strip()[-300:]}", **times}
    return {
        "status": "ok",
        "jobs": os.cpu_count(),
        "per_scenario_s": times,
        "wall_time_s": sum(times.values()),
    }


# -- single FMI calls ---------------------------------------------------------------------------
#: A pythonfmu slave that does nothing: its fmi2DoStep is the binary's cost alone.
EMPTY_SLAVE_SOURCE = '''"""A slave whose step does nothing (``cosim bench``)."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class EmptySlave(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0  # FMI 2.0 asks for at least one variable
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        return True
'''


def build_empty_slave(folder: Path) -> Path:
    """Build ``EmptySlave.fmu`` (:data:`EMPTY_SLAVE_SOURCE`) into ``folder``."""
    from pendulum3d.cosim.build import build_source
    from pendulum3d.fmus.catalogue import FmuSource

    folder.mkdir(parents=True, exist_ok=True)
    shell = folder / "empty_slave.py"
    shell.write_text(EMPTY_SLAVE_SOURCE)
    return build_source(FmuSource("EmptySlave", str(shell), ()), folder, force=False)[0]


def hot_call(
    fmu, call: int, names: tuple[str, ...] | list[str] = (), step: float = 0.0, bound: bool = True
) -> Callable[[], int]:
    """``f() -> status``: one fmi2GetReal/fmi2SetReal of ``names`` or fmi2DoStep(0, ``step``)
    (``call``: :data:`pendulum3d.cosim.fmi.BOUND_GET_REAL`, ...) of ``fmu`` as the master
    makes it: through the binary's function object with its arguments fixed once (the
    package's own binary, ``bound``), else through ctypes with ready arguments."""
    from pendulum3d.cosim.fmi import BOUND_DO_STEP, BOUND_GET_REAL, real_array, reference_array

    if call == BOUND_DO_STEP:
        function = fmu.bound_call(call, step=step) if bound else None
        if function is None:
            return partial(fmu.do_step_function, fmu.component_pointer, 0.0, step, 1)
        return partial(function, 0.0)
    references = reference_array([fmu.value_reference(n) for n in names])
    values = real_array(len(names))
    function = fmu.bound_call(call, references, values) if bound else None
    if function is None:
        raw = fmu.get_real_function if call == BOUND_GET_REAL else fmu.set_real_function
        size = ctypes.c_size_t(len(names))
        return partial(raw, fmu.component_pointer, references, size, values)
    return function


def measure_fmi_calls(plant_fmu: Path, empty_fmu: Path, calls: int = 20000) -> dict:
    """µs per raw ``fmi2GetReal``/``fmi2SetReal`` of the plant and ``fmi2DoStep`` of the
    plant and of an empty slave, as the master makes them (:func:`hot_call`)."""
    from pendulum3d.cosim.fmi import BOUND_DO_STEP, BOUND_GET_REAL, BOUND_SET_REAL, FmuInstance

    result = {}
    fmu = FmuInstance(plant_fmu, "plant")
    try:
        fmu.initialize(0.0, 1e9)
        outputs = [v.name for v in fmu.model_description.modelVariables if v.causality == "output"]
        for label, names, call in (
            ("getReal_2", outputs[:2], BOUND_GET_REAL),
            ("getReal_11", outputs[:11], BOUND_GET_REAL),
            ("setReal_2", ["V_x", "V_y"], BOUND_SET_REAL),
        ):
            result[label] = _per_call(hot_call(fmu, call, names), calls)
        result["doStep_plant"] = _per_call(hot_call(fmu, BOUND_DO_STEP, step=0.001), calls)
    finally:
        fmu.close()
    empty = FmuInstance(empty_fmu, "empty")
    try:
        empty.initialize(0.0, 1e9)
        result["doStep_empty"] = _per_call(hot_call(empty, BOUND_DO_STEP, step=0.001), calls)
    finally:
        empty.close()
    return result


def _per_call(call, calls: int) -> float:
    best = float("inf")
    for _ in range(3):
        started = time.perf_counter()
        for _ in range(calls):
            call()
        best = min(best, time.perf_counter() - started)
    return 1e6 * best / calls


# -- report ---------------------------------------------------------------------------------
def run_benchmark(
    repeat: int = 1,
    libcosim: bool = True,
    compare: bool = False,
    process: bool = True,
    libcosim_stop_time: float | None = None,
) -> dict:
    """Measure everything and return the JSON-ready report."""
    from pendulum3d.cosim.build import build_all, default_fmu_dir
    from pendulum3d.cosim.scenario import load_scenario

    scenario = load_scenario(SCENARIO, controller=CONTROLLER)
    mode = scenario.components["camera"].start_values.get("mode", "image")
    build_all(default_fmu_dir())  # built once here, so no run below pays for a build
    empty_fmu = build_empty_slave(Path(tempfile.mkdtemp(prefix="cosim-bench-")))
    report = {
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "load_average": os.getloadavg(),
        },
        "scenario": scenario.name,
        "controller": scenario.controller_id,
        "camera_mode": mode,
        "stop_time_s": scenario.stop_time,
        "step_s": scenario.step,
        "fmi_calls_us": measure_fmi_calls(default_fmu_dir() / "Pendulum3D.fmu", empty_fmu),
    }
    report["master"], report["direct"] = measure_loops(scenario, repeat)
    report["coupling_us_per_step"] = {
        name: report["master"]["profile_us_per_step"][name] - value
        for name, value in report["direct"]["profile_us_per_step"].items()
    }
    report["same_trajectory"] = (
        report["master"]["max_abs_psi_deg"] == report["direct"]["max_abs_psi_deg"]
    )
    if libcosim:
        stop = scenario.stop_time if libcosim_stop_time is None else libcosim_stop_time
        report["libcosim"] = _best(measure_libcosim, repeat, scenario, stop)
        report["libcosim_no_observer"] = _best(
            measure_libcosim, repeat, scenario, stop, observer=False
        )
    if process:
        report["process"] = measure_process(SCENARIO, repeat)
    if compare:
        report["compare"] = measure_compare()
    report["values"] = _values(report)
    report["targets"] = [
        {
            "key": key,
            "description": text,
            "limit": limit,
            "kind": kind,
            "value": report["values"].get(key),
            "met": None
            if report["values"].get(key) is None
            else (
                report["values"][key] >= limit if kind == "min" else report["values"][key] <= limit
            ),
        }
        for key, text, limit, kind in TARGETS
    ]
    return report


def _values(report: dict) -> dict:
    master, direct = report["master"], report["direct"]
    values = {
        "master_realtime_factor": master["realtime_factor"],
        "master_over_direct": master["wall_time_s"] / direct["wall_time_s"],
        "master_outside_over_inside": master["outside_over_inside"],
    }
    libcosim = report.get("libcosim", {})
    if libcosim.get("status") == "ok":
        values["libcosim_over_master"] = libcosim["us_per_step"] / master["us_per_step"]
    bare = report.get("libcosim_no_observer", {})
    if bare.get("status") == "ok":
        values["libcosim_no_observer_over_master"] = bare["us_per_step"] / master["us_per_step"]
    if report.get("process", {}).get("status") == "ok":
        values["process_wall_time_s"] = report["process"]["wall_time_s"]
    if report.get("compare", {}).get("status") == "ok":
        values["compare_wall_time_s"] = report["compare"]["wall_time_s"]
    return values


def format_report(report: dict) -> str:
    """The report as a plain-text table."""
    lines = [
        f"{report['scenario']}, {report['controller']}, camera {report['camera_mode']}, "
        f"{report['stop_time_s']:g} s at {1e3 * report['step_s']:g} ms "
        f"({report['machine']['cpus']} cpus, load {report['machine']['load_average'][0]:.2f})",
        "",
        f"{'run':<28}{'wall [s]':>10}{'x real time':>13}{'us/step':>10}",
    ]
    rows = [("(a) our master", report["master"]), ("(c) direct calls, no FMI", report["direct"])]
    libcosim = report.get("libcosim")
    bare = report.get("libcosim_no_observer")
    if bare is not None and bare.get("status") == "ok":
        rows.insert(1, ("(b') libcosim, no observer", bare))
    if libcosim is not None and libcosim.get("status") == "ok":
        rows.insert(1, ("(b) libcosim", libcosim))
    for label, row in rows:
        lines.append(
            f"{label:<28}{row['wall_time_s']:>10.3f}{row['realtime_factor']:>13.1f}"
            f"{row['us_per_step']:>10.2f}"
        )
    if libcosim is not None:
        if libcosim.get("status") == "ok":
            lines.append(
                f"(b) {libcosim['simulated_time_s']:g} s simulated, system from "
                f"{libcosim['source']}; max |psi| {libcosim['max_abs_psi_deg']:.3f} deg, "
                f"(a) {report['master']['max_abs_psi_deg']:.3f} deg"
            )
        else:
            lines.append(f"(b) libcosim: {libcosim['status']}")
    if report.get("process", {}).get("status") == "ok":
        lines.append(
            f"{'`cosim run --no-plot` process':<28}{report['process']['wall_time_s']:>10.3f}"
        )
    if "compare" in report:
        compare = report["compare"]
        text = (
            f"{compare['wall_time_s']:>10.3f}" if compare["status"] == "ok" else compare["status"]
        )
        lines.append(f"{'`cosim compare` 8 x 2':<28}{text}")
    lines += ["", "us per macro step (profiled run)"]
    names = ("camera", "controller", "plant", "reference", "master")
    lines.append(f"{'':<28}" + "".join(f"{name:>11}" for name in names) + f"{'outside/in':>12}")
    for label, row in rows:
        if "profile_us_per_step" not in row:
            continue
        split = row["profile_us_per_step"]
        lines.append(
            f"{label:<28}"
            + "".join(f"{split.get(name, 0.0):>11.2f}" for name in names)
            + f"{row['outside_over_inside']:>12.3f}"
        )
    coupling = report["coupling_us_per_step"]
    lines.append(
        f"{'FMI coupling (a) - (c)':<28}" + "".join(f"{coupling[name]:>11.2f}" for name in names)
    )
    calls = report["fmi_calls_us"]
    lines += [
        "",
        "single FMI calls into Pendulum3D.fmu and an empty slave [us]: "
        + ", ".join(f"{k} {v:.2f}" for k, v in calls.items()),
    ]
    lines += [
        "",
        f"same trajectory (a) vs (c): {'yes' if report['same_trajectory'] else 'NO'}",
        "",
        "targets",
    ]
    for target in report["targets"]:
        value = target["value"]
        state = "n/a " if target["met"] is None else ("met " if target["met"] else "MISS")
        shown = "-" if value is None else f"{value:.3g}"
        bound = ">=" if target["kind"] == "min" else "<="
        lines.append(f"  [{state}] {target['description']}: {shown} ({bound} {target['limit']:g})")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``cosim bench`` (and ``python -m benchmarks``)."""
    parser.add_argument(
        "--repeat", type=int, default=1, metavar="N", help="best of N runs (default 1)"
    )
    parser.add_argument(
        "--json", type=Path, default=DEFAULT_JSON, metavar="FILE", help="where the JSON report goes"
    )
    parser.add_argument("--no-libcosim", action="store_true", help="skip (b), OSP libcosim")
    parser.add_argument(
        "--libcosim-stop-time",
        type=float,
        metavar="S",
        help="simulate only S seconds in libcosim (default: the whole scenario); compared per step",
    )
    parser.add_argument(
        "--no-process", action="store_true", help="skip timing the `cosim run` process"
    )
    parser.add_argument(
        "--compare",
        action="store_true",
        help="also time `cosim compare` of all controllers (both cores)",
    )


def run_from_arguments(args: argparse.Namespace) -> int:
    """Run, print the table, write the JSON; exit code 0 (targets are reported, not enforced)."""
    if args.repeat < 1:
        print("bench: error: --repeat must be >= 1", file=sys.stderr)
        return 2
    report = run_benchmark(
        repeat=args.repeat,
        libcosim=not args.no_libcosim,
        compare=args.compare,
        process=not args.no_process,
        libcosim_stop_time=args.libcosim_stop_time,
    )
    print(format_report(report))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=2) + "\n")
    print(f"\nJSON in {args.json}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m benchmarks`` (the same as ``cosim bench``)."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks", description=__doc__.split("\n\n")[0]
    )
    add_arguments(parser)
    return run_from_arguments(parser.parse_args(argv))
