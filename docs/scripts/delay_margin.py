"""Largest camera delay each controller balances, with and without delay compensation.

Runs ``scenarios/regulation.yaml`` for 10 s with only ``camera.delay`` changed (period
8 ms) and the controller's ``predict``/``camera_delay``/``camera_period`` set to match.
A run balances if the pendulum did not fall and its angles over the last 5 s stay below
the initial 1.72 deg (no growing oscillation).  The delay is raised in steps of 8 ms
until a run fails, then bisected to 2 ms.  Also records the metrics at the nominal
8 ms.  Writes ``docs/scripts/delay_margin.json``; ``docs/delay-compensation.md`` quotes it.

Run from the source root (not imported by the package)::

    COSIM_FMU_DIR=/tmp/fmus python docs/scripts/delay_margin.py [--jobs 2]
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from pendulum3d.controllers.registry import CONTROLLERS  # noqa: E402

OUTPUT = Path(__file__).with_suffix(".json")
STOP_TIME = 10.0  # [s]
PERIOD = 0.008  # camera period [s] (6.2)
NOMINAL_DELAY = 0.008  # [s] (6.2)
COARSE_STEP = 0.008  # [s]
RESOLUTION = 0.002  # [s]
LARGEST_DELAY = 0.4  # [s], where the scan gives up
INITIAL_ANGLE_DEG = 1.72  # (4.2.1.5)
#: The controllers with ``predict`` over any delay (mpc's model holds its camera's delay).
PREDICTING = [cid for cid in CONTROLLERS if cid != "mpc"]


def regulation_document(controller: str, delay: float, predict: bool) -> dict:
    """regulation.yaml for 10 s with camera delay ``delay`` [s] and the controller's
    prediction switched as ``predict`` (set to the camera's timing)."""
    document = yaml.safe_load((ROOT / "scenarios" / "regulation.yaml").read_text())
    document = copy.deepcopy(document)
    document["stop_time"] = STOP_TIME
    document["camera"] = {"period": PERIOD, "delay": delay}
    document["controller"] = {"name": controller}
    if predict:
        document["controller"].update(predict=True, camera_delay=delay, camera_period=PERIOD)
    return document


def run(arguments: tuple[str, float, bool]) -> dict:
    """Metrics of one regulation run (in a worker process)."""
    from pendulum3d.cosim.run import run_scenario

    controller, delay, predict = arguments
    result = run_scenario(regulation_document(controller, delay, predict), write=False)
    metrics, columns = result.metrics, result.columns
    window = columns["time"] >= metrics["window_start_s"] - 1e-9
    last = math.inf  # [rad], largest angle over the last 5 s
    if not metrics["fell"]:
        last = max(np.max(np.abs(columns[f"plant.{a}"][window])) for a in ("psi", "vartheta"))
    balanced = math.degrees(last) < INITIAL_ANGLE_DEG
    return {
        "controller": controller,
        "delay_s": delay,
        "predict": predict,
        "balanced": bool(balanced),
        "fell": bool(metrics["fell"]),
        "max_abs_psi_deg": metrics["max_abs_psi_deg"],
        "max_abs_vartheta_deg": metrics["max_abs_vartheta_deg"],
        "rms_psi_window_deg": metrics["rms_psi_window_deg"],
        "rms_vartheta_window_deg": metrics["rms_vartheta_window_deg"],
        "rms_cart_window_m": metrics["rms_tracking_error_window_m"],
        "max_abs_angle_window_deg": math.degrees(last),
        "max_abs_V": max(metrics["max_abs_V_x"], metrics["max_abs_V_y"]),
    }


def margin(pool: ProcessPoolExecutor, controller: str, predict: bool) -> dict:
    """Largest balanced delay (to :data:`RESOLUTION`) and every run taken to find it."""
    runs = []

    def balanced(delay: float) -> bool:
        outcome = pool.submit(run, (controller, round(delay, 6), predict)).result()
        runs.append(outcome)
        return outcome["balanced"]

    good, bad = 0.0, None
    delay = COARSE_STEP
    while delay <= LARGEST_DELAY + 1e-12:
        if not balanced(delay):
            bad = delay
            break
        good = delay
        delay += COARSE_STEP
    while bad is not None and bad - good > RESOLUTION + 1e-12:
        middle = RESOLUTION * round((good + bad) / 2.0 / RESOLUTION)
        if balanced(middle):
            good = middle
        else:
            bad = middle
    return {
        "controller": controller,
        "predict": predict,
        "largest_balanced_delay_s": round(good, 6),
        "first_failing_delay_s": None if bad is None else round(bad, 6),
        "runs": sorted(runs, key=lambda r: r["delay_s"]),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--controllers", default=",".join(PREDICTING))
    arguments = parser.parse_args(argv)
    controllers = arguments.controllers.split(",")
    cases = [(c, p) for c in controllers for p in (False, True)]
    with ProcessPoolExecutor(arguments.jobs) as pool:
        nominal = list(pool.map(run, [(c, NOMINAL_DELAY, p) for c, p in cases]))
        # each search is sequential: run the cases' searches side by side
        with ThreadPoolExecutor(arguments.jobs) as threads:
            margins = list(threads.map(lambda case: margin(pool, *case), cases))
    OUTPUT.write_text(json.dumps({"nominal": nominal, "margins": margins}, indent=1) + "\n")
    print(f"{'controller':30s} {'predict':8s} {'largest delay ms':>17s} {'fails at ms':>12s}")
    for entry in margins:
        failing = entry["first_failing_delay_s"]
        print(
            f"{entry['controller']:30s} {str(entry['predict']):8s} "
            f"{1e3 * entry['largest_balanced_delay_s']:17.0f} "
            f"{'-' if failing is None else f'{1e3 * failing:.0f}':>12s}"
        )


if __name__ == "__main__":
    main()
