"""``python -m benchmarks.binary_cost``: what the FMUs' binary costs, in CPU time.

On a machine shared with other jobs wall times do not resolve a fraction of a microsecond;
the CPU time of the calling thread (``time.thread_time``) is hardly inflated by preemption.
Prints one JSON line: µs per hot FMI call as the master makes them (the plant's
fmi2GetReal of 2 and 11 values, fmi2SetReal of 2, fmi2DoStep of a slave that does
nothing), and µs per 1 ms step of circle_ramp (robust tracker) under our master (a) and in
the direct-call loop (c), each the difference of a 25 s and a 5 s run so that the set-up
cancels, the minimum of ``--rounds``.  To compare two binaries, run it alternately in two
checkouts (docs/performance.md).
"""

from __future__ import annotations

import argparse
import ctypes
import json
import tempfile
import time
from functools import partial
from pathlib import Path

from pendulum3d.cosim.bench import CONTROLLER, SCENARIO, build_empty_slave
from pendulum3d.cosim.build import build_fmu
from pendulum3d.cosim.direct import run_direct
from pendulum3d.cosim.fmi import FmuInstance, real_array, reference_array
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
    """CPU µs per call of the plant's getReal/setReal and the empty slave's doStep."""
    result = {}
    plant, empty = FmuInstance(plant_fmu, "plant"), FmuInstance(empty_fmu, "empty")
    try:
        plant.initialize(0.0, 1e9)
        empty.initialize(0.0, 1e9)
        variables = plant.model_description.modelVariables
        outputs = [v.name for v in variables if v.causality == "output"]
        for label, names, function in (
            ("getReal_2", outputs[:2], plant.get_real_function),
            ("getReal_11", outputs, plant.get_real_function),
            ("setReal_2", ["V_x", "V_y"], plant.set_real_function),
        ):
            references = reference_array([plant.value_reference(n) for n in names])
            size, values = ctypes.c_size_t(len(names)), real_array(len(names))
            result[label] = _per_call_us(
                partial(function, plant.component_pointer, references, size, values)
            )
        step = partial(empty.do_step_function, empty.component_pointer, 0.0, 0.001, 1)
        result["doStep_empty"] = _per_call_us(step)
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
