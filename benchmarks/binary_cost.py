"""``python -m benchmarks.binary_cost``: what the FMUs' binary costs, in CPU time.

On a machine shared with other jobs wall times do not resolve a fraction of a microsecond;
the CPU time of the calling thread (``time.thread_time``) is hardly inflated by preemption.
Prints one JSON line: µs per hot FMI call (the plant's fmi2GetReal of 2 and 11 values,
fmi2SetReal of 2, fmi2DoStep of a slave that does nothing) through ctypes with ready
arguments and, with the package's own binary, through the function objects with their
arguments fixed once that the master calls (``bound_``), and µs per 1 ms step of
circle_ramp (robust tracker) under our master (a) and in the direct-call loop (c), each
the difference of a 25 s and a 5 s run so that the set-up cancels, the minimum of
``--rounds``.  To compare two binaries, run it alternately in two
checkouts (docs/performance.md).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from pendulum3d.cosim.bench import CONTROLLER, SCENARIO, build_empty_slave, hot_call
from pendulum3d.cosim.build import build_fmu
from pendulum3d.cosim.direct import run_direct
from pendulum3d.cosim.fmi import BOUND_DO_STEP, BOUND_GET_REAL, BOUND_SET_REAL, FmuInstance
from pendulum3d.cosim.run import run_scenario
from pendulum3d.cosim.scenario import load_scenario

CALLS = 50_000
LOOPS = 5


def _per_call_us(call) -> float:
    best = float("inf")
    for _ in range(LOOPS):
        started = time.thread_time()
        for _ in range(CALLS):
            call()
        best = min(best, time.thread_time() - started)
    return 1e6 * best / CALLS


def call_costs(plant_fmu: Path, empty_fmu: Path) -> dict[str, float]:
    """CPU µs per call of the plant's getReal/setReal and the empty slave's doStep: through
    ctypes with ready arguments, and (``bound_`` keys, with the package's own binary) the
    function objects with their arguments fixed once that the master calls."""
    result = {}
    plant, empty = FmuInstance(plant_fmu, "plant"), FmuInstance(empty_fmu, "empty")
    try:
        plant.initialize(0.0, 1e9)
        empty.initialize(0.0, 1e9)
        variables = plant.model_description.modelVariables
        outputs = [v.name for v in variables if v.causality == "output"]
        calls = (
            ("getReal_2", plant, BOUND_GET_REAL, outputs[:2], 0.0),
            ("getReal_11", plant, BOUND_GET_REAL, outputs[:11], 0.0),
            ("setReal_2", plant, BOUND_SET_REAL, ["V_x", "V_y"], 0.0),
            ("doStep_empty", empty, BOUND_DO_STEP, [], 0.001),
        )
        for label, fmu, call, names, step in calls:
            result[label] = _per_call_us(hot_call(fmu, call, names, step, bound=False))
            if fmu.bound_call(BOUND_DO_STEP) is not None:  # the package's own binary
                result[f"bound_{label}"] = _per_call_us(hot_call(fmu, call, names, step))
    finally:
        plant.close()
        empty.close()
    return result


def loop_costs(rounds: int) -> dict[str, float]:
    """CPU µs per macro step of circle_ramp under the master and in the direct loop."""
    short, long = (
        load_scenario(SCENARIO, controller=CONTROLLER, stop_time=stop) for stop in (5.0, 25.0)
    )
    runs = {"master": lambda s: run_scenario(s, write=False), "direct": run_direct}
    for run in runs.values():  # the first run of a process pays imports and caches
        run(short)
    best: dict[tuple[str, float], float] = {}
    for _ in range(rounds):
        for name, run in runs.items():
            for scenario in (short, long):
                started = time.thread_time()
                run(scenario)
                key = (name, scenario.stop_time)
                best[key] = min(best.get(key, float("inf")), time.thread_time() - started)
    steps = (long.stop_time - short.stop_time) / long.step
    per_step = {f"{name}_us": 1e6 * (best[name, 25.0] - best[name, 5.0]) / steps for name in runs}
    per_step["master_over_direct"] = per_step["master_us"] / per_step["direct_us"]
    return per_step


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.binary_cost")
    parser.add_argument("--rounds", type=int, default=3, help="runs per loop (default 3)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="binary-cost-") as folder:
        calls = call_costs(build_fmu("Pendulum3D"), build_empty_slave(Path(folder)))
    print(json.dumps({"calls_us": calls, "loop": loop_costs(args.rounds)}))


if __name__ == "__main__":
    main()
